"""The surface estimate, found the way a rig finds it: touch-off.

Before drilling, the still drill descends slowly at a few points until the contact force passes
a small threshold; the tip's z at that moment is the surface there. The points lie on rings just
outside the drilling circle (on the outer shell: never in a groove that may already be there,
never on a flap that may already be loose and give way), each ring rotated half a step against
the last, plus the centre if asked. A quadric z = a + b x + c y + d x^2 + e x y + f y^2 is
fitted by least squares (a plane with fewer than 6 points). A quadric is what an egg or a skull
is locally (tilt and two curvatures); two rings of 6 over-determine it, and the fit residual
says when the surface is not what was assumed. The surface on the drilling circle is then an
interpolation between the rings' curvature and tilt, a fraction of a millimetre inside them.

The contact threshold biases the estimate low by threshold / local stiffness (a few micrometres
for a shell); it is small against the floor margin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


def spread_order(n: int) -> list[int]:
    """Indices 0..n-1 of points evenly spaced on a circle, each next one as far as possible from
    those taken (0, n/2, n/4, 3n/4, ...): the first three already span the ring, so a plane
    through them predicts the rest well."""
    order = [0]
    while len(order) < n:
        best = max(
            (i for i in range(n) if i not in order),
            key=lambda i: min(min((i - j) % n, (j - i) % n) for j in order),
        )
        order.append(best)
    return order


def touch_off_points(
    ring_points: int, radii_mm: list[float], centre: bool
) -> list[tuple[float, float]]:
    """Where to touch: the centre first (if asked), then each ring in spread order, ring j
    rotated by j / len(radii) of the angular step."""
    pts = [(0.0, 0.0)] if centre else []
    step = 2.0 * math.pi / ring_points
    for j, r in enumerate(radii_mm):
        for k in spread_order(ring_points):
            a = step * (k + j / len(radii_mm))
            pts.append((r * math.cos(a), r * math.sin(a)))
    return pts


def touch_upper_bound(
    contacts: list[tuple[float, float, float]],
    x: float,
    y: float,
    *,
    first_ring: int,
    ring_margin_mm: float,
    outer_margin_mm: float,
) -> float:
    """An upper bound of a convex specimen's surface at the next touch point (x, y), from the
    touches so far: the origin's height (0: the task origin is on the surface, the rings lie
    lower) until three touches span the first ring; then the plane through them plus
    ``ring_margin_mm`` (a plane through part of a ring misses an elliptic surface on its far
    side); once the first ring's ``first_ring`` touches (the centre's included) are complete, the
    plane through those alone plus ``outer_margin_mm``. A plane through a whole ring lies above
    the surface farther out except where the two curvatures differ most; a plane through the
    outer rings' touches too would sink below the next outer point."""
    if len(contacts) < 3:
        return 0.0
    if len(contacts) < first_ring:
        plane = SurfaceModel.fit(contacts, plane=True).at(x, y)
        return min(plane + ring_margin_mm, 0.0)
    plane = SurfaceModel.fit(contacts[:first_ring], plane=True).at(x, y)
    # Three points on a ring alias its ellipticity into the plane's tilt: the outer rings then
    # need the first ring's margin.
    margin = outer_margin_mm if first_ring >= 4 else ring_margin_mm
    return min(plane + margin, 0.0)


def _design(x: NDArray[np.float64], y: NDArray[np.float64], quadric: bool) -> NDArray[np.float64]:
    cols = [np.ones_like(x), x, y]
    if quadric:
        cols += [x * x, x * y, y * y]
    return np.column_stack(cols)


@dataclass(frozen=True)
class SurfaceModel:
    coefficients: tuple[float, ...]
    residual_rms_mm: float
    num_points: int

    @property
    def quadric(self) -> bool:
        return len(self.coefficients) == 6

    @classmethod
    def fit(cls, xyz: ArrayLike, *, plane: bool = False) -> SurfaceModel:
        """Least squares quadric, or plane if asked, with fewer than 6 points, or when the
        points lie on a single circle about the origin (there the constant and the curvature
        cannot be told apart)."""
        p = np.asarray(xyz, dtype=float).reshape(-1, 3)
        if p.shape[0] < 3:
            raise ValueError(f"need at least 3 touch-off points for a surface, got {p.shape[0]}")
        radii = np.hypot(p[:, 0], p[:, 1])
        quadric = not plane and p.shape[0] >= 6 and np.ptp(radii) > 1e-3
        a = _design(p[:, 0], p[:, 1], quadric)
        coef, *_ = np.linalg.lstsq(a, p[:, 2], rcond=None)
        res = p[:, 2] - a @ coef
        return cls(tuple(float(c) for c in coef), float(np.sqrt(np.mean(res**2))), p.shape[0])

    def __call__(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        xx = np.atleast_1d(np.asarray(x, dtype=float))
        yy = np.atleast_1d(np.asarray(y, dtype=float))
        z: NDArray[np.float64] = _design(xx, yy, self.quadric) @ np.asarray(self.coefficients)
        return z

    def at(self, x: float, y: float) -> float:
        return float(self(x, y)[0])
