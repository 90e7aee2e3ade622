"""Where Safe Palpation presses: the strategic points.

The paper presses 4 strategic points along the flap's edge to maximise the chance of seeing a
deflection when the cut is uneven. Strategy ``lowest_completion`` (the default): the circle is
cut into ``num_points`` equal sectors (the first starting at ``sector_offset_deg``, counter-
clockwise from +x); in each sector the press goes next to the sample point the CNN rated least
complete, ``inset_mm`` inside the path (on the flap, off the groove). The least complete spots
are where bridges hold the flap, so a flap still held anywhere is tested where it is held, and a
flap held by a single bridge hinges under the presses in the other sectors (3 of 4 detachable, as
the paper counts it). Strategy ``fixed`` presses at the configured angles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ards.drill_path import sample_angles


@dataclass(frozen=True)
class StrategicPoint:
    sample_index: int  # the sample point it sits next to (-1 for fixed angles)
    angle_rad: float
    x_mm: float
    y_mm: float


def strategic_points(
    levels: ArrayLike,
    *,
    radius_mm: float,
    num_points: int,
    strategy: str,
    inset_mm: float,
    sector_offset_deg: float = 0.0,
    fixed_angles_deg: list[float] | None = None,
) -> list[StrategicPoint]:
    c = np.asarray(levels, dtype=float)
    r = max(radius_mm - inset_mm, 0.0)
    if strategy == "fixed":
        angles = [math.radians(a) for a in (fixed_angles_deg or [])]
        return [StrategicPoint(-1, a, r * math.cos(a), r * math.sin(a)) for a in angles]
    if strategy != "lowest_completion":
        raise ValueError(f"unknown palpation strategy {strategy!r}")
    n = c.size
    theta = sample_angles(n)
    offset = math.radians(sector_offset_deg)
    sector = (np.mod(theta - offset, 2 * math.pi) // (2 * math.pi / num_points)).astype(int)
    out = []
    for s in range(num_points):
        members = np.flatnonzero(sector == s)
        if members.size == 0:  # more sectors than sample points: press mid-sector
            a = offset + (s + 0.5) * 2 * math.pi / num_points
            out.append(StrategicPoint(-1, a, r * math.cos(a), r * math.sin(a)))
            continue
        i = int(members[np.argmin(c[members])])  # the lowest index among equals
        a = float(theta[i])
        out.append(StrategicPoint(i, a, r * math.cos(a), r * math.sin(a)))
    return out
