"""Real cameras through OpenCV's capture (a device index such as ``0`` or a path/URL).

The two MSCS cameras are grabbed back to back (``grab`` both, then ``retrieve`` both, which is
the closest OpenCV comes to a simultaneous exposure without hardware triggering); a pair whose
capture timestamps differ by more than ``sync_tolerance_ms`` is dropped and counted. The driver's
own timestamp (CAP_PROP_POS_MSEC) is used where it has one, the host clock otherwise.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


def _open(dev: str, width: int | None, height: int | None):  # -> cv2.VideoCapture
    import cv2

    cap = cv2.VideoCapture(int(dev) if dev.isdigit() else dev)
    if not cap.isOpened():
        raise FileNotFoundError(f"camera {dev!r} could not be opened by OpenCV")
    if width:
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
    if height:
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
    return cap


@dataclass
class CvStereoFrame:
    utime: int
    seq: int
    left: np.ndarray
    right: np.ndarray


@dataclass
class CvOverviewFrame:
    utime: int
    seq: int
    image: np.ndarray


class OpenCvStereoSource:
    def __init__(
        self,
        left: str,
        right: str,
        *,
        width: int | None = 960,
        height: int | None = 540,
        sync_tolerance_ms: float = 10.0,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.caps = (_open(left, width, height), _open(right, width, height))
        self.sync_tolerance_ms = sync_tolerance_ms
        self.clock = clock
        self.seq = 0
        self.out_of_sync = 0
        self.failed_grabs = 0

    def _stamp(self, cap) -> float | None:  # driver time in ms, if it has one
        import cv2

        ms = cap.get(cv2.CAP_PROP_POS_MSEC)
        return ms if ms and ms > 0 else None

    def read(self) -> CvStereoFrame | None:
        t_host = self.clock()
        if not (self.caps[0].grab() and self.caps[1].grab()):
            self.failed_grabs += 1
            return None
        stamps = [self._stamp(c) for c in self.caps]
        ok_l, left = self.caps[0].retrieve()
        ok_r, right = self.caps[1].retrieve()
        if not (ok_l and ok_r):
            self.failed_grabs += 1
            return None
        s0, s1 = stamps
        if s0 is not None and s1 is not None and abs(s0 - s1) > self.sync_tolerance_ms:
            self.out_of_sync += 1
            return None
        self.seq += 1
        return CvStereoFrame(int(t_host * 1e6), self.seq, left, right)

    def close(self) -> None:
        for c in self.caps:
            c.release()


class OpenCvOverviewSource:
    def __init__(
        self,
        dev: str,
        *,
        width: int | None = 3840,
        height: int | None = 2160,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.cap = _open(dev, width, height)
        self.clock = clock
        self.seq = 0

    def read(self) -> CvOverviewFrame | None:
        t = self.clock()
        ok, img = self.cap.read()
        if not ok:
            return None
        self.seq += 1
        return CvOverviewFrame(int(t * 1e6), self.seq, img)

    def close(self) -> None:
        self.cap.release()
