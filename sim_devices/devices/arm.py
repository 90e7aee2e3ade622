"""The simulated arm: the contract's task-space arm (ards.arm_motion: its motion law, its
latency, the arm-side guard) with the world's injectable ARM_STATE fault: a state that stays
frozen while the arm moves on (``arm_state_frozen``). Drive faults are the contract's own
(``set_fault``), injected by the world."""

from __future__ import annotations

from typing import Any

from ards.arm_motion import (
    FAULT_COMMAND_TIMEOUT,
    FAULT_DRIVE,
    FAULT_GUARD,
    FAULT_NONE,
    FAULT_WORKSPACE,
    MODE_HOLD,
    MODE_MOVE_TO,
    MODE_RETRACT,
    MODE_STOP,
    MODE_VELOCITY,
    TaskSpaceArm,
    make_command,
)

__all__ = [
    "FAULT_COMMAND_TIMEOUT",
    "FAULT_DRIVE",
    "FAULT_GUARD",
    "FAULT_NONE",
    "FAULT_WORKSPACE",
    "MODE_HOLD",
    "MODE_MOVE_TO",
    "MODE_RETRACT",
    "MODE_STOP",
    "MODE_VELOCITY",
    "SimArm",
    "make_command",
]


class SimArm(TaskSpaceArm):
    _frozen_state: Any = None  # the ARM_STATE an arm_state_frozen fault keeps sending

    def freeze_state(self) -> None:
        """ARM_STATE from now on repeats this state (with fresh times) while the arm moves on."""
        self._frozen_state = self.state_message()

    def thaw_state(self) -> None:
        self._frozen_state = None

    def _published_state(self, now: float) -> Any:
        if self._frozen_state is None:
            return self.state_message()
        self._frozen_state.utime = round(now * 1e6)
        return self._frozen_state
