"""The robot model of the arm bridge, from a TOML file (deploy/rig/robot_cvr038.toml).

Standard Denavit-Hartenberg rows (theta offset, d, a, alpha; metres and radians, as DQ Robotics'
``DQ_SerialManipulatorDH`` takes them), per joint its position and velocity limits and a weight
(how much the redundancy resolution prefers not to move it), the tool offset from the flange to
the burr tip, the registration of the task frame in the robot's base frame, the task-frame
workspace box and the controller's bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ards.config import ConfigError, from_mapping, read_toml

POSITIVE = {"min": 1e-9}


@dataclass
class JointConfig:
    name: str = ""
    type: str = field(default="revolute", metadata={"choices": ("revolute", "prismatic")})
    theta: float = 0.0  # rad (the constant angle of a prismatic joint; the offset of a revolute)
    d: float = 0.0  # m (the offset of a prismatic joint)
    a: float = 0.0  # m
    alpha: float = 0.0  # rad
    lower: float = -math.pi  # rad or m
    upper: float = math.pi
    max_velocity: float = field(default=1.0, metadata=POSITIVE)  # rad/s or m/s
    weight: float = field(default=1.0, metadata=POSITIVE)  # >1: moved less by the redundancy

    def validate(self) -> None:
        if self.lower >= self.upper:
            raise ConfigError(f"joint {self.name!r}: lower = {self.lower} must be < upper")


@dataclass
class ToolConfig:
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.06)  # flange -> burr tip, flange frame


@dataclass
class RegistrationConfig:
    """Where the task frame (mm, z up, origin at the drilling circle's centre) is in the robot's
    base frame: its origin (m) and its rotation about the base's z (deg). Both z axes are up."""

    origin_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0


@dataclass
class ControlConfig:
    rate_hz: float = field(default=100.0, metadata=POSITIVE)  # the driver's nominal rate
    max_speed_mm_s: float = field(default=10.0, metadata=POSITIVE)
    default_speed_mm_s: float = field(default=5.0, metadata=POSITIVE)
    max_accel_mm_s2: float = field(default=50.0, metadata=POSITIVE)
    velocity_timeout_s: float = field(default=0.5, metadata=POSITIVE)
    safe_height_mm: float = 5.0
    workspace_min_mm: tuple[float, float, float] = (-15.0, -15.0, -3.0)
    workspace_max_mm: tuple[float, float, float] = (15.0, 15.0, 30.0)
    settled_mm: float = field(default=0.005, metadata=POSITIVE)  # "not moving" within this
    axis_weight_mm: float = field(default=100.0, metadata=POSITIVE)  # 1 rad of tilt ~ this many mm
    damping_mm: float = field(default=5.0, metadata=POSITIVE)  # DLS damping at the bound
    # Manipulability (position rows, relative to the home posture's): damping grows and the
    # speed drops below ``slow_below``; below ``fault_below`` the arm stops (a singular fault).
    slow_below: float = field(default=0.3, metadata={"min": 0.0, "max": 1.0})
    fault_below: float = field(default=0.05, metadata={"min": 0.0, "max": 1.0})
    # Joint targets move at most this fraction of a joint's velocity limit: the servo's jitter
    # can deliver two targets in one of its cycles.
    joint_speed_fraction: float = field(default=0.8, metadata={"min": 0.01, "max": 1.0})
    joint_margin: float = field(default=0.02, metadata={"min": 0.0})  # rad or m inside a limit
    posture_gain: float = field(default=0.5, metadata={"min": 0.0})  # 1/s, null-space -> home
    tracking_bound_mm: float = field(default=1.0, metadata=POSITIVE)
    driver_timeout_s: float = field(default=0.1, metadata=POSITIVE)  # joint states silent
    ik_iterations: int = field(default=200, metadata={"min": 1})  # a MOVE_TO target's check


@dataclass
class RobotModel:
    name: str = ""
    joints: list[JointConfig] = field(default_factory=list)
    tool: ToolConfig = field(default_factory=ToolConfig)
    registration: RegistrationConfig = field(default_factory=RegistrationConfig)
    home_q: list[float] = field(default_factory=list)  # the posture the null space pulls toward
    control: ControlConfig = field(default_factory=ControlConfig)

    @property
    def dof(self) -> int:
        return len(self.joints)

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]

    def validate(self) -> None:
        if not self.joints:
            raise ConfigError("joints: the model has no joints")
        if self.home_q and len(self.home_q) != self.dof:
            raise ConfigError(f"home_q = {self.home_q}: expected {self.dof} values")
        for j, q in zip(self.joints, self.home_q):
            if not j.lower <= q <= j.upper:
                raise ConfigError(f"home_q: {j.name} = {q} is outside {j.lower}..{j.upper}")


def model_from_mapping(data: dict[str, Any], where: str = "") -> RobotModel:
    data = dict(data)
    rows = data.pop("joints", [])
    if not isinstance(rows, list):
        raise ConfigError(f"joints = {rows!r}: expected an array of tables ([[joints]])")
    joints = [from_mapping(JointConfig, row, f"joints[{k}]") for k, row in enumerate(rows)]
    return from_mapping(RobotModel, data | {"joints": joints}, where)


def load_model(path: str | Path) -> RobotModel:
    data = read_toml(path)
    try:
        return model_from_mapping(data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def default_model_path() -> Path:
    """The shipped CVR038 model (deploy/rig/robot_cvr038.toml in a source checkout)."""
    return Path(__file__).resolve().parents[3] / "deploy" / "rig" / "robot_cvr038.toml"
