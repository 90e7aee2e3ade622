"""The trajectory planner: 32 sample points on the circle, their z lowered per cycle by the
multimodal velocity damper, joined by Kruger's closed constrained spline into the drilling path.

Task frame (DESIGN.md section 4): mm, z up, origin at the circle's centre on the estimated
surface. The points' geometry is ards.drill_path's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ards import drill_path
from ards.config import ConfigError
from ards.planner.damper import DamperConfig, descend
from ards.planner.spline import ClosedConstrainedSpline
from ards.planner.thickness import ThicknessEstimateConfig, estimate_thickness


@dataclass
class PlannerConfig:
    radius_mm: float = field(default=drill_path.RADIUS_MM, metadata={"min": 0.5})
    num_points: int = field(default=drill_path.NUM_POINTS, metadata={"min": 4})
    # Dense path resolution: points per interval between two sample points.
    path_points_per_segment: int = field(default=8, metadata={"min": 1})
    # The floor under each point: its estimated surface minus (estimated thickness + through
    # margin) once the drilling history gives a thickness estimate (thickness.py); before that,
    # minus (maximum thickness + margin), which the path cannot reach in the few cycles it takes
    # to have an estimate. A specimen rated before drilling (seed) has no history: its floor uses
    # the thinnest shell, so the burr never reaches the membrane of a thin one.
    thickness_min_mm: float = field(default=0.30, metadata={"min": 0.0})
    thickness_nominal_mm: float = field(default=0.35, metadata={"min": 0.0})
    thickness_max_mm: float = field(default=0.40, metadata={"min": 0.0})
    floor_margin_mm: float = field(default=0.05, metadata={"min": 0.0})
    through_margin_mm: float = field(default=0.015, metadata={"min": 0.0})
    thickness: ThicknessEstimateConfig = field(default_factory=ThicknessEstimateConfig)
    # A specimen rated before the first cycle (already partly drilled) starts from a path at a
    # uniform depth below the surface: the level of its best-cut points (the seed_quantile of the
    # ratings) times the thinnest shell (so a groove rated complete is never followed past a thin
    # shell's inner surface). Points rated higher start deeper. The low spots of the groove
    # (bridges) are then below the path and the next passes cut them.
    seed_quantile: float = field(default=0.75, metadata={"min": 0.0, "max": 1.0})
    damper: DamperConfig = field(default_factory=DamperConfig)

    def validate(self) -> None:
        if not self.thickness_min_mm <= self.thickness_nominal_mm:
            raise ConfigError(
                f"planner.thickness_min_mm = {self.thickness_min_mm}: "
                f"must be <= thickness_nominal_mm ({self.thickness_nominal_mm})"
            )
        if self.thickness_nominal_mm > self.thickness_max_mm:
            raise ConfigError(
                f"planner.thickness_nominal_mm = {self.thickness_nominal_mm}: "
                f"must be <= thickness_max_mm ({self.thickness_max_mm})"
            )

    @property
    def floor_depth_mm(self) -> float:
        return self.thickness_max_mm + self.floor_margin_mm


@dataclass(frozen=True)
class Path:
    cycle: int
    angles: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    z: NDArray[np.float64]

    def waypoints(self) -> NDArray[np.float64]:
        """(N+1, 3) points once around the circle, the first repeated at the end."""
        pts = np.column_stack([self.x, self.y, self.z])
        return np.vstack([pts, pts[:1]])


class TrajectoryPlanner:
    """Holds the z of every sample point and turns completion levels into the next path."""

    def __init__(self, cfg: PlannerConfig, surface_mm: ArrayLike) -> None:
        surface = np.asarray(surface_mm, dtype=float)
        if surface.shape != (cfg.num_points,) or not np.all(np.isfinite(surface)):
            raise ValueError(f"need {cfg.num_points} finite surface heights, got {surface.shape}")
        self.cfg = cfg
        self.angles = drill_path.sample_angles(cfg.num_points)
        self.x, self.y = drill_path.sample_points(cfg.radius_mm, cfg.num_points).T
        self.surface = surface.copy()
        # floor: the deepest any point may go (the guard's limit); floor_safe: how deep a point
        # may go without the drill feeling bone there in its last pass. The same on a fresh egg.
        self.floor = surface - cfg.floor_depth_mm
        self.floor_safe = self.floor.copy()
        self.z = surface.copy()  # nothing drilled yet
        self.levels = np.zeros(cfg.num_points)
        self.modes = np.zeros(cfg.num_points, dtype=int)
        self.cycle = 0
        self.seeded = False
        self.thickness = np.full(cfg.num_points, np.nan)  # estimated, mm (NaN: not yet)
        self._history: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = []

    def seed(self, levels: ArrayLike) -> NDArray[np.float64]:
        """Start from a specimen's rating before drilling (see ``seed_quantile``); never
        raises a point, never goes below the floor; no cycle is counted."""
        c = np.clip(np.asarray(levels, dtype=float), 0.0, 1.0)
        if c.shape != (self.cfg.num_points,):
            raise ValueError(f"need {self.cfg.num_points} completion levels, got {c.shape}")
        self.levels = c
        level = np.maximum(c, float(np.quantile(c, self.cfg.seed_quantile)))
        if float(np.quantile(c, self.cfg.seed_quantile)) < self.cfg.thickness.band[0]:
            return self.z.copy()  # an undrilled specimen (ratings at the CNN's noise floor)
        self.seeded = True
        cfg = self.cfg
        t_min = cfg.thickness_min_mm
        # No history, so no thickness estimate: without contact a point stops at the thinnest
        # shell; where the drill still cuts bone it may go on to the thickest.
        self.floor_safe = np.maximum(self.floor, self.surface - (t_min + cfg.through_margin_mm))
        deep = min(cfg.thickness_max_mm + cfg.through_margin_mm, cfg.floor_depth_mm)
        self.floor = np.maximum(self.floor, self.surface - deep)
        z = self.surface - level * t_min
        self.z = np.maximum(np.minimum(self.z, z), self.floor_safe)
        return self.z.copy()

    def _update_floor(self) -> None:
        """The floor from the thickness estimate, where there is one (never deeper than the
        configured limit, never shallower than the thinnest shell)."""
        cfg = self.cfg
        if not cfg.thickness.enabled or len(self._history) < cfg.thickness.min_samples:
            return
        levels = np.array([h[0] for h in self._history])
        depths = np.array([h[1] for h in self._history])
        t = estimate_thickness(levels, depths, cfg.thickness)
        known = ~np.isnan(t)
        if not known.any():
            return
        t = np.clip(t, cfg.thickness_min_mm, cfg.thickness_max_mm)
        self.thickness = np.where(known, t, self.thickness)
        depth = np.minimum(t + cfg.through_margin_mm, cfg.floor_depth_mm)
        # A new estimate never puts the floor above where the path already is (the guard must
        # keep accepting the path it was given).
        est = np.minimum(self.surface - depth, self.z)
        self.floor = np.where(known, est, self.floor)
        self.floor_safe = self.floor.copy()

    def update(
        self, levels: ArrayLike, *, rated: bool = True, contact: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """Apply one damper step for the given completion levels; returns the new z per point.

        ``rated``: the levels rate the path just drilled (they enter the thickness estimate);
        False when they are the last ratings reused (recognition suspended). ``contact``: per
        point, whether the drill felt bone there in the last pass (lets a point below
        ``floor_safe``)."""
        c = np.asarray(levels, dtype=float)
        if c.shape != (self.cfg.num_points,):
            raise ValueError(f"need {self.cfg.num_points} completion levels, got {c.shape}")
        self.levels = np.clip(c, 0.0, 1.0)
        if rated and not self.seeded:
            self._history.append((self.levels.copy(), self.surface - self.z))
            self._update_floor()
        floor = self.floor_safe
        if contact is not None:
            floor = np.where(np.asarray(contact, dtype=bool), self.floor, self.floor_safe)
        self.z, self.modes = descend(
            self.z,
            floor,
            self.surface,
            self.levels,
            self.cfg.damper,
            self.cfg.thickness_nominal_mm,
        )
        self.cycle += 1
        return self.z.copy()

    def spline(self) -> ClosedConstrainedSpline:
        return ClosedConstrainedSpline(self.angles, self.z)

    def path(self) -> Path:
        n = self.cfg.num_points * self.cfg.path_points_per_segment
        a = drill_path.sample_angles(n)
        z = self.spline()(a)
        r = self.cfg.radius_mm
        return Path(self.cycle, a, r * np.cos(a), r * np.sin(a), z)

    def floor_at(self, x: float, y: float) -> float:
        """The floor at the angle of (x, y): the lower of the two neighbouring points' floors.

        The path between two points stays within their z range (Kruger: no overshoot), and each
        point's z is at or above its floor, so the path is at or above this everywhere.
        """
        n = self.cfg.num_points
        i = drill_path.segment_index(x, y, n)
        return float(min(self.floor[i], self.floor[(i + 1) % n]))
