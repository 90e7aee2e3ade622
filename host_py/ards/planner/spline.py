"""Kruger's constrained cubic spline, closed around the circle.

C. J. C. Kruger, "Constrained Cubic Spline Interpolation for Chemical Engineering Applications"
(2002). Each interval is a cubic Hermite piece; the slope at knot i is the harmonic mean of the two
neighbouring secants, and zero where the secants change sign (or one is flat):

    f'_i = 2 / (1/s_{i-1} + 1/s_i)   if s_{i-1} * s_i > 0,   else 0.

The harmonic mean is at most twice the smaller secant, so on every interval both end slopes lie in
[0, 2 * secant]: inside the Fritsch-Carlson monotonicity region [0, 3]. Each piece is therefore
monotone and the curve never leaves the range of its two neighbouring knots (no overshoot). The
curve is C1 (slopes are shared by the pieces that meet at a knot), not C2: Kruger trades the second
derivative's continuity for the absence of overshoot.

Closed: the knots are angles in [0, 2*pi), strictly increasing; the last piece runs from the last
knot to the first knot + 2*pi, and slopes at the first and last knots use the wrapped neighbours.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

TAU = 2.0 * math.pi


def kruger_slopes(
    secant_before: NDArray[np.float64], secant_after: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Slopes at knots from the secants before and after each knot (arrays of equal shape)."""
    same_sign = secant_before * secant_after > 0.0
    out = np.zeros_like(secant_before)
    a = secant_before[same_sign]
    b = secant_after[same_sign]
    out[same_sign] = 2.0 * a * b / (a + b)  # = 2 / (1/a + 1/b), without overflow
    return out


class ClosedConstrainedSpline:
    """Periodic (period 2*pi) constrained cubic spline through (angle_i, value_i)."""

    def __init__(self, angles: ArrayLike, values: ArrayLike) -> None:
        t = np.asarray(angles, dtype=float)
        y = np.asarray(values, dtype=float)
        if t.ndim != 1 or t.shape != y.shape or t.size < 3:
            raise ValueError("need matching 1-D arrays of at least 3 angles and values")
        if not (np.all(np.diff(t) > 0) and t[0] >= 0.0 and t[-1] < TAU):
            raise ValueError("angles must be strictly increasing within [0, 2*pi)")
        if not np.all(np.isfinite(y)):
            raise ValueError("values must be finite")
        self.angles = t
        self.values = y
        self._h = np.diff(np.append(t, t[0] + TAU))  # interval widths, wrapped
        self._secant = (np.roll(y, -1) - y) / self._h  # secant of interval i (knot i -> i+1)
        self.slopes = kruger_slopes(np.roll(self._secant, 1), self._secant)

    def _locate(self, theta: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
        th = np.mod(theta - self.angles[0], TAU) + self.angles[0]
        idx = np.searchsorted(self.angles, th, side="right") - 1
        idx = np.clip(idx, 0, self.angles.size - 1)
        u = (th - self.angles[idx]) / self._h[idx]
        return idx, np.clip(u, 0.0, 1.0)

    def __call__(self, theta: ArrayLike) -> NDArray[np.float64]:
        idx, u = self._locate(np.asarray(theta, dtype=float))
        h = self._h[idx]
        y0, y1 = self.values[idx], self.values[(idx + 1) % self.values.size]
        m0, m1 = self.slopes[idx], self.slopes[(idx + 1) % self.slopes.size]
        u2, u3 = u * u, u * u * u
        h00 = 2 * u3 - 3 * u2 + 1
        h10 = u3 - 2 * u2 + u
        h01 = -2 * u3 + 3 * u2
        h11 = u3 - u2
        value: NDArray[np.float64] = h00 * y0 + h10 * h * m0 + h01 * y1 + h11 * h * m1
        return value

    def derivative(self, theta: ArrayLike) -> NDArray[np.float64]:
        """d value / d angle."""
        idx, u = self._locate(np.asarray(theta, dtype=float))
        h = self._h[idx]
        y0, y1 = self.values[idx], self.values[(idx + 1) % self.values.size]
        m0, m1 = self.slopes[idx], self.slopes[(idx + 1) % self.slopes.size]
        u2 = u * u
        d00 = (6 * u2 - 6 * u) / h
        d10 = 3 * u2 - 4 * u + 1
        d01 = (-6 * u2 + 6 * u) / h
        d11 = 3 * u2 - 2 * u
        slope: NDArray[np.float64] = d00 * y0 + d10 * m0 + d01 * y1 + d11 * m1
        return slope
