"""Trajectory planner: the multimodal velocity damper, Kruger's closed spline (the sample
points' geometry is ards.drill_path)."""

from __future__ import annotations

from ards.planner.damper import DamperConfig, DamperMode, ModeGains, descend, modes
from ards.planner.spline import ClosedConstrainedSpline, kruger_slopes
from ards.planner.thickness import ThicknessEstimateConfig, estimate_thickness
from ards.planner.trajectory import Path, PlannerConfig, TrajectoryPlanner

__all__ = [
    "ClosedConstrainedSpline",
    "DamperConfig",
    "DamperMode",
    "ModeGains",
    "Path",
    "PlannerConfig",
    "ThicknessEstimateConfig",
    "TrajectoryPlanner",
    "descend",
    "estimate_thickness",
    "kruger_slopes",
    "modes",
]
