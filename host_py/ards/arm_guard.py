"""The arm-side guard: the second line of defence, enforced where the arm is.

The supervisor decides the workflow and stops the arm on every fault it watches for; this guard
runs inside whatever moves the arm (the sim arm, a real robot's bridge) and stops it without
asking the supervisor (panda's model: limits next to the actuator, independent of the planner).
It stops the arm when

* FORCE has been silent for ``force_silence_periods`` nominal sample periods, or a FORCE sample
  is over ``hard_limit_n`` (or not a number, or flagged saturated), while the spindle runs or the
  tip moves down: the arm must not cut or press blind;
* no ARM_COMMAND has arrived for ``command_timeout_s``, in any mode, while the tip is below
  ``safe_height_mm``: whoever commands the arm is gone (a dead or frozen supervisor).

A stop latches. The bridge brakes, drops the spindle, reports the reason (ARM_STATE
``FAULT_GUARD`` and ``fault_message``) and takes only STOP, HOLD and RETRACT (rising straight up
is safe) until FORCE is fresh and good again and a new command arrives (a new ``seq``: a re-sent
copy of the command in effect at the stop does not count, so a frozen supervisor that wakes up
does not resume a press by its keep-alive).

Times are the bridge's own clock at arrival (never another process's ``utime``). Pure Python and
no LCM: a ROS bridge imports it as it is. Usage, at every control period::

    guard.on_force(now, msg.force_n, msg.status)      # each FORCE as it arrives
    guard.on_command(now, seq=msg.seq)                # each ARM_COMMAND as it arrives
    reason = guard.check(now, tip_z_mm=z, moving_down=vz < 0, spindle_on=spindle)
    if reason and not braking: brake(); spindle_off(); report(reason)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ards_msgs.enums import ForceSampleStatus

from ards.config import check_fields

# force_sample_t.STATUS_SATURATED, generated from lcm_types/force_sample_t.lcm at build time.
STATUS_SATURATED = ForceSampleStatus.SATURATED

_POSITIVE = {"min": 1e-9, "finite": True}


@dataclass(frozen=True)
class ArmGuardConfig:
    force_silence_periods: float = field(default=3.0, metadata=_POSITIVE)  # FORCE silent -> stop
    force_period_s: float = field(default=1 / 128, metadata=_POSITIVE)  # the nominal period
    hard_limit_n: float = field(default=2.0, metadata=_POSITIVE)  # |FORCE| over this -> stop
    command_timeout_s: float = field(default=0.5, metadata=_POSITIVE)  # ... below safe height
    # Task-frame z above which the command watchdog is off (the drill is clear of the specimen:
    # a supervisor may end and leave it there). Below the arm's retract height.
    safe_height_mm: float = field(default=1.0, metadata={"finite": True})

    def __post_init__(self) -> None:
        check_fields(self)  # also when built in code: errors name the field and the value

    @property
    def force_silence_s(self) -> float:
        return self.force_silence_periods * self.force_period_s


class ArmGuard:
    def __init__(self, config: ArmGuardConfig | None = None) -> None:
        self.cfg = config or ArmGuardConfig()
        self.last_force_t: float | None = None
        self.last_command_t: float | None = None
        self.last_seq: int | None = None
        self.tripped: str | None = None  # the latched reason, None when the arm may go on
        self.trips = 0
        self._bad: str | None = None  # the first bad sample since the last check
        self._latest_bad: str | None = None  # what is wrong with the latest sample, if any
        self._trip_seq: int | None = None  # the command in effect at the stop

    # --- inputs -----------------------------------------------------------------------------
    def on_force(self, t: float, force_n: float, status: int) -> None:
        """Every FORCE sample, at its arrival on this clock."""
        self.last_force_t = t
        f, lim = float(force_n), self.cfg.hard_limit_n
        bad = None
        if int(status) & STATUS_SATURATED:
            bad = f"FORCE saturated ({f:+.3f} N): the true force is unknown"
        elif not math.isfinite(f):
            bad = f"FORCE reads {f} N, not a number"
        elif abs(f) > lim:
            bad = f"FORCE {f:+.3f} N over the arm's hard limit of {lim:g} N"
        self._latest_bad = bad
        if bad is not None and self._bad is None:
            self._bad = bad

    def on_command(self, t: float, seq: int | None = None) -> None:
        """Every ARM_COMMAND, at its arrival. With ``seq`` a re-sent copy of the command in effect
        at a stop does not release it; without, every command counts as new."""
        self.last_command_t = t
        new = seq is None or seq != self._trip_seq
        if seq is not None:
            self.last_seq = int(seq)
        if self.tripped is not None and new and self._force_fresh(t):
            self.tripped = None

    # --- the decision -----------------------------------------------------------------------
    def check(
        self, t: float, *, tip_z_mm: float, moving_down: bool, spindle_on: bool
    ) -> str | None:
        """None when the arm may go on; else the reason for an immediate stop (the bridge brakes,
        drops the spindle, reports the reason in ARM_STATE.fault / its status, and ignores motion
        commands other than STOP/RETRACT/HOLD until a fresh command stream and force stream
        resume). The reason is returned at every check while the stop is latched."""
        bad, self._bad = self._bad, None
        if self.tripped is not None:
            return self.tripped
        reason = None
        if spindle_on or moving_down:
            doing = "the spindle ran" if spindle_on else "the tip moved down"
            if bad is not None:
                reason = f"{bad} while {doing}"
            elif self._latest_bad is not None:  # seen when neither ran, still so
                reason = f"{self._latest_bad} while {doing}"
            elif not self._force_fresh(t):
                reason = f"{self._force_silence(t)} while {doing}"
        if reason is None and not tip_z_mm >= self.cfg.safe_height_mm:  # NaN z: below
            timeout = self.cfg.command_timeout_s
            last = self.last_command_t
            if last is None or t - last > timeout:
                gap = (
                    "no ARM_COMMAND yet" if last is None else f"no ARM_COMMAND for {t - last:.2f} s"
                )
                reason = (
                    f"{gap} (limit {timeout:g} s) with the tip at z = {tip_z_mm:.3f} mm, below the "
                    f"safe height of {self.cfg.safe_height_mm:g} mm"
                )
        if reason is not None:
            self.tripped = f"arm guard stop: {reason}"
            self.trips += 1
            self._trip_seq = self.last_seq
        return self.tripped

    # --- helpers ----------------------------------------------------------------------------
    def _force_fresh(self, t: float) -> bool:
        last = self.last_force_t
        ok = self._latest_bad is None
        return ok and last is not None and t - last <= self.cfg.force_silence_s

    def _force_silence(self, t: float) -> str:
        c = self.cfg
        limit = f"{c.force_silence_periods:g} periods of {c.force_period_s * 1e3:.1f} ms"
        if self.last_force_t is None:
            return f"no FORCE sample yet (limit {limit})"
        return f"no FORCE sample for {(t - self.last_force_t) * 1e3:.0f} ms (limit {limit})"
