"""Patches around the sample points, the CNN's input.

Each patch is a square of side ``side_mm`` on the specimen (1.6 mm: the shipped model's),
resampled to ``size`` x ``size`` and turned so that the path runs along the patch's x axis and
the outward radial direction points down its y axis. Its side in image pixels comes from the
points themselves (their radius R in pixels) and the path's radius in mm: ``side_mm / r * R``.
Tying the patch to the path (not to the image axes or the pixel scale) keeps the CNN's input the
same across camera poses, zoom and image rotation. The side stays in mm, not a share of r,
because what the CNN sees, the groove, is as wide as the burr whatever the radius: on a skull's
r = 2 mm path a 0.4 r patch put the groove at twice the share of the patch the model learnt and
it rated deep grooves as uncut (model card, "Mouse skull"). Neighbouring patches overlap there.

The region around the path is first shrunk by an integer factor with area averaging (cheap,
and it removes the sensor noise and aliasing a direct resampling of a 4K frame would keep), then
all patches are sampled in a single ``cv2.remap`` call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ards.drill_path import RADIUS_MM

PATCH_SIDE_MM = 1.6  # the shipped model's (0.4 x the egg's r = 4 mm, what it was trained on)


@dataclass(frozen=True)
class PatchSpec:
    size: int = 32  # patch side in the CNN's input, pixels
    side_mm: float = PATCH_SIDE_MM  # patch side on the specimen, mm, whatever the path radius

    def __post_init__(self) -> None:
        if not (isinstance(self.size, int) and self.size >= 4):
            raise ValueError(f"PatchSpec.size = {self.size!r}: need an integer >= 4")
        if not (math.isfinite(self.side_mm) and self.side_mm > 0):
            raise ValueError(f"PatchSpec.side_mm = {self.side_mm!r}: need a positive length")

    def side_px(self, radius_px: float, radius_mm: float = RADIUS_MM) -> float:
        """The patch side in image pixels for a path of ``radius_mm`` seen ``radius_px`` wide."""
        if not (math.isfinite(radius_mm) and radius_mm > 0):
            raise ValueError(f"path radius {radius_mm!r} mm: need a positive length")
        # side_mm / r first: 1.6 / 4.0 is exactly 0.4, so an egg's patches stay bit-identical.
        return self.side_mm / radius_mm * radius_px


def _check_points(points_px: np.ndarray, width: int, height: int) -> np.ndarray:
    pts = np.asarray(points_px, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3:
        raise ValueError(f"points_px must have shape (N >= 3, 2), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("points_px contains non-finite values")
    outside = (pts[:, 0] < 0) | (pts[:, 0] > width - 1) | (pts[:, 1] < 0) | (pts[:, 1] > height - 1)
    if np.any(outside):
        i = int(np.argmax(outside))
        raise ValueError(
            f"sample point {i} at ({pts[i, 0]:.1f}, {pts[i, 1]:.1f}) px lies outside the "
            f"{width}x{height} image"
        )
    return pts


def patch_frames(points_px: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Per point the unit tangent and outward radial directions (N, 2) each, and the path
    radius in pixels, estimated from the points (a circle's centre is their centroid)."""
    pts = np.asarray(points_px, dtype=np.float64)
    centre = pts.mean(axis=0)
    radial = pts - centre
    dist = np.linalg.norm(radial, axis=1)
    radius = float(dist.mean())
    if radius < 4.0:
        raise ValueError(f"sample points span a radius of {radius:.1f} px: too small to rate")
    radial /= np.maximum(dist, 1e-9)[:, None]
    tangent = np.stack([-radial[:, 1], radial[:, 0]], axis=1)
    return tangent, radial, radius


def extract_patches(
    image: np.ndarray,
    points_px: np.ndarray,
    spec: PatchSpec | None = None,
    radius_mm: float = RADIUS_MM,
) -> np.ndarray:
    """Patches (N, size, size, 3) uint8 around each sample point of a BGR image; the points
    lie on a path of ``radius_mm`` (the calibration's)."""
    spec = spec or PatchSpec()
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"image must be HxWx3 uint8 BGR, got shape {img.shape} {img.dtype}")
    height, width = img.shape[:2]
    pts = _check_points(points_px, width, height)
    tangent, radial, radius = patch_frames(pts)
    side = spec.side_px(radius, radius_mm)  # patch side in image pixels
    step = side / spec.size  # image pixels per patch pixel
    factor = max(1, math.floor(step))
    # The region the patches can reach, whole multiples of the shrink factor.
    half = side * math.sqrt(0.5) + 2 * factor
    x0 = max(0, math.floor(pts[:, 0].min() - half))
    y0 = max(0, math.floor(pts[:, 1].min() - half))
    x1 = min(width, math.ceil(pts[:, 0].max() + half) + 1)
    y1 = min(height, math.ceil(pts[:, 1].max() + half) + 1)
    x1 = x0 + max(factor, (x1 - x0) // factor * factor)
    y1 = y0 + max(factor, (y1 - y0) // factor * factor)
    roi = img[y0 : min(y1, height), x0 : min(x1, width)]
    if factor > 1:
        roi = cv2.resize(
            roi, (roi.shape[1] // factor, roi.shape[0] // factor), interpolation=cv2.INTER_AREA
        )
    # Sampling grid: offsets of patch pixel centres from the point, in patch pixels.
    off = np.arange(spec.size, dtype=np.float64) - (spec.size - 1) / 2
    a = off[None, None, :]  # along the tangent (patch x)
    b = off[None, :, None]  # along the outward radial (patch y)
    gx = pts[:, 0, None, None] + step * (
        a * tangent[:, 0, None, None] + b * radial[:, 0, None, None]
    )
    gy = pts[:, 1, None, None] + step * (
        a * tangent[:, 1, None, None] + b * radial[:, 1, None, None]
    )
    # Into the coordinates of the shrunk region (pixel centres map to pixel centres).
    mx = ((gx - x0 + 0.5) / factor - 0.5).astype(np.float32).reshape(-1, spec.size)
    my = ((gy - y0 + 0.5) / factor - 0.5).astype(np.float32).reshape(-1, spec.size)
    out = cv2.remap(roi, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(len(pts), spec.size, spec.size, 3)


def to_input(patches: np.ndarray) -> np.ndarray:
    """uint8 patches (N, S, S, 3) BGR -> the CNN's input, float32 (N, 3, S, S) in 0..1."""
    return np.ascontiguousarray(patches.transpose(0, 3, 1, 2), dtype=np.float32) * np.float32(
        1.0 / 255.0
    )
