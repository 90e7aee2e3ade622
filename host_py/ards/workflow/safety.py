"""The safety monitor: conditions that stop the arm and retract it at once, in every phase.

* no FORCE sample for ``force_timeout_periods`` sample periods (checked on every tick);
* a force sample over the hard limit, a saturated one, or one the sampler flags STUCK (its code
  has not changed for longer than the noise floor measured at tare makes plausible) (checked on
  every sample, as it comes);
* a second FORCE source on the channel, or a sequence that goes backwards (``ForceSources``);
* ARM_STATE that repeats its tip to the bit while it reports a velocity (a frozen read-out);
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


class ForceSources:
    """Which sampler the FORCE stream comes from: one, whose sequence only goes forward.

    The first identity heard is the stream's. Another identity while it is still heard (within
    ``quiet_s``) is a second source on the channel (another rig, a test script); after it fell
    silent, a restarted sampler, which takes over (the watchdog has tripped an active trial by
    then). Samples of any other source are never used."""

    def __init__(self, quiet_s: float) -> None:
        self.quiet_s = quiet_s
        self.source_id: int | None = None
        self.last_seq = 0
        self.last_t = -math.inf
        self.others: dict[int, float] = {}  # other identities heard -> when last
        self.conflict = ""  # the latest conflict, for a trial that starts while it lasts

    def on_sample(self, msg: Any, now: float) -> str | None:
        """None if the sample is the stream's and in order; else why not."""
        sid, seq = int(msg.source_id), int(msg.seq)
        if self.source_id is None or (sid != self.source_id and now - self.last_t > self.quiet_s):
            self.source_id, self.last_seq, self.last_t = sid, seq, now
            self.others.pop(sid, None)
            return None
        if sid != self.source_id:
            self.others[sid] = now
            self.conflict = (
                f"a second FORCE source on the channel (sampler {sid:016x} besides "
                f"{self.source_id:016x}): another rig or process publishes FORCE here"
            )
            return self.conflict
        if seq <= self.last_seq:
            self.conflict = (
                f"FORCE sequence went backwards ({self.last_seq} -> {seq}) from sampler "
                f"{sid:016x}: a replayed or duplicated stream"
            )
            return self.conflict
        self.last_seq, self.last_t = seq, now
        return None

    def live_conflict(self, now: float) -> str:
        """A conflict heard within ``quiet_s``, or ""."""
        if any(now - t <= self.quiet_s for t in self.others.values()):
            return self.conflict
        return ""


class SafetyMonitor:
    def __init__(self, cfg: SafetyConfig) -> None:
        self.cfg = cfg
        self.sources = ForceSources(cfg.source_quiet_s)
        self._frozen = 0  # ARM_STATEs in a row with the same tip while reporting a velocity
        self._last_arm_msg: Any = None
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
        """Why this sample stops the trial (when the watchdogs are armed), or None. Samples of
        another source never feed the watchdog."""
        conflict = self.sources.on_sample(msg, now)
        if conflict is None:
            self.last_force = now
        if not self.armed:
            return None
        if conflict is not None:
            return conflict
        f = float(msg.force_n)
        if msg.status & ForceSample.STATUS_SATURATED:
            return f"force sensor saturated ({f:+.3f} N): true force unknown"
        if msg.status & ForceSample.STATUS_STUCK:
            return (
                f"force reading stuck at {f:+.3f} N (stuck-code check: the ADC code has not "
                "changed for longer than its noise floor at tare allows)"
            )
        if not math.isfinite(f) or abs(f) > self.cfg.hard_force_limit_n:
            return f"force {f:+.3f} N over the hard limit {self.cfg.hard_force_limit_n:.2f} N"
        return None

    def on_arm_state(self, msg: Any, now: float) -> str | None:
        self.last_arm = now
        frozen = self._frozen_for(msg)
        if not self.armed:
            return None
        if msg.fault != 0:
            detail = f": {msg.fault_message}" if msg.fault_message else ""
            return f"arm fault {msg.fault}{detail}"
        if frozen >= self.cfg.arm_frozen_states:
            v = math.hypot(*msg.tip_velocity_mm_s)
            return (
                f"ARM_STATE frozen: the tip has not changed over {frozen + 1} states while it "
                f"reports {v:.3f} mm/s (arm-state plausibility check)"
            )
        return None

    def _frozen_for(self, msg: Any) -> int:
        """How many states in a row repeat the last one's tip while it reported a velocity (a
        moving arm's tip changes between two states to the last bit)."""
        last, self._last_arm_msg = self._last_arm_msg, msg
        if last is None or msg.utime <= last.utime:
            return self._frozen
        moving = max(abs(v) for v in last.tip_velocity_mm_s) * (msg.utime - last.utime) * 1e-6
        if moving > 1e-7 and list(msg.tip_mm) == list(last.tip_mm):
            self._frozen += 1
        else:
            self._frozen = 0
        return self._frozen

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
