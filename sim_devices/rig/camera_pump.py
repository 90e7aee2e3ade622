"""Simulated cameras into shared memory, for the simulated rig running as its own process.

The world process renders its cameras (it holds the egg's state) and writes the frames where a
frame grabber would put them; the vision service and the supervisor read them through
``ards.cameras`` exactly as they read a real camera bridge.
"""

from __future__ import annotations

from typing import Any

from ards.cameras.shm import ShmWriter


class CameraPump:
    def __init__(self, source: Any, shm_name: str, stereo: bool) -> None:
        self.source = source
        self.stereo = stereo
        self.writer: ShmWriter | None = None
        self.shm_name = shm_name
        self.frames = 0

    def pump(self) -> bool:
        """Write the source's frame if one is due; True if a new frame went out."""
        frame = self.source.read()
        if frame is None:
            return False
        images = (frame.left, frame.right) if self.stereo else (frame.image,)
        if self.writer is None:
            self.writer = ShmWriter(self.shm_name, [tuple(i.shape) for i in images])
        self.writer.write(frame.seq, frame.utime, *images)
        self.frames += 1
        return True

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None
