"""Forward kinematics and Jacobians of the robot model in the task frame, with DQ Robotics.

DQ Robotics (the library of the seed paper) holds the chain: a ``DQ_SerialManipulatorDH`` with
the model's DH rows and joint types, its base frame set to the inverse of the task frame's
registration (so ``fkm`` gives the flange-to-tip pose in the task frame directly) and the tool
offset as its effector. Positions come out in mm, the tool axis (the effector's z: the burr's
axis, pointing from the flange to the tip, so (0, 0, -1) when the burr points down) as a unit
vector; the translation and line Jacobians are DQ Robotics' own.
"""

from __future__ import annotations

import math

import numpy as np
from dqrobotics import DQ, E_, k_, rotation, translation, vec3, vec4
from dqrobotics.robot_modeling import DQ_Kinematics, DQ_SerialManipulatorDH

from ards.bridge.model import RobotModel

PRISMATIC, REVOLUTE = 1.0, 0.0  # DQ Robotics' DH joint-type codes (row 5 of the DH matrix)


class Kinematics:
    def __init__(self, model: RobotModel) -> None:
        self.model = model
        dh = np.array(
            [
                [j.theta, j.d, j.a, j.alpha, PRISMATIC if j.type == "prismatic" else REVOLUTE]
                for j in model.joints
            ]
        ).T
        self.robot = DQ_SerialManipulatorDH(dh)
        reg = model.registration
        half = math.radians(reg.yaw_deg) / 2
        r = DQ([math.cos(half), 0, 0, math.sin(half)])
        t = DQ([0, *reg.origin_m])
        task_in_base = r + 0.5 * E_ * t * r
        self.robot.set_base_frame(task_in_base.conj())  # base pose in the task frame
        self.robot.set_reference_frame(task_in_base.conj())
        self.robot.set_effector(1 + 0.5 * E_ * DQ([0, *model.tool.offset_m]))
        self.lower = np.array([j.lower for j in model.joints])
        self.upper = np.array([j.upper for j in model.joints])
        self.max_velocity = np.array([j.max_velocity for j in model.joints])
        self.weights = np.array([j.weight for j in model.joints])

    @property
    def dof(self) -> int:
        return self.model.dof

    def pose(self, q: np.ndarray) -> DQ:
        return self.robot.fkm(np.asarray(q, dtype=float))

    def tip_mm(self, q: np.ndarray) -> np.ndarray:
        return vec3(translation(self.pose(q))) * 1e3

    def tip_and_axis(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = self.pose(q)
        r = rotation(x)
        return vec3(translation(x)) * 1e3, vec4(r * k_ * r.conj())[1:]

    def jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Tip position (mm), tool axis, and their Jacobians (3 x n: mm and 1 per joint unit)."""
        q = np.asarray(q, dtype=float)
        x = self.robot.fkm(q)
        j = self.robot.pose_jacobian(q)
        jt = DQ_Kinematics.translation_jacobian(j, x)[1:4] * 1e3
        jl = DQ_Kinematics.line_jacobian(j, x, k_)[1:4]  # the line's direction part
        r = rotation(x)
        return vec3(translation(x)) * 1e3, vec4(r * k_ * r.conj())[1:], jt, jl

    def manipulability(self, jt: np.ndarray) -> float:
        """Yoshikawa's measure of the weighted position Jacobian (mm per unit of weighted joint
        motion): sqrt(det(J W^-1 J^T)); zero at a singular configuration."""
        jw = jt / np.sqrt(self.weights)
        return math.sqrt(max(float(np.linalg.det(jw @ jw.T)), 0.0))
