"""The drill bit as the cameras see it (one description for the stereo and overview renderers)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class DrillBit:
    """The drill bit: a ball burr whose lowest point is ``tip_mm`` (task frame), on a shank.

    The stereo renderer draws it as a vertical cylinder of the burr's radius ``radius_mm`` and
    ``length_mm`` long above the tip; the overview renderer, seen from above, as the burr inside
    the shank (``shank_radius_mm``) and the shank's shadow from ``shank_offset_mm`` above the tip.
    """

    tip_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius_mm: float = 0.25  # the burr's
    length_mm: float = 15.0  # visible length above the tip (the chuck is out of view)
    shank_radius_mm: float = 1.17  # 2.35 mm shank
    shank_offset_mm: float = 0.8  # the shank widens this far above the burr
