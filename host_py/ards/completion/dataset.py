"""The completion dataset format: a directory of images and one ``annotations.jsonl``.

A lab fills it with its own annotated rig images; the simulator writes the same format
(``ards completion dataset``). One JSON object per line::

    {"image": "img_00000.png",              # path relative to the directory
     "points_px": [[x, y], ...],            # the sample points' pixel positions (32 on the rig)
     "levels": [0.0, ...],                  # their completion levels, 0..1, same order
     "meta": {...}}                         # optional: anything (the simulator's seeds, crop)

Points run around the drilling circle in order (the simulator: point 0 at +x, counter-clockwise
seen from above). Images are anything OpenCV reads (PNG, JPEG); any size: a crop around the
path works as well as a full 4K frame. ``dataset.json`` (optional) describes how it was made.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ANNOTATIONS = "annotations.jsonl"
INFO = "dataset.json"


class DatasetError(ValueError):
    """A dataset is missing or malformed (names the file and line)."""


@dataclass
class Sample:
    image: Path
    points_px: np.ndarray  # (N, 2)
    levels: np.ndarray  # (N,)
    meta: dict[str, Any] = field(default_factory=dict)

    def load_image(self) -> np.ndarray:
        import cv2

        img = cv2.imread(str(self.image), cv2.IMREAD_COLOR)
        if img is None:
            raise DatasetError(f"{self.image}: cannot read image")
        return img


def _parse_line(root: Path, where: str, text: str) -> Sample:
    try:
        rec = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{where}: not valid JSON: {exc}") from None
    if not isinstance(rec, dict):
        raise DatasetError(f"{where}: expected a JSON object")
    for key in ("image", "points_px", "levels"):
        if key not in rec:
            raise DatasetError(f"{where}: missing {key!r}")
    try:
        pts = np.asarray(rec["points_px"], dtype=np.float64)
        lv = np.asarray(rec["levels"], dtype=np.float64)
    except (TypeError, ValueError):
        raise DatasetError(f"{where}: points_px and levels must be numbers") from None
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3:
        raise DatasetError(f"{where}: points_px must be a list of >= 3 [x, y] pairs")
    if lv.shape != (len(pts),):
        raise DatasetError(f"{where}: {lv.size} levels for {len(pts)} points")
    if not (np.all(np.isfinite(pts)) and np.all(np.isfinite(lv))):
        raise DatasetError(f"{where}: non-finite values")
    if np.any((lv < 0) | (lv > 1)):
        bad = float(lv[(lv < 0) | (lv > 1)][0])
        raise DatasetError(f"{where}: level {bad} outside 0..1")
    image = root / str(rec["image"])
    if not image.is_file():
        raise DatasetError(f"{where}: image {image} does not exist")
    meta = rec.get("meta", {})
    return Sample(image, pts, lv, meta if isinstance(meta, dict) else {})


def read_dataset(directory: str | Path) -> list[Sample]:
    """All samples of a dataset directory, validated."""
    root = Path(directory)
    ann = root / ANNOTATIONS
    if not ann.is_file():
        raise DatasetError(f"{ann} does not exist (a dataset is a directory with {ANNOTATIONS})")
    samples = []
    for n, line in enumerate(ann.read_text().splitlines(), start=1):
        if line.strip():
            samples.append(_parse_line(root, f"{ann}:{n}", line))
    if not samples:
        raise DatasetError(f"{ann}: no samples")
    return samples


class DatasetWriter:
    """Appends images and their annotation lines to a dataset directory."""

    def __init__(self, directory: str | Path, info: dict[str, Any] | None = None) -> None:
        self.root = Path(directory)
        self.root.mkdir(parents=True, exist_ok=True)
        if (self.root / ANNOTATIONS).exists():
            raise DatasetError(f"{self.root / ANNOTATIONS} exists: write to a new directory")
        if info is not None:
            (self.root / INFO).write_text(json.dumps(info, indent=2) + "\n")
        self._file = (self.root / ANNOTATIONS).open("w")
        self.count = 0

    def add(
        self,
        image: np.ndarray,
        points_px: np.ndarray,
        levels: np.ndarray,
        meta: dict[str, Any] | None = None,
        ext: str = ".png",
    ) -> Path:
        import cv2

        name = f"img_{self.count:05d}{ext}"
        params = (
            [cv2.IMWRITE_PNG_COMPRESSION, 1] if ext == ".png" else [cv2.IMWRITE_JPEG_QUALITY, 95]
        )
        if not cv2.imwrite(str(self.root / name), image, params):
            raise DatasetError(f"cannot write {self.root / name}")
        rec = {
            "image": name,
            "points_px": np.round(np.asarray(points_px, dtype=float), 3).tolist(),
            "levels": np.round(np.asarray(levels, dtype=float), 5).tolist(),
            "meta": meta or {},
        }
        self._file.write(json.dumps(rec) + "\n")
        self._file.flush()
        self.count += 1
        return self.root / name

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
