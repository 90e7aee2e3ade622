"""The recorded-frames directory (``ards vision --record DIR``, ``ards up --sim --record-frames``,
a lockstep trial's ``record_dir``): its one writer and its one reader.

Layout (lossless PNG, so a replayed detector sees exactly the pixels the live one saw):

* ``mscs.yaml``: the stereo calibration the detector used; ``detector.toml``: its configuration
  when it came from a file (a replay uses it unless told another);
* ``baseline_<seq:08d>_{left,right}.png``: every initial pair, named by its camera frame
  counter (a second capture baseline starts a new reference);
* ``frame_<seq:08d>_{left,right}.png``: every ``every``-th frame the detector processed.

A frame is replayed against the latest baseline taken before it, and compared with the logged
DEFLECTION of the same ``frame_seq``.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

CALIBRATION = "mscs.yaml"
DETECTOR_CONFIG = "detector.toml"
_PAIR = re.compile(r"(baseline|frame)_(\d+)_left\.png$")


class FrameRecorder:
    """Writes the directory. The vision service calls ``baseline`` and ``processed`` with the
    frames it gave the detector (``ards.services.vision.VisionService(recorder=...)``; the
    lockstep runtime's vision process does the same)."""

    def __init__(
        self,
        out_dir: Path,
        every: int = 20,
        calib: Path | None = None,
        detector_config: Path | None = None,
    ) -> None:
        if every < 1:
            raise ValueError(f"record every {every} frames: must be >= 1")
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        self.every = every
        self.processed_count = 0
        self.saved = 0
        if calib is not None:
            shutil.copy(calib, self.out / CALIBRATION)
        if detector_config is not None:
            shutil.copy(detector_config, self.out / DETECTOR_CONFIG)

    def _save(self, kind: str, frame: Any) -> None:
        import cv2

        for side, image in (("left", frame.left), ("right", frame.right)):
            path = self.out / f"{kind}_{frame.seq:08d}_{side}.png"
            if not cv2.imwrite(str(path), image):
                raise OSError(f"cannot write {path}")

    def baseline(self, frame: Any) -> None:
        self._save("baseline", frame)

    def processed(self, frame: Any) -> None:
        self.processed_count += 1
        if self.processed_count % self.every == 0:
            self._save("frame", frame)
            self.saved += 1


@dataclass(frozen=True)
class RecordedPair:
    kind: str  # "baseline" or "frame"
    seq: int
    left: Path

    @property
    def right(self) -> Path:
        return self.left.with_name(self.left.name.replace("_left.png", "_right.png"))

    def load(self) -> tuple[Any, Any]:
        import cv2

        left, right = cv2.imread(str(self.left)), cv2.imread(str(self.right))
        if left is None or right is None:
            raise ValueError(f"{self.left.parent}: cannot read the {self.kind} pair {self.seq}")
        return left, right


def recorded_pairs(frames_dir: Path) -> Iterator[RecordedPair]:
    """Baselines and frames in camera order (a baseline before a frame of the same counter)."""
    pairs = []
    for path in Path(frames_dir).iterdir():
        m = _PAIR.match(path.name)
        if m:
            pairs.append(RecordedPair(m.group(1), int(m.group(2)), path))
    yield from sorted(pairs, key=lambda p: (p.seq, p.kind != "baseline"))
