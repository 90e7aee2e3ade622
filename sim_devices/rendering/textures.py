"""Band-limited noise and the eggshell colour map the stereo scene is painted with.

Colour map guidance for scene authors: keep it band-limited (no detail sharper than about two
image pixels, 0.06 mm) as a real lens would; sharper detail aliases and costs depth precision.
``shell_texture`` makes a suitable one. Colours the default detector config expects (OpenCV HSV,
H 0..180): shell H 8..30, S >= 60, V >= 110; groove (exposed membrane) and drill bit have low
saturation (S < 50); the drill's shadow has V < 110.
"""

from __future__ import annotations

import cv2
import numpy as np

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
