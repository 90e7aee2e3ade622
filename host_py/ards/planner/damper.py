"""The multimodal velocity damper that lowers each sample point's z once per drilling cycle.

A velocity damper (vector field inequalities, Marinho et al.) bounds how fast a distance d to a
boundary may shrink: d' >= -eta * (d - d_safe). Here the boundary is the floor below the point
(estimated surface minus the maximum shell thickness and a margin, so d_safe = 0 at the floor) and
time is counted in drilling cycles, so the discrete form is

    d_{k+1} - d_k >= -eta_m * d_k          with   d_k = z_k - z_floor.

Within that bound the point descends as fast as its mode allows:

    z_{k+1} = z_k - min(step_m, eta_m * d_k).

Because 0 <= eta_m <= 1, d_{k+1} >= (1 - eta_m) * d_k >= 0: z never passes the floor, and it
approaches it geometrically, ever more slowly. "Multimodal": the mode m switches with the point's
completion level c (the CNN's rating after the cycle) and with how deep the point already is:

    far   c <  near_level                    big step, high gain (most of the shell is left)
    near  near_level <= c < fine_level       half-way: smaller step
    fine  fine_level <= c < hold_level,      slow: the last of the shell, where over-drilling the
          or depth >= nominal thickness        membrane is the risk and the CNN is least reliable
    hold  c >= hold_level, or at the floor   no further descent

The depth rule makes a point that is already as deep as a nominal shell slow down even if the CNN
still rates it low (a thick spot, or a rating error).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ards.config import ConfigError


class DamperMode(IntEnum):
    FAR = 0
    NEAR = 1
    FINE = 2
    HOLD = 3


@dataclass
class ModeGains:
    step_mm: float = field(default=0.05, metadata={"min": 0.0})  # largest descent per cycle
    eta: float = field(default=0.5, metadata={"min": 0.0, "max": 1.0})  # damper gain per cycle


@dataclass
class DamperConfig:
    near_level: float = field(default=0.5, metadata={"min": 0.0, "max": 1.0})
    fine_level: float = field(default=0.8, metadata={"min": 0.0, "max": 1.0})
    hold_level: float = field(default=0.97, metadata={"min": 0.0, "max": 1.0})
    far: ModeGains = field(default_factory=lambda: ModeGains(0.015, 0.5))
    near: ModeGains = field(default_factory=lambda: ModeGains(0.012, 0.4))
    fine: ModeGains = field(default_factory=lambda: ModeGains(0.010, 0.35))

    def validate(self) -> None:
        if not self.near_level <= self.fine_level <= self.hold_level:
            raise ConfigError(
                f"damper levels = {self.near_level}, {self.fine_level}, {self.hold_level}: "
                "need near_level <= fine_level <= hold_level"
            )

    def gains(self, mode: DamperMode) -> ModeGains:
        if mode is DamperMode.FAR:
            return self.far
        if mode is DamperMode.NEAR:
            return self.near
        if mode is DamperMode.FINE:
            return self.fine
        return ModeGains(0.0, 0.0)


def modes(
    levels: ArrayLike,
    depth_mm: ArrayLike,
    distance_mm: ArrayLike,
    cfg: DamperConfig,
    nominal_thickness_mm: float,
) -> NDArray[np.int_]:
    """The damper mode of each point (DamperMode values)."""
    c = np.asarray(levels, dtype=float)
    depth = np.asarray(depth_mm, dtype=float)
    d = np.asarray(distance_mm, dtype=float)
    m = np.full(c.shape, int(DamperMode.FAR))
    m[c >= cfg.near_level] = DamperMode.NEAR
    m[c >= cfg.fine_level] = DamperMode.FINE
    m[(depth >= nominal_thickness_mm) & (m < DamperMode.FINE)] = DamperMode.FINE
    m[(c >= cfg.hold_level) | (d <= 0.0)] = DamperMode.HOLD
    return m


def descend(
    z_mm: ArrayLike,
    floor_mm: ArrayLike,
    surface_mm: ArrayLike,
    levels: ArrayLike,
    cfg: DamperConfig,
    nominal_thickness_mm: float,
) -> tuple[NDArray[np.float64], NDArray[np.int_]]:
    """One cycle of the damper: the new z of every point, and the mode each point was in."""
    z = np.asarray(z_mm, dtype=float)
    floor = np.asarray(floor_mm, dtype=float)
    d = np.maximum(z - floor, 0.0)
    m = modes(levels, np.asarray(surface_mm, dtype=float) - z, d, cfg, nominal_thickness_mm)
    step = np.array([cfg.gains(DamperMode(k)).step_mm for k in range(4)])[m]
    eta = np.array([cfg.gains(DamperMode(k)).eta for k in range(4)])[m]
    new_z = z - np.minimum(step, eta * d)
    # The bound keeps new_z >= floor; a point already below this floor (it was allowed deeper
    # before) holds where it is: the damper never lifts the path.
    return np.where(z < floor, z, np.maximum(new_z, floor)), m
