"""Band-limited noise and the eggshell and bone colour maps the stereo scene is painted with.

Colour map guidance for scene authors: keep it band-limited (no detail sharper than about two
image pixels, 0.06 mm) as a real lens would; sharper detail aliases and costs depth precision.
``shell_texture`` makes a suitable one. Colours the default detector config expects (OpenCV HSV,
H 0..180): shell H 8..30, S >= 60, V >= 110; groove (exposed membrane) and drill bit have low
saturation (S < 50); the drill's shadow has V < 110.
"""

from __future__ import annotations

import cv2
import numpy as np

from sim_devices.rendering.bone import random_sutures, suture_shade, vascular_tint
from sim_devices.rendering.task_grid import TaskGrid


def smooth_noise(
    rng: np.random.Generator, shape: tuple[int, int], sigma_px: float, *, reduced: bool = False
) -> np.ndarray:
    """Zero-mean, unit-std Gaussian-blurred noise of ``shape``.

    ``reduced``: the fast path for large maps (float32 normals; a blur wider than 3 px is made
    at a resolution reduced by ``sigma_px // 3`` and scaled up, cubic: the same look, far
    cheaper). The two paths draw different numbers from ``rng``.
    """
    rows, cols = shape
    if not reduced:
        n = rng.standard_normal(shape).astype(np.float32)
        n = cv2.GaussianBlur(n, (0, 0), sigma_px)
    else:
        k = max(1, int(sigma_px // 3))
        small = rng.standard_normal((rows // k + 2, cols // k + 2), dtype=np.float32)
        small = cv2.GaussianBlur(small, (0, 0), sigma_px / k)
        n = small if k == 1 else cv2.resize(small, None, fx=k, fy=k, interpolation=cv2.INTER_CUBIC)
        n = np.ascontiguousarray(n[:rows, :cols])
    return n / max(float(n.std()), 1e-6)


def shell_texture(
    grid: TaskGrid,
    seed: int = 0,
    base_bgr: tuple[int, int, int] = (120, 165, 210),
    contrast: float = 0.22,
    feature_mm: float = 0.09,
) -> np.ndarray:
    """A band-limited eggshell-like colour map (uint8 BGR on ``grid``): speckle at two scales."""
    rng = np.random.default_rng(seed)
    rows, cols = grid.shape
    sig = max(feature_mm / grid.res_mm, 0.5)
    fine = smooth_noise(rng, grid.shape, sig, reduced=True)
    coarse = smooth_noise(rng, grid.shape, 4.0 * sig, reduced=True)
    hue = 0.04 * smooth_noise(rng, grid.shape, 6.0 * sig, reduced=True)
    shade = 1.0 + contrast * (0.8 * fine + 0.6 * coarse)
    out = np.empty((rows, cols, 3), np.float32)
    for c, b in enumerate(base_bgr):
        out[..., c] = b * shade * (1.0 + (c - 1) * hue)
    return np.clip(out, 0, 255).astype(np.uint8)


def bone_texture(
    grid: TaskGrid,
    seed: int = 0,
    base_bgr: tuple[int, int, int] = (150, 182, 214),
    path_radius_mm: float = 4.0,
) -> np.ndarray:
    """A band-limited mouse-skull colour map (uint8 BGR on ``grid``): ivory bone with a fine
    porous speckle, pink vascular patches and two sutures beside the path
    (``sim_devices.rendering.bone``). It stays inside the detector's default shell band
    (H 8..30, S >= 60, V >= 110), as ``shell_texture`` does, so the Deflection Detector
    segments bone as it segments shell."""
    rng = np.random.default_rng([seed, 0xB0E])
    rows, cols = grid.shape
    sig = max(0.07 / grid.res_mm, 0.5)  # porous speckle, ~0.07 mm
    fine = smooth_noise(rng, grid.shape, sig, reduced=True)
    coarse = smooth_noise(rng, grid.shape, 5.0 * sig, reduced=True)
    vessels = smooth_noise(rng, grid.shape, 1.0 / grid.res_mm, reduced=True)
    # Pores: sparse dark dots, blurred to the lens's two-pixel limit.
    pores = np.zeros(grid.shape, np.float32)
    n = int(40 * rows * cols * grid.res_mm**2)  # ~40 per mm^2
    pores[rng.integers(0, rows, n), rng.integers(0, cols, n)] = 1.0
    pores = cv2.GaussianBlur(pores, (0, 0), max(0.03 / grid.res_mm, 0.8))
    pores /= max(float(pores.max()), 1e-6)
    x, y = grid.coords()
    sutures = random_sutures(rng, path_radius_mm)
    shade = (1.0 + 0.12 * fine + 0.08 * coarse - 0.25 * pores) * suture_shade(x, y, sutures)
    out = shade[..., None] * np.asarray(base_bgr, np.float32) * vascular_tint(vessels, 0.035)
    return np.clip(out, 0, 255).astype(np.uint8)
