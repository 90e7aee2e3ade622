"""The drilling path's geometry: the one definition the planner, the completion CNN, the
vision crop, the supervisor and the simulator's scorer share.

Task frame (DESIGN.md section 4): mm, z up, origin at the centre of the drilling circle. The
path is the circle of radius ``RADIUS_MM``; its ``NUM_POINTS`` sample points are evenly spaced
by angle, point k at ``2*pi*k/n``, point 0 at +x, counter-clockwise seen from above. The CNN
rates these points, the planner lowers them, the scorer scores them.

Two ways to name a point from a tip position, each for its own question:
``segment_index`` is the sample point at or before the tip's angle (the interval [k, k+1] the tip
is in: the planner's floor there is the lower of its two ends); ``nearest_point_index`` is the
closest sample point (which point's groove a force reading belongs to).
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
from numpy.typing import NDArray

RADIUS_MM: Final = 4.0  # the paper's 8 mm cranial window
NUM_POINTS: Final = 32  # the paper's sample points per path
TAU: Final = 2.0 * math.pi


def sample_angles(n: int = NUM_POINTS) -> NDArray[np.float64]:
    """Angles (rad) of n points evenly spaced around the circle, 0 at +x, counter-clockwise."""
    return TAU * np.arange(n) / n


def sample_points(radius_mm: float = RADIUS_MM, n: int = NUM_POINTS) -> NDArray[np.float64]:
    """The sample points in the task plane, shape (n, 2): columns x, y in mm."""
    a = sample_angles(n)
    return np.stack([radius_mm * np.cos(a), radius_mm * np.sin(a)], axis=1)


def segment_index(x: float, y: float, n: int = NUM_POINTS) -> int:
    """The sample point at or before the angle of (x, y), counter-clockwise."""
    theta = math.atan2(y, x) % TAU
    return int(theta / (TAU / n)) % n


def nearest_point_index(x: float, y: float, n: int = NUM_POINTS) -> int:
    """The sample point nearest in angle to (x, y) (halfway rounds to even, as round does)."""
    return round(math.atan2(y, x) % TAU / (TAU / n)) % n
