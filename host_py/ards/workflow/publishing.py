"""What the supervisor publishes about itself: WORKFLOW (10 Hz and on change), COMPLETION (per
rating) and TRAJECTORY (per cycle)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ards import channels
from ards.channels import message_class
from ards.lcm_bus import Bus
from ards.planner import Path
from ards.workflow.machine import WorkflowState

WorkflowMsg = message_class("workflow_state_t")
CompletionMsg = message_class("completion_t")
TrajectoryMsg = message_class("trajectory_t")


class WorkflowPublisher:
    """Mixed into ``Supervisor``."""

    bus: Bus
    state: WorkflowState
    palpation_results: list[int]
    force_n: float
    deflection: Any
    detail: str
    _last_workflow: float
    _dirty: bool

    if TYPE_CHECKING:  # SupervisorBase's clock

        @property
        def now(self) -> float: ...

    def _publish_workflow(self) -> None:
        s = self.state
        msg = WorkflowMsg()
        msg.utime = int(self.now * 1e6)
        msg.phase = int(s.phase)
        msg.cycle = s.cycle
        msg.average_completion = float(s.average)
        msg.palpation_round = s.palpation_round
        msg.repeat_round = s.repeat_round
        msg.num_palpation_points = len(self.palpation_results)
        msg.palpation_result = list(self.palpation_results)
        msg.force_n = float(self.force_n)
        d = self.deflection
        msg.d_mean_mm = float(d.d_mean_mm) if d is not None else 0.0
        msg.message = self.detail or s.message
        self.bus.publish(channels.WORKFLOW, msg)
        self._last_workflow = self.now
        self._dirty = False

    def _publish_completion(self, cycle: int, levels: np.ndarray, avg: float) -> None:
        msg = CompletionMsg()
        msg.utime = int(self.now * 1e6)
        msg.cycle = cycle
        msg.num_points = int(levels.size)
        msg.level = [float(v) for v in levels]
        msg.average = avg
        self.bus.publish(channels.COMPLETION, msg)

    def _publish_trajectory(self, cycle: int, path: Path) -> None:
        msg = TrajectoryMsg()
        msg.utime = int(self.now * 1e6)
        msg.cycle = cycle
        msg.num_points = int(path.x.size)
        msg.x_mm = [float(v) for v in path.x]
        msg.y_mm = [float(v) for v in path.y]
        msg.z_mm = [float(v) for v in path.z]
        self.bus.publish(channels.TRAJECTORY, msg)
