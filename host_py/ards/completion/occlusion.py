"""Which sample points the drill hides from the overview camera.

Seen from above, the drill's shank (about 2.35 mm across) covers the path wherever the tip is
near it, and a patch under the shank cannot be rated. The supervisor knows the tip position
(ARM_STATE), so it can keep the previous level of the points this marks as hidden. The shank's
shadow is not covered here: the shipped model was trained with shadows across the path.
"""

from __future__ import annotations

import numpy as np

from ards.completion.patches import PatchSpec
from ards.drill_path import NUM_POINTS, RADIUS_MM, sample_points

SHANK_RADIUS_MM = 1.17


def patch_half_diagonal_mm(radius_mm: float = RADIUS_MM) -> float:
    """Half the diagonal of a point's patch (the patch spec's side: 0.4 r, PatchSpec)."""
    return float(PatchSpec().side_over_radius * radius_mm / 2 * np.sqrt(2))


PATCH_HALF_DIAGONAL_MM = patch_half_diagonal_mm()  # at r = 4 mm


def points_clear_of_tool(
    tip_mm: np.ndarray,
    radius_mm: float = RADIUS_MM,
    num_points: int = NUM_POINTS,
    shank_radius_mm: float = SHANK_RADIUS_MM,
) -> np.ndarray:
    """Boolean (num_points,): True where the point's patch (of the circle of ``radius_mm``)
    lies clear of the shank in plan."""
    tip = np.asarray(tip_mm, dtype=np.float64).ravel()[:2]
    pts = sample_points(radius_mm, num_points)
    dist = np.linalg.norm(pts - tip, axis=1)
    return dist > shank_radius_mm + patch_half_diagonal_mm(radius_mm)
