"""Which sample points the drill hides from the overview camera.

Seen from above, the drill's shank (about 2.35 mm across) covers the path wherever the tip is
near it, and a patch under the shank cannot be rated. The supervisor knows the tip position
(ARM_STATE), so it can keep the previous level of the points this marks as hidden. The shank's
shadow is not covered here: the shipped model was trained with shadows across the path.
"""

from __future__ import annotations

import numpy as np

from ards.completion.patches import PATCH_SIDE_MM
from ards.drill_path import NUM_POINTS, RADIUS_MM, sample_points

SHANK_RADIUS_MM = 1.17


def patch_half_diagonal_mm(side_mm: float = PATCH_SIDE_MM) -> float:
    """Half the diagonal of a point's patch (``PatchSpec.side_mm``: the same at any radius):
    a tip farther than this plus the shank's radius from a point hides nothing of it."""
    return float(side_mm / 2 * np.sqrt(2))


PATCH_HALF_DIAGONAL_MM = patch_half_diagonal_mm()  # 1.13 mm


def points_clear_of_tool(
    tip_mm: np.ndarray,
    radius_mm: float = RADIUS_MM,
    num_points: int = NUM_POINTS,
    shank_radius_mm: float = SHANK_RADIUS_MM,
    patch_side_mm: float = PATCH_SIDE_MM,
) -> np.ndarray:
    """Boolean (num_points,): True where the point's patch (a square of side ``patch_side_mm``
    along the circle of ``radius_mm``, as ``ards.completion.patches`` cuts it) lies clear of the
    shank's disc in plan. The square, not its circumscribed circle: on a skull's r = 2 mm path
    the circle around a 1.6 mm patch reaches past the centre, where the bit waits while the
    overview is rated, though the patch itself stays clear of the shank."""
    tip = np.asarray(tip_mm, dtype=np.float64).ravel()[:2]
    pts = sample_points(radius_mm, num_points)
    radial = pts / np.linalg.norm(pts, axis=1, keepdims=True)
    tangent = np.stack([-radial[:, 1], radial[:, 0]], axis=1)
    rel = tip - pts
    # The tip in each patch's own axes, then its distance to the square.
    local = np.stack([np.sum(rel * tangent, axis=1), np.sum(rel * radial, axis=1)], axis=1)
    outside = np.maximum(np.abs(local) - patch_side_mm / 2, 0.0)
    return np.linalg.norm(outside, axis=1) > shank_radius_mm
