"""Frames through POSIX shared memory, one writer and any number of readers.

Layout: a 64-byte header, then the images back to back. The header holds a magic number, the
image shapes, and a sequence lock: the writer makes ``lock`` odd, copies the images, stores the
frame's ``seq`` and ``utime``, then makes ``lock`` even again; a reader copies and keeps the copy
only if ``lock`` was the same even value before and after. Only the newest frame is kept, as a
camera driver's ring of one would: a slow reader sees gaps in ``seq`` (dropped frames), never a
torn image.
"""

from __future__ import annotations

import struct
import time
from dataclasses import dataclass
from multiprocessing import resource_tracker, shared_memory

import numpy as np

MAGIC = 0x41524453  # "ARDS"
HEADER = struct.Struct(
    "<IIII" + "III" * 2 + "qqq"
)  # magic, version, n, pad, 2 shapes, lock, seq, utime
HEADER_SIZE = 64
VERSION = 1
_CREATED_HERE: set[str] = set()  # segments this process's writers own


def _size(shapes: list[tuple[int, int, int]]) -> int:
    return HEADER_SIZE + sum(h * w * c for h, w, c in shapes)


def _buf(shm: shared_memory.SharedMemory) -> memoryview:
    buf = shm.buf
    assert buf is not None, "the shared memory segment is closed"
    return buf


class ShmWriter:
    """Owns the segment; ``write(seq, utime, *images)`` publishes a frame."""

    def __init__(self, name: str, shapes: list[tuple[int, int, int]]) -> None:
        if not 1 <= len(shapes) <= 2:
            raise ValueError("a shared-memory camera carries one or two images")
        self.name = name
        self.shapes = shapes
        try:
            old = shared_memory.SharedMemory(name=name)
            old.close()
            old.unlink()  # a segment left by a crashed run
        except FileNotFoundError:
            pass
        self.shm = shared_memory.SharedMemory(name=name, create=True, size=_size(shapes))
        _CREATED_HERE.add(name)
        self._lock = 0
        self._views = self._image_views()
        self._write_header(seq=-1, utime=0)

    def _image_views(self) -> list[np.ndarray]:
        views, off = [], HEADER_SIZE
        for h, w, c in self.shapes:
            n = h * w * c
            views.append(np.ndarray((h, w, c), np.uint8, _buf(self.shm), off))
            off += n
        return views

    def _write_header(self, seq: int, utime: int) -> None:
        dims = [d for s in self.shapes for d in s] + [0] * (6 - 3 * len(self.shapes))
        HEADER.pack_into(
            _buf(self.shm), 0, MAGIC, VERSION, len(self.shapes), 0, *dims, self._lock, seq, utime
        )

    def write(self, seq: int, utime: int, *images: np.ndarray) -> None:
        if len(images) != len(self.shapes):
            raise ValueError(f"expected {len(self.shapes)} images, got {len(images)}")
        for view, img in zip(self._views, images):
            if img.shape != view.shape:
                raise ValueError(f"image shape {img.shape} does not fit the segment's {view.shape}")
        self._lock += 1  # odd: writing
        self._write_header(seq, utime)
        for view, img in zip(self._views, images):
            view[...] = img
        self._lock += 1  # even: consistent
        self._write_header(seq, utime)

    def close(self) -> None:
        self._views = []
        self.shm.close()
        self.shm.unlink()
        _CREATED_HERE.discard(self.name)


@dataclass
class ShmFrame:
    seq: int
    utime: int
    images: list[np.ndarray]


class ShmReader:
    def __init__(self, name: str, wait_s: float = 0.0) -> None:
        deadline = time.monotonic() + wait_s
        while True:
            try:
                self.shm = shared_memory.SharedMemory(name=name)
                break
            except FileNotFoundError:
                if time.monotonic() >= deadline:
                    raise FileNotFoundError(
                        f"no shared-memory camera {name!r} "
                        "(is the simulated rig or frame bridge running?)"
                    ) from None
                time.sleep(0.05)
        # Python 3.11's resource tracker would unlink, at this reader's exit, a segment that
        # another process owns; stop it tracking ours unless the writer is in this process.
        if name not in _CREATED_HERE:
            resource_tracker.unregister(self.shm._name, "shared_memory")  # type: ignore[attr-defined]
        head = HEADER.unpack_from(_buf(self.shm), 0)
        while head[0] == 0 and time.monotonic() < deadline:  # created, header not yet written
            time.sleep(0.01)
            head = HEADER.unpack_from(_buf(self.shm), 0)
        if head[0] != MAGIC or head[1] != VERSION:
            raise ValueError(f"shared memory {name!r} is not an ARDS camera segment (v{VERSION})")
        n = head[2]
        self.shapes = [tuple(head[4 + 3 * i : 7 + 3 * i]) for i in range(n)]
        self._last_seq: int | None = None

    def read(self, retries: int = 3) -> ShmFrame | None:
        """The newest frame if it is new since the last read, else None."""
        for _ in range(retries):
            lock1, seq, utime = HEADER.unpack_from(_buf(self.shm), 0)[-3:]
            if lock1 % 2 or seq < 0:
                continue
            if seq == self._last_seq:
                return None
            images, off = [], HEADER_SIZE
            for h, w, c in self.shapes:
                n = h * w * c
                images.append(
                    np.frombuffer(_buf(self.shm), np.uint8, n, off).reshape(h, w, c).copy()
                )
                off += n
            lock2 = HEADER.unpack_from(_buf(self.shm), 0)[-3]
            if lock1 == lock2:
                self._last_seq = seq
                return ShmFrame(seq, utime, images)
        return None

    def close(self) -> None:
        self.shm.close()


@dataclass
class StereoShmFrame:
    utime: int
    seq: int
    left: np.ndarray
    right: np.ndarray


@dataclass
class OverviewShmFrame:
    utime: int
    seq: int
    image: np.ndarray


class StereoView:
    """A stereo camera source over a two-image segment."""

    def __init__(self, reader: ShmReader) -> None:
        if len(reader.shapes) != 2:
            raise ValueError("a stereo segment carries two images")
        self.reader = reader

    def read(self) -> StereoShmFrame | None:
        f = self.reader.read()
        return None if f is None else StereoShmFrame(f.utime, f.seq, f.images[0], f.images[1])


class OverviewView:
    def __init__(self, reader: ShmReader) -> None:
        self.reader = reader

    def read(self) -> OverviewShmFrame | None:
        f = self.reader.read()
        return None if f is None else OverviewShmFrame(f.utime, f.seq, f.images[0])
