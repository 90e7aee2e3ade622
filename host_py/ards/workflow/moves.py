"""The waits and moves every activity is made of (``yield from`` them), and the state the
activities share, declared once for the mixins of ``Supervisor``."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from ards.planner import Path, TrajectoryPlanner
from ards.workflow.activity import Activity, ActivityError, RateFn
from ards.workflow.arm import ArmLink
from ards.workflow.force_history import ForceHistory
from ards.workflow.publishing import WorkflowPublisher
from ards.workflow.safety import SafetyMonitor
from ards.workflow.surface import SurfaceModel


class SupervisorBase(ForceHistory, WorkflowPublisher):
    """The parts of ``Supervisor`` the activities use; ``Supervisor.__init__`` sets them."""

    clock: Callable[[], float]
    rate_fn: RateFn
    arm: ArmLink
    safety: SafetyMonitor
    planner: TrajectoryPlanner | None
    surface: SurfaceModel | None
    levels: np.ndarray
    contact: np.ndarray | None
    pass_force: np.ndarray
    _pass_sum: np.ndarray | None
    _pass_count: np.ndarray
    path: Path | None
    replan: bool
    _air_zero: float
    _air_zero_taken: bool
    _pressing: str | None
    touch_stiffness: list[float]
    _deflection_count: int
    baseline_taken: bool
    _step_paced: bool

    if TYPE_CHECKING:  # an activity of another part (DrillingActivity)

        def _rate(self, cycle: int) -> Activity: ...

    @property
    def now(self) -> float:
        return self.clock()

    def _wait(self, cond: Callable[[], bool], timeout_s: float, what: str) -> Activity:
        deadline = self.now + timeout_s
        while not cond():
            if self.now > deadline:
                raise ActivityError(f"timed out after {timeout_s:.1f} s: {what}")
            yield

    def _sleep(self, seconds: float) -> Activity:
        until = self.now + seconds
        while self.now < until:
            yield

    def _move(
        self,
        target: Sequence[float],
        speed: float,
        *,
        spindle: bool = False,
        guard: bool = False,
        what: str = "move",
    ) -> Activity:
        dist = self.arm.distance_to(target)
        if not math.isfinite(dist):
            dist = 50.0
        self.arm.move_to(target, speed, spindle)
        timeout = dist / speed * 1.5 + self.cfg.motion.move_timeout_s
        deadline = self.now + timeout
        tol = self.cfg.motion.position_tol_mm
        while not self.arm.arrived(target, tol):
            if guard:
                f = self.force_n - self._air_zero
                if abs(f) > self.cfg.motion.guard_force_n:
                    self.arm.stop()
                    raise ActivityError(f"{what}: unexpected contact ({f:+.3f} N)")
            if self.now > deadline:
                raise ActivityError(f"{what}: not at {_fmt(target)} after {timeout:.1f} s")
            yield

    def _wait_still(self, what: str) -> Activity:
        yield from self._wait(
            lambda: self.arm.acknowledged() and not self.arm.state.moving,
            self.cfg.motion.move_timeout_s,
            f"{what}: the arm did not come to rest",
        )

    def _lift_and_travel(self, x: float, y: float, z: float, clearance_z: float) -> Activity:
        """Straight up to clearance_z (if lower), across, then down to z."""
        m = self.cfg.motion
        tx, ty, tz = self.arm.tip
        if tz < clearance_z - m.position_tol_mm:
            yield from self._move((tx, ty, clearance_z), m.approach_speed_mm_s, what="lift")
            tz = clearance_z
        if math.hypot(x - tx, y - ty) > m.position_tol_mm:
            yield from self._move((x, y, tz), m.travel_speed_mm_s, guard=True, what="travel")
        yield from self._move((x, y, z), m.approach_speed_mm_s, guard=True, what="approach")


def _fmt(p: Sequence[float]) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in p) + ") mm"
