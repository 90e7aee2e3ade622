"""The lockstep runtime's vision stage: the rig's vision service, pipelined over two cores.

On the rig the Deflection Detector runs in its own process and its result reaches the
supervisor some milliseconds after the frame was taken. Here the same happens on the simulated
clock: a frame is read from the camera source on the main thread (the render reads the world as
it is at that moment), the detector runs on a worker thread (the C++ releases the GIL) while the
main thread steps the world on, and the DEFLECTION message is published ``latency_s`` of
simulated time after the frame's capture (one frame period by default), waiting for the worker
only if it is not done by then. The message carries the frame's capture time and sequence number
as the vision service's does (``ards.services.vision.to_message``), and VISION_COMMAND capture
baseline is obeyed the same way: the next frame becomes the initial pair.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

from ards import channels
from ards.lcm_bus import Bus
from ards.services.vision import VisionStats, to_message, vision_command_t

log = logging.getLogger(__name__)


class PipelinedVision:
    def __init__(
        self,
        bus: Bus,
        source: Any,
        detector: Any,
        clock: Callable[[], float],
        latency_s: float = 0.05,
    ) -> None:
        self.bus = bus
        self.source = source
        self.detector = detector
        self.clock = clock
        self.latency_s = latency_s
        self.stats = VisionStats()
        self.has_baseline = False
        self._want_baseline = False
        self._pending: deque[tuple[float, Any, Future[Any]]] = deque()
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="detector")
        bus.subscribe(channels.VISION_COMMAND, self._on_command)

    def _on_command(self, msg: Any) -> None:
        if msg.command == vision_command_t.COMMAND_CAPTURE_BASELINE:
            self._want_baseline = True

    def capture(self) -> bool:
        """Read a frame now and start the detector on it; True if a frame went to the detector."""
        frame = self.source.read()
        if frame is None:
            return False
        if not self.stats.count(frame):
            return False
        if self._want_baseline:
            self.flush()  # results against the old baseline go out first
            self.detector.set_baseline(frame.left, frame.right)
            self.has_baseline = True
            self._want_baseline = False
            log.info("baseline captured from frame %d", frame.seq)
            return False
        if not self.has_baseline:
            self.stats.no_baseline += 1
            return False
        fut = self._pool.submit(self.detector.process, frame.left, frame.right)
        self._pending.append((frame.utime / 1e6 + self.latency_s, frame, fut))
        return True

    def publish_due(self) -> int:
        """Publish every result whose time has come; returns how many."""
        n = 0
        now = self.clock()
        while self._pending and self._pending[0][0] <= now + 1e-9:
            _, frame, fut = self._pending.popleft()
            self.bus.publish(channels.DEFLECTION, to_message(fut.result(), frame, int(now * 1e6)))
            self.stats.frames_processed += 1
            n += 1
        return n

    def flush(self) -> None:
        while self._pending:
            _, frame, fut = self._pending.popleft()
            self.bus.publish(
                channels.DEFLECTION, to_message(fut.result(), frame, int(self.clock() * 1e6))
            )
            self.stats.frames_processed += 1

    def close(self) -> None:
        self.flush()
        self._pool.shutdown(wait=True)
