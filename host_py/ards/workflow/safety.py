"""The safety monitor: conditions that stop the arm and retract it at once, in every phase.

* no FORCE sample for ``force_timeout_periods`` sample periods (checked on every tick);
* a force sample over the hard limit, or a saturated one (checked on every sample, as it comes);
* no DEFLECTION result during palpation for ``palpation_deflection_timeout_s`` (and, if set, for
  ``drilling_deflection_timeout_s`` while drilling: the crack monitor needs the camera);
* an arm fault, or no ARM_STATE for ``arm_state_timeout_s``.

The monitor only decides; the supervisor acts (retract, then the ``safety_trip`` event). The
palpation force limit (0.40 N) is not a trip: reaching it is the normal end of a press on a flap
that is still attached, and the palpation activity stops the descent itself on that sample.
"""

from __future__ import annotations

import math
from typing import Any

from ards.channels import message_class
from ards.workflow.config import SafetyConfig
from ards.workflow.machine import DRILLING_PHASES, Phase

ForceSample = message_class("force_sample_t")


class SafetyMonitor:
    def __init__(self, cfg: SafetyConfig) -> None:
        self.cfg = cfg
        self.last_force: float | None = None  # clock time of the latest FORCE sample
        self.last_arm: float | None = None
        self.last_deflection: float | None = None
        self.phase_since = 0.0  # when the current phase began (deadline grace after a switch)
        self.phase = Phase.IDLE
        self.armed = False  # watchdogs run once the trial started and the devices appeared

    def enter(self, phase: Phase, now: float) -> None:
        if phase != self.phase:
            self.phase = phase
            self.phase_since = now

    def arm_watchdogs(self) -> None:
        self.armed = True

    # --- per message ------------------------------------------------------------------------
    def on_force(self, msg: Any, now: float) -> str | None:
        self.last_force = now
        if not self.armed:
            return None
        f = float(msg.force_n)
        if msg.status & ForceSample.STATUS_SATURATED:
            return f"force sensor saturated ({f:+.3f} N): true force unknown"
        if not math.isfinite(f) or abs(f) > self.cfg.hard_force_limit_n:
            return f"force {f:+.3f} N over the hard limit {self.cfg.hard_force_limit_n:.2f} N"
        return None

    def on_arm_state(self, msg: Any, now: float) -> str | None:
        self.last_arm = now
        if self.armed and msg.fault != 0:
            detail = f": {msg.fault_message}" if msg.fault_message else ""
            return f"arm fault {msg.fault}{detail}"
        return None

    def on_deflection(self, now: float) -> None:
        self.last_deflection = now

    # --- per tick ---------------------------------------------------------------------------
    def check(self, now: float) -> str | None:
        if not self.armed:
            return None
        c = self.cfg
        if self.last_force is None or now - self.last_force > c.force_timeout_s:
            gap = math.inf if self.last_force is None else now - self.last_force
            return (
                f"no FORCE sample for {gap * 1e3:.0f} ms "
                f"({c.force_timeout_periods:g} periods at {c.force_rate_hz:g} Hz)"
            )
        if self.last_arm is None or now - self.last_arm > c.arm_state_timeout_s:
            return f"no ARM_STATE for more than {c.arm_state_timeout_s:g} s"
        timeout = 0.0
        if self.phase is Phase.PALPATION:
            timeout = c.palpation_deflection_timeout_s
        elif self.phase in DRILLING_PHASES:
            timeout = c.drilling_deflection_timeout_s
        if timeout > 0:
            since = max(self.last_deflection or -math.inf, self.phase_since)
            if now - since > timeout:
                return f"no valid DEFLECTION for {now - since:.2f} s during {self.phase.name}"
        return None
