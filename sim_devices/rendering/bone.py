"""A mouse skull's surface marks that both renderers draw: sutures and the vascular tint.

Sutures (sagittal, coronal, lambdoid) are the seams between the skull's plates: thin, darker,
interdigitated lines. A window is drilled clear of them, so ``random_sutures`` puts them beside
the path: one seam at 1.2-2.5 mm past the path radius, the other across it at 1.5-4 mm past it.
The vascular tint is the pink of the blood in the diploe showing through the thin bone, in
patches of about a millimetre. Both are functions of task-frame position, so the stereo texture
and the overview image of one skull agree where they overlap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Suture:
    """A seam: the line n . p = offset (n at ``angle_rad``) with a wiggle across it."""

    angle_rad: float
    offset_mm: float
    width_mm: float = 0.07  # the dark line's half width (Gaussian sd)
    wiggle_mm: float = 0.06  # interdigitation amplitude
    wavelength_mm: float = 0.45
    phase_rad: float = 0.0
    darkness: float = 0.28  # fraction of brightness lost on the seam


def random_sutures(rng: np.random.Generator, path_radius_mm: float) -> tuple[Suture, ...]:
    """Two seams beside the path of radius ``path_radius_mm``, at right angles to each other."""
    a = float(rng.uniform(0, 2 * math.pi))
    first = Suture(
        angle_rad=a,
        offset_mm=path_radius_mm + float(rng.uniform(1.2, 2.5)),
        wiggle_mm=float(rng.uniform(0.04, 0.08)),
        wavelength_mm=float(rng.uniform(0.35, 0.6)),
        phase_rad=float(rng.uniform(0, 2 * math.pi)),
        darkness=float(rng.uniform(0.2, 0.32)),
    )
    second = Suture(
        angle_rad=a + math.pi / 2 * float(rng.choice([-1.0, 1.0])),
        offset_mm=path_radius_mm + float(rng.uniform(1.5, 4.0)),
        wiggle_mm=float(rng.uniform(0.04, 0.08)),
        wavelength_mm=float(rng.uniform(0.35, 0.6)),
        phase_rad=float(rng.uniform(0, 2 * math.pi)),
        darkness=float(rng.uniform(0.15, 0.28)),
    )
    return first, second


def suture_shade(x: np.ndarray, y: np.ndarray, sutures: tuple[Suture, ...]) -> np.ndarray:
    """Brightness factor (float32, 1 off the seams) at task-frame points (broadcast x, y)."""
    x = np.asarray(x, np.float32)
    y = np.asarray(y, np.float32)
    shade = np.ones(np.broadcast_shapes(x.shape, y.shape), np.float32)
    for s in sutures:
        c, sn = np.float32(math.cos(s.angle_rad)), np.float32(math.sin(s.angle_rad))
        along = -sn * x + c * y
        k = np.float32(2 * math.pi / s.wavelength_mm)
        wig = s.wiggle_mm * (np.sin(k * along + s.phase_rad) + 0.4 * np.sin(2.7 * k * along))
        dist = c * x + sn * y - np.float32(s.offset_mm) - wig.astype(np.float32)
        shade *= 1 - np.float32(s.darkness) * np.exp(-0.5 * (dist / np.float32(s.width_mm)) ** 2)
    return shade


def vascular_tint(noise: np.ndarray, strength: float) -> np.ndarray:
    """Per-channel BGR factors (..., 3) from a unit-sd smooth noise field: pinker where the
    field is high (red up, green and a little blue down), clipped at 2 sd."""
    v = np.clip(noise, -2.0, 2.0).astype(np.float32)
    v = np.maximum(v, 0) * np.float32(strength)
    return np.stack([1 - 0.6 * v, 1 - 1.1 * v, 1 + v], axis=-1)
