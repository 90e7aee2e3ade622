"""A simulated robot driver in joint space: the world's arm when the bridge drives the drill.

Each joint is a position servo: a joint target (from the driver transport: SmartArmStack's
``set/target_joint_positions``) takes effect ``latency + U(0, jitter)`` after it arrived (the
robot controller's own cycle), then the joint moves toward it at no more than its velocity
limit, and it stops hard at its position limits (the robot's own limit switches: the bridge must
never command past them). Joint states and the position limits go out on the transport at every
physics step (the driver's rate). The tip is the forward kinematics of the joints in the task
frame, through the same robot model the bridge uses (a real robot's calibration error is not
modelled). An injected drive fault holds the joints and silences the joint states, which is what
a bridge sees when the robot controller faults or its driver dies.

It has the task-space arm's world-facing surface (``advance``, ``tip``, ``vel``, ``spindle``,
``set_fault``/``clear_fault``, ``attach``) so ``World`` takes it as its arm unchanged.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np
from ards.bridge.controller import TaskController
from ards.bridge.kinematics import Kinematics
from ards.bridge.transport import DriverTransport


class JointServoArm:
    def __init__(
        self,
        kin: Kinematics,
        driver: DriverTransport | None,
        clock: Callable[[], float],
        start_mm: tuple[float, float, float] = (0.0, 0.0, 5.0),
        *,
        latency_s: float = 0.008,
        latency_jitter_s: float = 0.004,
        seed: int = 0,
    ) -> None:
        self.kin = kin
        self.driver = driver
        self._clock = clock
        self._rng = np.random.default_rng([seed, 0x10A])
        self.latency_s, self.latency_jitter_s = latency_s, latency_jitter_s
        home = np.asarray(kin.model.home_q, dtype=float)
        q, reason = TaskController(kin, clock, home).solve(np.asarray(start_mm, float), home)
        if reason:
            raise ValueError(f"the simulated robot cannot start at {start_mm}: {reason}")
        self.q = q
        self.qd = np.zeros(kin.dof)
        self.q_target = q.copy()
        self._pending: deque[tuple[float, np.ndarray]] = deque()
        self._last_apply = -math.inf
        self._tip = kin.tip_mm(q)
        self.vel = [0.0, 0.0, 0.0]
        self.spindle_cmd = False
        self.spindle = 0.0
        self.fault_message = ""
        self._drive_fault = False
        self.published = 0
        self._next_limits = 0.0

    # --- the world's surface ----------------------------------------------------------------
    def attach(self, bus: Any, arrival_clock: Any = None) -> None:
        """The joint-space robot does not speak LCM: the bridge does (nothing to attach)."""

    def tip(self) -> tuple[float, float, float]:
        p = self._tip
        return (float(p[0]), float(p[1]), float(p[2]))

    def set_fault(self, code: int = 2, message: str = "drive fault (injected)") -> None:
        self._drive_fault, self.fault_message = True, message
        self.q_target = self.q.copy()
        self._pending.clear()
        self.spindle_cmd = False

    def clear_fault(self) -> None:
        self._drive_fault, self.fault_message = False, ""

    def advance(self, dt: float) -> None:
        now = self._clock()
        self._take_inputs(now)
        while self._pending and self._pending[0][0] <= now:
            self.q_target = self._pending.popleft()[1]
        if not self._drive_fault:
            step = np.clip(
                self.q_target - self.q, -self.kin.max_velocity * dt, self.kin.max_velocity * dt
            )
            q = np.clip(self.q + step, self.kin.lower, self.kin.upper)
            self.qd = (q - self.q) / dt
            self.q = q
        else:
            self.qd = np.zeros(self.kin.dof)
        tip = self.kin.tip_mm(self.q)
        self.vel = [float(v) for v in (tip - self._tip) / dt]
        self._tip = tip
        goal = 1.0 if self.spindle_cmd else 0.0
        self.spindle += (goal - self.spindle) * min(dt / 0.2, 1.0)
        if abs(goal - self.spindle) < 1e-3:
            self.spindle = goal
        if self.driver is not None and not self._drive_fault:
            self.driver.publish_state(self.q, self.qd)
            self.published += 1
            if now >= self._next_limits:  # SmartArmStack republishes its limits periodically
                self.driver.publish_limits(self.kin.lower, self.kin.upper)
                self._next_limits = now + 1.0

    def _take_inputs(self, now: float) -> None:
        if self.driver is None:
            return
        target = self.driver.poll_target()
        if target is not None and not self._drive_fault and len(target) == self.kin.dof:
            t_apply = now + self.latency_s + float(self._rng.uniform(0, self.latency_jitter_s))
            t_apply = max(t_apply, self._last_apply)  # jitter never reorders targets
            self._last_apply = t_apply
            self._pending.append((t_apply, np.asarray(target, dtype=float)))
        spindle = self.driver.poll_spindle()
        if spindle is not None and not self._drive_fault:
            self.spindle_cmd = bool(spindle)
