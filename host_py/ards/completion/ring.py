"""Values around the drilling circle: sampled at angles 2*pi*i/M, read at any angle.

A completion state or a thickness profile is M values at 2*pi*i/M (0 at +x, counter-clockwise
seen from above); the simulator renders from them and the CLI reads the sample points' levels
from them.
"""

from __future__ import annotations

import math

import numpy as np


def periodic_interp(values: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Values sampled at angles 2*pi*i/M, linearly interpolated (periodically) at ``theta``."""
    v = np.asarray(values, dtype=np.float32).ravel()
    m = v.size
    if m == 0:
        raise ValueError("need at least one value around the circle")
    pos = (np.asarray(theta, dtype=np.float32) % np.float32(2 * math.pi)) * np.float32(
        m / (2 * math.pi)
    )
    i0 = np.floor(pos).astype(np.int64) % m
    frac = pos - np.floor(pos)
    return v[i0] * (1 - frac) + v[(i0 + 1) % m] * frac
