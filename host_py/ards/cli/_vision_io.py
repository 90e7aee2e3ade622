"""Shared helpers of the vision commands (depth, deflection, calibrate): image and file input."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ards.cli import CliError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def read_image(path: str | Path, what: str) -> np.ndarray:
    """A BGR uint8 image, or CliError naming the argument and the file."""
    import cv2

    p = Path(path)
    if not p.is_file():
        raise CliError(f"{what}: {p} does not exist")
    img = cv2.imread(str(p), cv2.IMREAD_COLOR)
    if img is None:
        raise CliError(f"{what}: {p} is not an image OpenCV can read")
    return img


def load_calibration(path: str | Path) -> Any:
    from ards.vision import StereoCalibration

    p = Path(path)
    if not p.is_file():
        raise CliError(f"--calib: {p} does not exist")
    try:
        return StereoCalibration.load(p)
    except ValueError as exc:
        raise CliError(f"--calib: {exc}") from None


def images_in(directory: str | Path, what: str) -> list[Path]:
    d = Path(directory)
    if not d.is_dir():
        raise CliError(f"{what}: {d} is not a directory")
    files = sorted(p for p in d.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise CliError(f"{what}: no images ({', '.join(IMAGE_SUFFIXES)}) in {d}")
    return files


def finite_stats(a: np.ndarray) -> dict[str, float | int | None]:
    """Summary statistics of the finite values of an array (None when there are none)."""
    v = a[np.isfinite(a)]
    if v.size == 0:
        return {
            "valid_px": 0,
            "valid_fraction": 0.0,
            "min": None,
            "max": None,
            "mean": None,
            "median": None,
            "std": None,
        }
    return {
        "valid_px": int(v.size),
        "valid_fraction": float(v.size / a.size),
        "min": float(v.min()),
        "max": float(v.max()),
        "mean": float(v.mean()),
        "median": float(np.median(v)),
        "std": float(v.std()),
    }
