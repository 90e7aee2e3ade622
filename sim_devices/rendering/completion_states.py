"""Completion states around the path for datasets and tests: per-angle levels and thickness."""

from __future__ import annotations

import math

import numpy as np

COMPLETION_KINDS = ("even", "uneven", "partial_lap", "bridges", "irregular")


def random_completion(rng: np.random.Generator, bins: int = 720) -> np.ndarray:
    """A plausible per-angle completion state (``bins`` values, 0..1), see ``random_state``."""
    return random_state(rng, bins)[0]


def random_state(rng: np.random.Generator, bins: int = 720) -> tuple[np.ndarray, str]:
    """A completion state and its kind: an even groove, a smoothly uneven one, a partial lap
    (a deeper arc), bridges (narrow shallow spots in a deep groove) or a fully irregular one."""
    theta = np.arange(bins) * (2 * math.pi / bins)
    kind = str(rng.choice(COMPLETION_KINDS, p=[0.15, 0.25, 0.2, 0.2, 0.2]))
    level = float(rng.uniform(0.0, 1.0))

    def fourier(amp: float, orders: int = 3) -> np.ndarray:
        out = np.zeros(bins)
        for k in range(1, orders + 1):
            out += rng.normal(0, amp / k) * np.cos(k * theta + rng.uniform(0, 2 * math.pi))
        return out

    def arc(start: float, span: float, edge: float) -> np.ndarray:
        """1 inside the arc [start, start+span], 0 outside, with smooth edges (rad)."""
        d = (theta - start) % (2 * math.pi)
        rise = np.clip(d / edge, 0, 1)
        fall = np.clip((span - d) / edge, 0, 1)
        return np.minimum(rise, fall) * (d <= span)

    if kind == "even":
        c = np.full(bins, level) + fourier(0.02)
    elif kind == "uneven":
        c = level + fourier(rng.uniform(0.05, 0.2))
    elif kind == "partial_lap":
        low = rng.uniform(0.0, 0.8)
        extra = rng.uniform(0.1, 0.4)
        c = low + extra * arc(
            rng.uniform(0, 2 * math.pi), rng.uniform(0.5, 5.5), rng.uniform(0.1, 0.5)
        )
        c = c + fourier(0.03)
    elif kind == "bridges":
        c = rng.uniform(0.6, 1.0) + fourier(0.04)
        for _ in range(rng.integers(1, 4)):
            depth = rng.uniform(0.2, 0.9)
            span = rng.uniform(0.15, 0.6)
            c = c - depth * arc(rng.uniform(0, 2 * math.pi), span, span / 2.5)
    else:
        c = level + fourier(rng.uniform(0.2, 0.5), orders=6)
    return np.clip(c, 0.0, 1.0).astype(np.float32), kind


def random_thickness(rng: np.random.Generator, bins: int = 72) -> np.ndarray:
    """Shell thickness around the path, mm: 0.3 to 0.4 on average, varying smoothly."""
    theta = np.arange(bins) * (2 * math.pi / bins)
    t = np.full(bins, rng.uniform(0.3, 0.4))
    for k in (1, 2, 3):
        t += rng.normal(0, 0.02 / k) * np.cos(k * theta + rng.uniform(0, 2 * math.pi))
    return np.clip(t, 0.26, 0.44).astype(np.float32)
