"""The completion dataset format: a directory of images and one ``annotations.jsonl``.

A lab fills it with its own annotated rig images; ``write_dataset`` writes any source's
labelled images in it (``ards completion dataset``: the simulator's). One JSON object per line::

    {"image": "img_00000.png",              # path relative to the directory
     "points_px": [[x, y], ...],            # the sample points' pixel positions (32 on the rig)
     "levels": [0.0, ...],                  # their completion levels, 0..1, same order
     "meta": {...}}                         # optional: anything (the simulator's seeds, crop)

Points run around the drilling circle in order (the simulator: point 0 at +x, counter-clockwise
seen from above). Images are anything OpenCV reads (PNG, JPEG); any size: a crop around the
path works as well as a full 4K frame. ``dataset.json`` (optional) describes how it was made;
its ``path_radius_mm`` (absent: the egg's 4 mm) is the drilling circle the points lie on.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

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


def dataset_radius_mm(directory: str | Path) -> float:
    """The path radius of a dataset's points: ``dataset.json``'s ``path_radius_mm``, else the
    egg's (a lab's dataset without the file, or one written before skulls)."""
    from ards.drill_path import RADIUS_MM

    info = Path(directory) / INFO
    if not info.is_file():
        return RADIUS_MM
    try:
        value = json.loads(info.read_text()).get("path_radius_mm", RADIUS_MM)
        radius = float(value)
    except (json.JSONDecodeError, AttributeError, TypeError, ValueError):
        raise DatasetError(f"{info}: path_radius_mm must be a number of mm") from None
    if not radius > 0:
        raise DatasetError(f"{info}: path_radius_mm = {value!r}: need a positive length")
    return radius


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


class LabelledImage(Protocol):
    """What ``write_dataset`` takes: an image, its points' positions and levels, and its meta
    (``meta["kind"]``, if there, is counted in the summary)."""

    image: np.ndarray
    points_px: np.ndarray
    levels: np.ndarray

    @property
    def pixels_per_mm(self) -> float: ...

    @property
    def meta(self) -> dict[str, Any]: ...


def write_dataset(
    out_dir: str | Path,
    frames: Iterable[LabelledImage],
    info: dict[str, Any],
    *,
    crop_margin_mm: float | None = 2.0,
    ext: str = ".png",
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Write ``frames`` as a new dataset; ``info`` (how they were made) goes into dataset.json.
    With ``crop_margin_mm`` the images are crops around the points (that margin beyond them;
    ``meta["crop_origin_px"]`` says where), else whole frames. ``progress`` gets the count."""
    info = {**info, "crop_margin_mm": crop_margin_mm, "format": ext.lstrip(".")}
    kinds: dict[str, int] = {}
    with DatasetWriter(out_dir, info) as writer:
        for fr in frames:
            img, pts = fr.image, fr.points_px
            origin = [0, 0]
            if crop_margin_mm is not None:
                m = crop_margin_mm * fr.pixels_per_mm
                h, w = img.shape[:2]
                x0, y0 = (max(0, int(v)) for v in np.floor(pts.min(axis=0) - m))
                x1 = min(w, int(np.ceil(pts[:, 0].max() + m)))
                y1 = min(h, int(np.ceil(pts[:, 1].max() + m)))
                img, pts, origin = img[y0:y1, x0:x1], pts - [x0, y0], [x0, y0]
            meta = {**fr.meta, "crop_origin_px": origin}
            writer.add(img, pts, fr.levels, meta, ext)
            if "kind" in meta:
                kinds[str(meta["kind"])] = kinds.get(str(meta["kind"]), 0) + 1
            if progress:
                progress(writer.count)
        count = writer.count
    return {"out": str(out_dir), "images": count, "kinds": kinds, **info}
