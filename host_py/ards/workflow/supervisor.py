"""The supervisor core: messages in, commands out, the workflow in between.

It lives on an ``ards.lcm_bus.Bus`` with an injected clock and is driven by ``step()`` calls (the
lockstep runtime calls it every tick, the rig runtime from its real-time loop); it subscribes to
FORCE, DEFLECTION, ARM_STATE and SUPERVISOR_COMMAND and publishes ARM_COMMAND (only through
``ArmLink``, which guards the floor), VISION_COMMAND, WORKFLOW, COMPLETION and TRAJECTORY. It
cannot tell which runtime it runs in: it only sees decoded messages and the clock.

Structure: the phase logic is the pure ``machine.transition``; each active phase runs an
*activity*, a generator that commands the arm and yields whenever it waits. The activity is
resumed after every message and every tick, so a wait ends on the message that ends it: the
palpation press is stopped inside the handler of the FORCE sample that reached the limit, i.e.
within one force sample period. An activity's return value is the event for the machine
(BASELINE_DONE, CYCLE_DONE, PALPATION_DONE); its failure (a timeout, a refused target) is a
safety trip.

Phase activities (each in its own module, mixed into ``Supervisor``; the waits and moves they
share are ``moves.py``, the force history ``force_history.py``, what it publishes
``publishing.py``):
* BASELINE: wait for the force and arm streams, park the tip at the safe height, take the
  vision baseline (VISION_COMMAND capture, confirmed by a valid DEFLECTION frame captured after
  it), touch off the surface (``surface.py``), build the planner and switch the floor guard to it.
* DRILLING: one cycle: the damper lowers the points from the latest ratings, the spline gives
  the path (TRAJECTORY), the spindle runs, the tip plunges at point 0 and follows the path once
  around at the feed speed (a carrot ``lookahead_mm`` ahead of the tip), lifts off the groove, and
  the injected ``rate()`` gives the 32 completion levels (COMPLETION).
* REPEAT_DRILLING: the same cycle on the latest path, without re-planning or rating.
* PALPATION: one round at the strategic points (``strategic.py``); at each: lift, move above,
  down to the start height, zero the force, descend at v_z watching FORCE and DEFLECTION.
* PAUSED / EXCEPTION / DONE / ABORTED: the activity is cancelled and the arm retracted.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from ards import channels, validate
from ards.channels import message_class
from ards.drill_path import nearest_point_index
from ards.lcm_bus import Bus
from ards.planner import Path, TrajectoryPlanner
from ards.workflow.activity import Activity, ActivityError, RateFn
from ards.workflow.arm import ArmLink, FloorViolation
from ards.workflow.baseline import BaselineActivity
from ards.workflow.config import WorkflowConfig
from ards.workflow.drilling import DrillingActivity
from ards.workflow.gain_check import ShuntState, gain_of
from ards.workflow.machine import (
    ACTIVE,
    DRILLING_PHASES,
    STOPPED,
    Event,
    EventKind,
    Phase,
    Rules,
    WorkflowState,
    transition,
)
from ards.workflow.palpation import PalpationActivity, PressResult
from ards.workflow.safety import SafetyMonitor
from ards.workflow.surface import SurfaceModel

log = logging.getLogger(__name__)

SupervisorCommand = message_class("supervisor_command_t")
Deflection = message_class("deflection_t")
ForceSample = message_class("force_sample_t")


def rules_from(cfg: WorkflowConfig) -> Rules:
    return Rules(
        completion_gate=cfg.drilling.completion_gate,
        repeat_cycles=cfg.drilling.repeat_cycles,
        num_palpation_points=cfg.palpation.num_points,
        min_detachable=cfg.palpation.min_detachable,
        max_drilling_cycles=cfg.limits.max_drilling_cycles,
        max_palpation_rounds=cfg.limits.max_palpation_rounds,
    )


class Supervisor(BaselineActivity, DrillingActivity, PalpationActivity):
    """The phase machine driven by messages and steps; the activities are its parts (mixins:
    ``baseline``, ``drilling``, ``palpation``, on ``moves``, ``force_history``, ``publishing``)."""

    def __init__(
        self,
        bus: Bus,
        cfg: WorkflowConfig,
        rate: RateFn,
        clock: Callable[[], float],
    ) -> None:
        self.bus = bus
        self.cfg = cfg
        self.rate_fn = rate
        self.clock = clock
        self.rules = rules_from(cfg)
        self.state = WorkflowState()
        self.safety = SafetyMonitor(cfg.safety)
        self.arm = ArmLink(bus, clock, self._touch_off_floor, cfg.motion.keepalive_s)
        n = cfg.planner.num_points
        self.planner: TrajectoryPlanner | None = None
        self.surface: SurfaceModel | None = None
        self.levels = np.zeros(n)
        self.contact: np.ndarray | None = None  # per point: bone felt in the last pass
        self.pass_force = np.zeros(n)  # mean contact force per point in the last pass, N
        self._pass_sum: np.ndarray | None = None  # force sums per point during a pass
        self._pass_count = np.zeros(n)
        self.path: Path | None = None
        self.replan = True
        self.force_n = 0.0
        # (sample time, force_n): slopes and means are taken over the samples' own times, which
        # a late or bursty delivery (a loaded host, a network hiccup) does not distort.
        self._force_hist: deque[tuple[float, float]] = deque(maxlen=512)
        self._force_count = 0  # samples taken into the history so far
        self._air_zero = 0.0
        self._air_zero_taken = False
        # While the tip is pressed into the specimen (a touch-off, a palpation press): what the
        # press is, for the checks that stop it on any sample the sampler cannot vouch for.
        self._pressing: str | None = None
        self.touch_stiffness: list[float] = []  # N/mm, one per touch-off that measured it
        self.shunt = ShuntState(bus, clock)
        self._no_shunt_noted = False
        self.deflection: Any = None  # latest deflection_t
        self._deflection_count = 0
        self._exception_streak = 0
        self.baseline_taken = False
        self.palpation_results: list[int] = []
        self.presses: list[PressResult] = []
        self.detail = ""
        self.trial_start: float | None = None
        self.trip_reason = ""
        self._activity: Activity | None = None
        # While True the activity is resumed by step() only, not by every FORCE and ARM_STATE:
        # set by loops that need no per-sample reaction (the drilling feed loop).
        self._step_paced = False
        self._last_workflow = -math.inf
        self._dirty = True
        bus.subscribe(channels.FORCE, self._on_force)
        bus.subscribe(channels.SAMPLER_STATUS, self._on_sampler_status)
        bus.subscribe(channels.DEFLECTION, self._on_deflection)
        bus.subscribe(channels.ARM_STATE, self._on_arm_state)
        bus.subscribe(channels.SUPERVISOR_COMMAND, self._on_command)
        self.refusals = validate.Refusals("supervisor")
        bus.handler_error_hooks.append(self._on_handler_error)

    # --- public -----------------------------------------------------------------------------

    @property
    def phase(self) -> Phase:
        return self.state.phase

    @property
    def finished(self) -> bool:
        return self.state.phase in STOPPED

    @property
    def outcome(self) -> str | None:
        return self.state.outcome

    def start(self) -> None:
        self._dispatch(Event(EventKind.START))

    def check_watchdogs(self) -> bool:
        """The stream watchdogs alone (cheap): a runtime may call this between steps, at every
        moment a FORCE sample was due, so a lost stream is seen at the watchdog's own
        resolution rather than the step's. True if it tripped."""
        if self.state.phase in STOPPED or self.state.phase is Phase.IDLE:
            return False
        now = self.now
        reason = self.safety.check(now) or self._arm_not_following(now)
        if reason:
            self._trip(reason)
        return bool(reason)

    def step(self) -> None:
        """Time-driven work: watchdogs, the trial's time cap, keep-alive, WORKFLOW at 10 Hz."""
        now = self.now
        if self.state.phase not in STOPPED and self.state.phase is not Phase.IDLE:
            tripped = self.check_watchdogs()
            if tripped:
                pass  # stopped and retracting: nothing more this step
            elif (
                self.trial_start is not None
                and now - self.trial_start > self.cfg.limits.max_trial_time_s
            ):
                self._dispatch(
                    Event(
                        EventKind.LIMIT,
                        reason=f"trial time cap reached ({self.cfg.limits.max_trial_time_s:g} s)",
                    )
                )
            else:
                self._advance()
        self.arm.keepalive()
        if self._dirty or now - self._last_workflow >= 1.0 / self.cfg.workflow_rate_hz:
            self._publish_workflow()

    def _arm_not_following(self, now: float) -> str | None:
        if not self.safety.armed:
            return None
        late = self.arm.unacknowledged_s(now)
        if late > self.cfg.safety.arm_ack_timeout_s:
            return (
                f"ARM_COMMAND {self.arm.seq} not acknowledged by ARM_STATE after {late:.2f} s: "
                "the arm or its reports are not following"
            )
        return None

    # --- message handlers -------------------------------------------------------------------
    def _on_force(self, msg: Any) -> None:
        if self._refuse(channels.FORCE, validate.force_sample(msg)):
            return
        now = self.now
        reason = self.safety.on_force(msg, now)
        if msg.source_id != self.safety.sources.source_id:
            if reason and self.state.phase not in STOPPED:
                self._trip(reason)
            return  # another source's sample is never used
        if not self.shunt.on_force(msg):
            return  # the shunt resistor switched during this conversion: not a force
        self.force_n = float(msg.force_n)
        self._force_hist.append((msg.utime_sample * 1e-6, self.force_n))
        self._force_count += 1
        if reason is None and self.safety.armed:
            reason = self._implausible_force(msg)
        if reason and self.state.phase not in STOPPED:
            self._trip(reason)
            return
        if self._pass_sum is not None and self.arm.state is not None:
            x, y, _ = self.arm.tip
            n = self._pass_sum.size
            i = nearest_point_index(x, y, n)
            self._pass_sum[i] += self.force_n - self._air_zero
            self._pass_count[i] += 1
        if not self._step_paced:
            self._advance()

    def _implausible_force(self, msg: Any) -> str | None:
        """What this sample shows that a sound force sensor cannot: during a press, any sample
        the sampler flags (a press must not go on with a reading nobody vouches for); at any
        time, a reading well below the air zero (a load cell under a specimen is only pressed)."""
        if self._pressing is not None and msg.status & (
            ForceSample.STATUS_DEGRADED | ForceSample.STATUS_GAP_BEFORE
        ):
            flags = [
                name
                for bit, name in (
                    (ForceSample.STATUS_DEGRADED, "DEGRADED"),
                    (ForceSample.STATUS_GAP_BEFORE, "GAP_BEFORE"),
                )
                if msg.status & bit
            ]
            return f"FORCE sample flagged {'+'.join(flags)} during a {self._pressing}: stopped"
        below = self._air_zero - self.force_n
        if self._air_zero_taken and below > self.cfg.safety.max_below_zero_n:
            if msg.status & ForceSample.STATUS_SHUNT and self.shunt.available:
                return (
                    f"gain check failed: with the shunt resistor in, the reading fell "
                    f"{below:.3f} N below the air zero (a gain of "
                    f"{gain_of(-below, self.shunt.shunt_n):.2f})"
                )
            return (
                f"force reads {below:.3f} N below the air zero (more than "
                f"{self.cfg.safety.max_below_zero_n:g} N): a drifting or miscalibrated sensor"
            )
        return None

    def _on_sampler_status(self, msg: Any) -> None:
        if self._refuse(channels.SAMPLER_STATUS, validate.sampler_status(msg)):
            return
        known = self.safety.sources.source_id
        if known is None or msg.source_id == known:
            self.shunt.on_status(msg)

    def _on_arm_state(self, msg: Any) -> None:
        if self._refuse(channels.ARM_STATE, validate.arm_state(msg)):
            return
        self.arm.on_state(msg)
        reason = self.safety.on_arm_state(msg, self.now)
        if reason and self.state.phase not in STOPPED:
            self._trip(reason)
            return
        if not self._step_paced:
            self._advance()

    def _on_deflection(self, msg: Any) -> None:
        if self._refuse(channels.DEFLECTION, validate.deflection(msg)):
            return
        self.deflection = msg
        self._deflection_count += 1
        valid = msg.state != Deflection.STATE_INVALID
        if valid:
            self.safety.on_deflection(self.now)
        if (
            self.state.phase in DRILLING_PHASES
            and self.cfg.exception.enabled
            and self.baseline_taken
        ):
            significant = valid and abs(msg.d_mean_mm) > self.cfg.exception.threshold_mm
            self._exception_streak = self._exception_streak + 1 if significant else 0
            if self._exception_streak >= self.cfg.exception.consecutive_frames:
                self._exception_streak = 0
                self._dispatch(
                    Event(
                        EventKind.SIGNIFICANT_DEFLECTION,
                        reason=(
                            f"significant deflection while drilling (dD {msg.d_mean_mm:+.3f} mm "
                            f"over {self.cfg.exception.consecutive_frames} frames): manual check"
                        ),
                    )
                )
                return
        self._advance()

    def _on_command(self, msg: Any) -> None:
        if self._refuse(channels.SUPERVISOR_COMMAND, validate.supervisor_command(msg)):
            return
        kinds = {
            SupervisorCommand.COMMAND_START: EventKind.START,
            SupervisorCommand.COMMAND_PAUSE: EventKind.PAUSE,
            SupervisorCommand.COMMAND_RESUME: EventKind.RESUME,
            SupervisorCommand.COMMAND_STOP: EventKind.STOP,
            SupervisorCommand.COMMAND_ACKNOWLEDGE: EventKind.ACKNOWLEDGE,
        }
        kind = kinds.get(msg.command)
        if kind is None:
            log.warning("SUPERVISOR_COMMAND %d ignored: unknown command", msg.command)
            return
        self._dispatch(Event(kind, reason=msg.arg))

    # --- refused messages and handler errors -------------------------------------------------
    def _refuse(self, channel: str, reason: str | None) -> bool:
        """True if the message is refused (``reason``: validate's answer). It is dropped, so the
        watchdogs see only accepted ones; a refused FORCE or ARM_STATE once the watchdogs are
        armed also stops the arm: a device that sends absurd values cannot be vouched for."""
        if not self.refusals.refused(channel, reason):
            return False
        if (
            channel in (channels.FORCE, channels.ARM_STATE)
            and self.safety.armed
            and self.state.phase not in STOPPED
        ):
            self._trip(f"{channel} refused: {reason}")
        return True

    def fault(self, reason: str) -> None:
        """A safety stop for an error outside the workflow's own checks (a handler or the loop
        raised): stop and retract, the trial aborts with ``reason``. Before the start and once
        stopped the arm is not the workflow's to move: nothing to do (the catcher logged it)."""
        if self.state.phase is Phase.IDLE or self.state.phase in STOPPED:
            log.debug("supervisor error in %s, no stop needed: %s", self.state.phase.name, reason)
            return
        self._trip(reason)

    def _on_handler_error(self, sub: Any, exc: Exception) -> None:
        """The bus's last resort: one of this supervisor's handlers raised (logged by the bus)."""
        if getattr(sub.handler, "__self__", None) is self:
            text = validate.clipped(f"{type(exc).__name__}: {exc}")
            self.fault(f"{sub.channel} handler failed: {text}")

    # --- the machine and the activities -----------------------------------------------------
    def _dispatch(self, event: Event) -> None:
        old = self.state
        new = transition(old, event, self.rules)
        if new == old:
            return
        self.state = new
        now = self.now
        log.info("%s -> %s (%s): %s", old.phase.name, new.phase.name, event.kind.value, new.message)
        self.safety.enter(new.phase, now)
        self.detail = ""
        self._dirty = True
        if old.phase is Phase.IDLE and self.trial_start is None:
            self.trial_start = now
        self._cancel_activity()
        if new.phase in ACTIVE:
            self._activity = self._activity_for(new.phase)
            self._advance()
        elif old.phase in ACTIVE:
            self.arm.retract()
        self._publish_workflow()

    def _activity_for(self, phase: Phase) -> Activity:
        if phase is Phase.BASELINE:
            return self._baseline()
        if phase is Phase.DRILLING:
            return self._drill_cycle(update=self.replan, rate=True)
        if phase is Phase.REPEAT_DRILLING:
            return self._drill_cycle(update=self.cfg.drilling.repeat_descends, rate=False)
        return self._palpation_round()

    def _cancel_activity(self) -> None:
        self._pressing = None
        self._pass_sum = None
        self._step_paced = False
        act, self._activity = self._activity, None
        if act is not None:
            act.close()

    def _advance(self) -> None:
        act = self._activity
        if act is None:
            return
        try:
            act.send(None)
        except StopIteration as done:
            if self._activity is act:
                self._activity = None
                if isinstance(done.value, Event):
                    self._dispatch(done.value)
        except (ActivityError, FloorViolation) as err:
            if self._activity is act:
                self._activity = None
            self._trip(str(err))

    def _trip(self, reason: str) -> None:
        """Stop and retract at once, then end the trial as aborted with the reason."""
        log.warning("safety stop: %s", reason)
        self.trip_reason = reason
        self._cancel_activity()
        self.arm.retract()
        self._dispatch(Event(EventKind.SAFETY_TRIP, reason=reason))
        self._dirty = True


__all__ = ["Activity", "ActivityError", "PressResult", "Supervisor", "rules_from"]
