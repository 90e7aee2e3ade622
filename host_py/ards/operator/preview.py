"""The stereo preview for the operator page: written by the vision process, read by the server.

Images never travel on LCM (DESIGN.md section 2), and the cameras belong to the vision process
(a real OpenCV camera opens once), so the vision process itself writes a small JPEG now and then:
the rectified left image of the detector's crop, downscaled, with the detector's own inner
(flap) and outer (shell) masks of that frame drawn on it. It is written to a temporary file and
renamed, so a reader never sees half a file. ``history_dir`` keeps one every ``history_every_s``
for ``ards view`` and ``ards export``, named by the camera's frame counter.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

INNER_BGR = (80, 220, 80)  # flap
OUTER_BGR = (230, 140, 40)  # shell outside the path
PATH_BGR = (0, 220, 255)
HISTORY_NAME = re.compile(r"preview_(\d+)\.jpg$")


def history_name(frame_seq: int) -> str:
    return f"preview_{frame_seq:08d}.jpg"


def history_seq(path: Path) -> int | None:
    m = HISTORY_NAME.search(path.name)
    return int(m.group(1)) if m else None


def render_preview(
    left_rect: np.ndarray,
    crop: tuple[int, int, int, int],
    inner: np.ndarray | None,
    outer: np.ndarray | None,
    path_centre_px: tuple[float, float],
    path_radius_px: float,
    max_side: int = 360,
) -> np.ndarray:
    """The crop of the rectified left image with the regions tinted and outlined, downscaled."""
    import cv2

    x, y, w, h = crop
    img = left_rect[y : y + h, x : x + w].copy()
    regions = [
        (m > 0, colour)
        for m, colour in ((outer, OUTER_BGR), (inner, INNER_BGR))
        if m is not None and m.shape[:2] == img.shape[:2]
    ]
    overlay = img.copy()
    for on, colour in regions:
        overlay[on] = colour
    cv2.addWeighted(overlay, 0.4, img, 0.6, 0.0, dst=img)  # unmasked pixels stay as they were
    for on, colour in regions:
        contours, _ = cv2.findContours(
            on.view(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
        )
        cv2.drawContours(img, contours, -1, colour, 2)
    cx, cy = path_centre_px[0] - x, path_centre_px[1] - y
    cv2.circle(img, (round(cx), round(cy)), round(path_radius_px), PATH_BGR, 1, cv2.LINE_AA)
    scale = min(1.0, max_side / max(img.shape[:2]))
    if scale < 1.0:
        img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    return img


def write_jpeg(path: Path, img: np.ndarray, quality: int = 80) -> None:
    import cv2

    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(buf.tobytes())
    os.replace(tmp, path)


class PreviewDetector:
    """Wraps a DeflectionDetector: every ``every_s`` one frame is processed with its masks and
    written as the preview; every other frame goes through unchanged."""

    def __init__(
        self,
        detector: Any,
        path: Path,
        clock: Callable[[], float],
        every_s: float = 0.5,
        history_dir: Path | None = None,
        history_every_s: float = 2.0,
    ) -> None:
        self.detector = detector
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.clock = clock
        self.every_s = every_s
        self.history_dir = history_dir
        self.history_every_s = history_every_s
        if history_dir is not None:
            history_dir.mkdir(parents=True, exist_ok=True)
        self._next = -1e18
        self._next_history = -1e18
        self.frame_seq = 0  # set by the caller before process(); names the history files
        self.written = 0
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="preview")
        self._pending: Future[None] | None = None

    def set_baseline(self, left: Any, right: Any) -> None:
        self.detector.set_baseline(left, right)

    @property
    def has_baseline(self) -> bool:
        return bool(self.detector.has_baseline)

    def process(self, left: Any, right: Any) -> Any:
        now = self.clock()
        busy = self._pending is not None and not self._pending.done()
        if now < self._next or busy:
            return self.detector.process(left, right)
        self._next = now + self.every_s
        result = self.detector.process(left, right, masks=True)
        keep = self.history_dir is not None and now >= self._next_history
        if keep:
            self._next_history = now + self.history_every_s
        # Drawn and encoded beside the detector loop (OpenCV releases the GIL), never in it.
        self._pending = self._worker.submit(self._write, left, result, self.frame_seq, keep)
        return result

    def _write(self, left: Any, result: Any, seq: int, keep: bool) -> None:
        img = render_preview(
            self.detector.calib.rectification.rectify_left(left),
            result.crop,
            result.inner_mask,
            result.outer_mask,
            self.detector.path_centre_px,
            self.detector.path_radius_px,
        )
        write_jpeg(self.path, img)
        self.written += 1
        if keep and self.history_dir is not None:
            write_jpeg(self.history_dir / history_name(seq), img)

    def flush(self) -> None:
        """Wait for the preview being written (tests, benchmarks)."""
        if self._pending is not None:
            self._pending.result()


class PreviewFile:
    """The server's side: the newest preview, with a version that changes when the file does."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.version = 0
        self._stamp: tuple[int, int] | None = None
        self.data: bytes | None = None

    def poll(self) -> bool:
        """Reread the file if it changed; True if there is a new image."""
        try:
            st = self.path.stat()
        except FileNotFoundError:
            return False
        stamp = (st.st_mtime_ns, st.st_size)
        if stamp == self._stamp:
            return False
        try:
            self.data = self.path.read_bytes()
        except FileNotFoundError:  # replaced between stat and read: next poll
            return False
        self._stamp = stamp
        self.version += 1
        return True
