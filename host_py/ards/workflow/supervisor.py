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

Phase activities:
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
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ards import channels, validate
from ards.channels import message_class
from ards.drill_path import nearest_point_index, sample_points
from ards.lcm_bus import Bus
from ards.planner import Path, TrajectoryPlanner
from ards.workflow.arm import ArmLink, FloorViolation
from ards.workflow.config import WorkflowConfig
from ards.workflow.gain_check import LEVEL_SAMPLES, ShuntState, gain_of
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
from ards.workflow.safety import SafetyMonitor
from ards.workflow.strategic import StrategicPoint, strategic_points
from ards.workflow.surface import SurfaceModel, touch_off_points

log = logging.getLogger(__name__)

WorkflowMsg = message_class("workflow_state_t")
CompletionMsg = message_class("completion_t")
TrajectoryMsg = message_class("trajectory_t")
VisionCommand = message_class("vision_command_t")
SupervisorCommand = message_class("supervisor_command_t")
Deflection = message_class("deflection_t")
ForceSample = message_class("force_sample_t")

PENDING = WorkflowMsg.RESULT_PENDING
DETACHABLE = WorkflowMsg.RESULT_DETACHABLE
NON_DETACHABLE = WorkflowMsg.RESULT_NON_DETACHABLE

Activity = Generator[None, None, Any]
RateFn = Callable[[], Sequence[float]]


class ActivityError(RuntimeError):
    """An activity cannot go on (a device did not answer in time, a move did not arrive)."""


@dataclass(frozen=True)
class PressResult:
    round: int
    point: StrategicPoint
    result: int  # RESULT_DETACHABLE / RESULT_NON_DETACHABLE
    force_n: float  # contact force when the press ended
    d_mean_mm: float  # latest dD when the press ended
    z_mm: float  # tip z when the press ended
    reason: str


def rules_from(cfg: WorkflowConfig) -> Rules:
    return Rules(
        completion_gate=cfg.drilling.completion_gate,
        repeat_cycles=cfg.drilling.repeat_cycles,
        num_palpation_points=cfg.palpation.num_points,
        min_detachable=cfg.palpation.min_detachable,
        max_drilling_cycles=cfg.limits.max_drilling_cycles,
        max_palpation_rounds=cfg.limits.max_palpation_rounds,
    )


class Supervisor:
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
    def now(self) -> float:
        return self.clock()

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

    # --- waits ------------------------------------------------------------------------------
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

    def _force_slope(self, window_s: float) -> float:
        """dF/dt over the last ``window_s`` of samples (by their sample times), N/s (0 with
        fewer than 3)."""
        return self._force_trend(window_s)[0]

    def _force_trend(self, window_s: float) -> tuple[float, float]:
        """dF/dt over the last ``window_s`` of samples (by their sample times) and its standard
        error, N/s ((0, inf) with fewer than 3)."""
        if not self._force_hist:
            return 0.0, math.inf
        since = self._force_hist[-1][0] - window_s
        pts = [(t, f) for t, f in self._force_hist if t >= since]
        if len(pts) < 3:
            return 0.0, math.inf
        t = np.array([q[0] for q in pts])
        f = np.array([q[1] for q in pts])
        t = t - t.mean()
        denom = float(t @ t)
        if denom <= 0:
            return 0.0, math.inf
        slope = float(t @ (f - f.mean()) / denom)
        resid = f - f.mean() - slope * t
        se = math.sqrt(float(resid @ resid) / (len(pts) - 2) / denom)
        return slope, se

    def _drifting(self, window_s: float) -> float:
        """The slope of the reading over the window if it is a drift the noise cannot explain
        (beyond ``max_air_drift_n_s`` and 5 standard errors), else 0."""
        slope, se = self._force_trend(window_s)
        if abs(slope) > max(self.cfg.safety.max_air_drift_n_s, 5.0 * se):
            return slope
        return 0.0

    def _force_zero(self, window_s: float) -> float:
        """The mean force over the last ``window_s`` of samples (by their sample times)."""
        if not self._force_hist:
            return self.force_n
        since = self._force_hist[-1][0] - window_s
        vals = [f for t, f in self._force_hist if t >= since]
        return float(np.mean(vals)) if vals else self.force_n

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

    # --- BASELINE ---------------------------------------------------------------------------
    def _touch_off_floor(self, x: float, y: float) -> float:
        return self.cfg.touch_off.z_min_mm

    def _baseline(self) -> Activity:
        m, t = self.cfg.motion, self.cfg.touch_off
        self.detail = "waiting for the force and arm streams"
        yield from self._wait(
            lambda: self.safety.last_force is not None and self.arm.state is not None,
            self.cfg.safety.startup_timeout_s,
            "no FORCE samples or ARM_STATE from the devices",
        )
        self.safety.arm_watchdogs()
        conflict = self.safety.sources.live_conflict(self.now)
        if conflict:  # before the arm moves at all
            raise ActivityError(conflict)
        self.detail = "parking at the safe height"
        tx, ty, tz = self.arm.tip
        if tz < m.safe_z_mm - m.position_tol_mm:
            yield from self._move((tx, ty, m.safe_z_mm), m.approach_speed_mm_s, what="lift")
        park = (m.park_xy_mm[0], m.park_xy_mm[1], m.safe_z_mm)
        yield from self._move(park, m.travel_speed_mm_s, what="park")
        yield from self._sleep(m.settle_s + self.cfg.palpation.zero_window_s)
        self._air_zero = self._still_zero(self.cfg.palpation.zero_window_s, "the air zero")
        self._air_zero_taken = True

        self.detail = "taking the vision baseline"
        asked = self.now
        cmd = VisionCommand()
        cmd.utime = int(asked * 1e6)
        cmd.command = VisionCommand.COMMAND_CAPTURE_BASELINE
        cmd.arg = ""
        self.bus.publish(channels.VISION_COMMAND, cmd)
        yield from self._wait(
            lambda: (
                self.deflection is not None
                and self.deflection.utime_frame >= int(asked * 1e6)
                and self.deflection.state != Deflection.STATE_INVALID
            ),
            self.cfg.safety.startup_timeout_s,
            "no valid DEFLECTION after the vision baseline was requested",
        )
        self.baseline_taken = True

        r = self.cfg.planner.radius_mm
        pts = touch_off_points(t.ring_points, [r + o for o in t.ring_offsets_mm], t.centre)
        contacts: list[tuple[float, float, float]] = []
        for i, (x, y) in enumerate(pts):
            self.detail = f"touch-off {i + 1}/{len(pts)}"
            # An upper bound of the surface here: the rings lie outside the circle's centre (the
            # task origin, on the surface), lower than it on a convex specimen whose tilt is
            # small; once three touches span the first ring, the plane through them plus a
            # margin for the curvature it cannot hold; once the first ring is complete its plane
            # alone (the outer rings lie lower than it).
            predicted = 0.0
            if len(contacts) >= 3:
                plane = SurfaceModel.fit(contacts, plane=True).at(x, y)
                margin = t.prediction_margin_mm if len(contacts) < t.ring_points else 0.0
                predicted = min(plane + margin, 0.0)
            z = yield from self._touch(x, y, predicted)
            contacts.append((x, y, z))
        surface = SurfaceModel.fit(contacts)
        if surface.residual_rms_mm > t.max_residual_mm:
            raise ActivityError(
                f"touch-off surface fit residual {surface.residual_rms_mm:.3f} mm over "
                f"{t.max_residual_mm:.3f} mm: the surface is not what the fit assumes"
            )
        self.surface = surface
        px, py = sample_points(self.cfg.planner.radius_mm, self.cfg.planner.num_points).T
        planner = TrajectoryPlanner(self.cfg.planner, surface(px, py))
        self.planner = planner
        self.arm.floor = planner.floor_at
        self.path = None
        log.info(
            "surface from %d touches: rms residual %.4f mm, z on the circle %.3f..%.3f mm",
            len(contacts),
            surface.residual_rms_mm,
            float(planner.surface.min()),
            float(planner.surface.max()),
        )
        if not self.cfg.drilling.rate_before_drilling:
            return Event(EventKind.BASELINE_DONE)
        self.detail = "rating the specimen before drilling"
        avg = yield from self._rate(0)
        planner.seed(self.levels)
        return Event(EventKind.BASELINE_DONE, average=avg)

    def _touch(self, x: float, y: float, predicted_z: float) -> Activity:
        """Descend until contact: at ``speed_mm_s`` down to the upper bound of the surface, at
        ``contact_speed_mm_s`` below it; returns the tip z at the first contact sample. The
        shell's stiffness there (the force against the travel until the arm is still) goes to
        ``touch_stiffness``."""
        t, m = self.cfg.touch_off, self.cfg.motion
        start_z = predicted_z + t.start_above_mm
        yield from self._lift_and_travel(x, y, start_z, predicted_z + t.clearance_mm)
        yield from self._sleep(m.settle_s)
        zero = self._still_zero(
            self.cfg.palpation.zero_window_s, "the touch-off's zero", m.settle_s
        )
        what = f"touch-off at ({x:.2f}, {y:.2f}) mm"
        yield from self._shunt_in(zero, what)
        try:
            z = yield from self._touch_descent(x, y, start_z, predicted_z, zero, what)
        finally:
            self._shunt_out()
        yield from self._move((x, y, z + t.start_above_mm), m.approach_speed_mm_s, what="lift")
        return z

    def _touch_descent(
        self, x: float, y: float, start_z: float, predicted_z: float, zero: float, what: str
    ) -> Activity:
        """The touch-off's descent until contact and rest; returns the contact's tip z."""
        t, m = self.cfg.touch_off, self.cfg.motion
        low = max(start_z - t.max_travel_mm, t.z_min_mm)
        self.arm.move_to((x, y, low), t.speed_mm_s)
        slow = False
        deadline = self.now + (start_z - low) / t.contact_speed_mm_s * 1.5 + m.move_timeout_s
        self._pressing = "touch-off"
        recent: deque[tuple[float, float]] = deque(maxlen=8)  # (tip z, force) while descending
        while True:
            f = self.force_n - zero
            recent.append((self.arm.tip_now()[2], f))
            rise = max(self._force_slope(0.04) * math.copysign(1.0, f), 0.0) * t.stop_lead_s
            if abs(f) + rise >= t.contact_force_n:
                break
            self._check_air_drift("touch-off")
            self._check_gain_in_air(f, what)
            if not slow and self.arm.tip_now()[2] <= predicted_z:
                self.arm.move_to((x, y, low), t.contact_speed_mm_s)
                slow = True
            if self.arm.arrived((x, y, low), m.position_tol_mm) or self.now > deadline:
                raise ActivityError(
                    f"touch-off at ({x:.2f}, {y:.2f}) mm: no contact down to z = {low:.2f} mm"
                )
            yield
        self.arm.stop()
        z = self.arm.tip_now()[2]
        # The samples already in contact (5 sigma of the noise floor, ~0.01 N) and those until
        # the arm is still give the shell's stiffness.
        contact = [(zc, fc) for zc, fc in recent if abs(fc) >= 0.01]
        while not (self.arm.acknowledged() and not self.arm.state.moving):
            contact.append((self.arm.tip_now()[2], self.force_n - zero))
            if self.now > deadline:
                raise ActivityError("touch-off: the arm did not come to rest")
            yield
        contact.append((self.arm.tip[2], self.force_n - zero))
        self._pressing = None
        k = _stiffness(contact)
        if k is not None:
            self.touch_stiffness.append(k)
        return z

    def _still_zero(self, window_s: float, what: str, still_s: float | None = None) -> float:
        """The force zero over the last ``window_s``; a reading that drifts while the tip has
        been still in the air (the last ``still_s``, default the window) beyond
        ``max_air_drift_n_s`` cannot give one: the trial stops."""
        slope = self._drifting(min(window_s, window_s if still_s is None else still_s))
        if slope:
            raise ActivityError(
                f"{what}: the reading drifts by {slope:+.3f} N/s with the tip still in the air "
                f"(zero-drift check, limit {self.cfg.safety.max_air_drift_n_s:g} N/s)"
            )
        return self._force_zero(window_s)

    def _check_air_drift(self, what: str) -> None:
        """Before contact a press's reading cannot fall: pressing only adds force."""
        slope = self._drifting(self.cfg.palpation.zero_window_s)
        if slope < 0:
            raise ActivityError(
                f"{what}: the reading falls by {slope:+.3f} N/s before contact "
                f"(zero-drift check, limit {self.cfg.safety.max_air_drift_n_s:g} N/s)"
            )

    # --- DRILLING / REPEAT_DRILLING ---------------------------------------------------------
    def _drill_cycle(self, *, update: bool, rate: bool) -> Activity:
        """One pass around the path; ``update``: lower the points by the damper first."""
        assert self.planner is not None
        d, m = self.cfg.drilling, self.cfg.motion
        cycle = self.state.cycle + 1
        if update:
            self.planner.update(self.levels, rated=rate, contact=self.contact)
            self.replan = False
        if update or self.path is None:
            self.path = self.planner.path()
        self._publish_trajectory(cycle, self.path)
        wps = self.path.waypoints()
        start = tuple(wps[0])
        s0 = float(self.planner.surface[0])
        above = s0 + max(d.lift_for_rating_mm, m.position_tol_mm * 5)
        self.detail = f"cycle {cycle}: to the start of the path"
        if self.arm.distance_to(start) > d.lookahead_mm:
            yield from self._lift_and_travel(
                start[0], start[1], above, s0 + self.cfg.palpation.retract_mm
            )
            self.detail = f"cycle {cycle}: plunge"
            yield from self._move(start, d.plunge_mm_s, spindle=True, what="plunge")
        self.detail = f"cycle {cycle}: drilling"
        k = 1
        last = len(wps) - 1
        feed = d.feed_mm_s
        self.arm.move_to(wps[k], feed, spindle=True)
        deadline = self.now + d.cycle_timeout_s
        n = self.cfg.planner.num_points
        self._pass_sum, self._pass_count = np.zeros(n), np.zeros(n)
        # The feed loop reacts at the step rate (100 Hz); the safety checks still see every
        # sample. Resuming it on every FORCE and ARM_STATE as well tripled its cost.
        self._step_paced = True
        while True:
            moved = False
            while k < last and self.arm.distance_to(wps[k]) < d.lookahead_mm:
                k += 1
                moved = True
            # Bone goes at a rate set by the thrust, so where the burr meets more bone than the
            # step planned for (a bridge), feeding slower lets it cut at a bounded thrust.
            thrust = self.force_n - self._air_zero
            want = d.feed_mm_s * min(
                1.0, max(d.min_feed_fraction, d.thrust_target_n / max(thrust, 1e-6))
            )
            if moved or abs(want - feed) > 0.2 * feed:
                feed = want
                self.arm.move_to(wps[k], feed, spindle=True)
            if k == last and self.arm.arrived(wps[k], m.position_tol_mm):
                break
            if self.now > deadline:
                self._step_paced = False
                raise ActivityError(f"cycle {cycle} not finished after {d.cycle_timeout_s:g} s")
            yield
        self._step_paced = False
        mean = self._pass_sum / np.maximum(self._pass_count, 1)
        self.contact = mean > d.contact_force_n
        self.pass_force = mean
        self._pass_sum = None
        if not rate:
            return Event(EventKind.CYCLE_DONE, average=None)
        yield from self._move(
            (start[0], start[1], above), m.approach_speed_mm_s, spindle=True, what="lift"
        )
        self.detail = f"cycle {cycle}: rating"
        avg = yield from self._rate(cycle)
        self.replan = True
        return Event(EventKind.CYCLE_DONE, average=avg)

    def _rate(self, cycle: int) -> Activity:
        """Bit out of the way, then the injected rater; publishes COMPLETION, returns the mean."""
        assert self.planner is not None and self.surface is not None
        d = self.cfg.drilling
        x, y = d.rate_xy_mm
        top = max(float(self.planner.surface.max()), self.surface.at(x, y))
        z = self.surface.at(x, y) + d.lift_for_rating_mm
        yield from self._lift_and_travel(x, y, z, top + d.lift_for_rating_mm)
        # In the air and still: refresh the force zero (the load cell drifts over a trial), which
        # the cutting-force profile and the guarded moves are measured against.
        yield from self._sleep(self.cfg.motion.settle_s + self.cfg.palpation.zero_window_s)
        self._air_zero = self._still_zero(self.cfg.palpation.zero_window_s, "the air zero")
        self._air_zero_taken = True
        levels = np.asarray(self.rate_fn(), dtype=float)
        n = self.cfg.planner.num_points
        if levels.shape != (n,) or not np.all(np.isfinite(levels)):
            raise ActivityError(f"completion rater gave {levels.shape} levels, need {n} finite")
        self.levels = np.clip(levels, 0.0, 1.0)
        avg = float(self.levels.mean())
        self._publish_completion(cycle, self.levels, avg)
        return avg

    # --- PALPATION --------------------------------------------------------------------------
    def _palpation_round(self) -> Activity:
        p = self.cfg.palpation
        points = strategic_points(
            self.levels,
            radius_mm=self.cfg.planner.radius_mm,
            num_points=p.num_points,
            strategy=p.strategy,
            inset_mm=p.inset_mm,
            sector_offset_deg=p.sector_offset_deg,
            fixed_angles_deg=p.fixed_angles_deg,
        )
        self.palpation_results = [PENDING] * len(points)
        self._dirty = True
        for j, sp in enumerate(points):
            self.detail = (
                f"palpation round {self.state.palpation_round}: point {j + 1}/{len(points)}"
            )
            res = yield from self._press(j, sp)
            self.presses.append(res)
            self.palpation_results[j] = res.result
            self.detail = (
                f"palpation round {self.state.palpation_round} point {j + 1}: "
                f"{'detachable' if res.result == DETACHABLE else 'non-detachable'} ({res.reason})"
            )
            self._publish_workflow()
        n = sum(r == DETACHABLE for r in self.palpation_results)
        return Event(EventKind.PALPATION_DONE, detachable=n)

    def is_detachable(self, msg: Any) -> bool:
        return bool(
            msg.state != Deflection.STATE_INVALID
            and abs(msg.d_mean_mm) > self.cfg.palpation.depth_threshold_mm
        )

    def _press(self, j: int, sp: StrategicPoint) -> Activity:
        assert self.surface is not None
        p, m = self.cfg.palpation, self.cfg.motion
        s = self.surface.at(sp.x_mm, sp.y_mm)
        yield from self._lift_and_travel(sp.x_mm, sp.y_mm, s + p.start_above_mm, s + p.retract_mm)
        yield from self._sleep(m.settle_s)
        zero = self._still_zero(p.zero_window_s, "the press's zero", m.settle_s)
        what = f"palpation point {j + 1}"
        yield from self._shunt_in(zero, what)
        try:
            result, reason, f = yield from self._press_descent(j, sp, s, zero, what)
        finally:
            self._shunt_out()
        z_end = self.arm.tip[2]
        d_end = self.deflection.d_mean_mm if self.deflection is not None else math.nan
        yield from self._wait_still("palpation")
        self._pressing = None
        yield from self._move((sp.x_mm, sp.y_mm, s + p.retract_mm), m.approach_speed_mm_s)
        return PressResult(self.state.palpation_round, sp, result, f, d_end, z_end, reason)

    def _press_descent(
        self, j: int, sp: StrategicPoint, s: float, zero: float, what: str
    ) -> Activity:
        """The press from its start above the surface until a decision; returns (result,
        reason, the force at the decision)."""
        p, m = self.cfg.palpation, self.cfg.motion
        bottom_z = max(s - p.max_press_depth_mm, self.arm.floor(sp.x_mm, sp.y_mm))
        bottom = (sp.x_mm, sp.y_mm, bottom_z)
        began = self.now
        seen = self._deflection_count
        streak = 0
        self.arm.move_to(bottom, p.speed_mm_s)
        deadline = began + (s + p.start_above_mm - bottom_z) / p.speed_mm_s * 1.5 + 5.0
        self._pressing = "palpation press"
        contact: _ContactSpan | None = None  # the force's span since the first contact
        recent: deque[float] = deque(maxlen=4)  # the last forces in contact, for a fall
        while True:
            f = self.force_n - zero
            if contact is None:
                if abs(f) >= self.cfg.touch_off.contact_force_n:
                    contact = _ContactSpan(self.arm.tip_now()[2])
                else:
                    self._check_air_drift(what)
                    self._check_gain_in_air(f, what)
            if contact is not None:
                contact.add(abs(f))
                self._check_force_follows(contact, j)
                if (
                    self.shunt.commanded_in
                    and recent
                    and max(recent) - f > self.cfg.safety.gain_drop_n
                ):
                    # A crack, or the gain fell: stop, and let the resistor tell them apart.
                    self.arm.stop()
                    paused = self.now
                    yield from self._reverify_gain(what)
                    recent.clear()
                    deadline += self.now - paused
                    self.arm.move_to(bottom, p.speed_mm_s)
                    continue
                recent.append(f)
            # The limit is judged on the force the arm will have reached by the time it stops:
            # this sample plus its rise over the stop lead (the arm's latency and one step).
            rise = max(self._force_slope(0.04) * math.copysign(1.0, f), 0.0) * p.stop_lead_s
            if abs(f) + rise >= p.force_limit_n:
                self.arm.stop()  # on this FORCE sample
                result, reason = NON_DETACHABLE, f"force limit: {f:+.3f} N (+{rise:.3f} N rising)"
                break
            d = self.deflection
            if self._deflection_count != seen and d is not None:
                seen = self._deflection_count
                if d.utime_frame >= int(began * 1e6):
                    streak = streak + 1 if self.is_detachable(d) else 0
                    if streak >= p.detachable_frames:
                        self.arm.stop()
                        result, reason = DETACHABLE, f"dD {d.d_mean_mm:+.3f} mm at {f:+.3f} N"
                        break
            if self.arm.arrived(bottom, m.position_tol_mm):
                result, reason = NON_DETACHABLE, "press floor reached without deflection"
                break
            if self.now > deadline:
                raise ActivityError(f"palpation point {j + 1}: press did not end in time")
            yield
        return result, reason, f

    # --- the gain check (ards.workflow.gain_check) ------------------------------------------
    def _shunt_in(self, zero: float, what: str) -> Activity:
        """Switch the load cell's shunt resistor in and check that its certified step reads
        as certified (the sampler takes it off: the reading must stay at ``zero``)."""
        mode = self.cfg.safety.gain_check
        if mode == "off":
            return
        if not self.shunt.available:
            if mode == "required":
                raise ActivityError(
                    f'{what}: safety.gain_check = "required", but the sampler has no '
                    "shunt-calibration line (SAMPLER_STATUS shunt_n = 0)"
                )
            if not self._no_shunt_noted:
                log.warning(
                    "the sampler has no shunt-calibration line: touches and presses go "
                    "without a gain check"
                )
                self._no_shunt_noted = True
            return
        self.shunt.switch(True)
        deadline = self.now + 0.5
        while not self.shunt.settled():
            self._check_gain_in_air(self.force_n - zero, what)  # a large error: at once
            if self.now > deadline:
                raise ActivityError(f"{what}: the sampler did not switch the shunt resistor in")
            yield
        self._check_gain(self.shunt.level() - zero, what, "switched in")

    def _shunt_out(self) -> None:
        if self.shunt.commanded_in:
            self.shunt.switch(False)

    def _check_gain(self, move: float, what: str, when: str) -> None:
        """``move``: the reading's move at a switch of the resistor, as at switching it in."""
        tol, step = self.cfg.safety.gain_tolerance, self.shunt.shunt_n
        if abs(move) > tol * step:
            raise ActivityError(
                f"{what}: gain check failed: with the shunt resistor {when}, the reading "
                f"moved {move * 1e3:+.1f} mN for its certified {step:g} N step (a gain of "
                f"{gain_of(move, step):.3f}; tolerance {tol:.0%})"
            )

    def _check_gain_in_air(self, f: float, what: str) -> None:
        """With the resistor in and the tip in the air, a gain g reads (g - 1) x the step."""
        if self.shunt.commanded_in and f < -self.cfg.safety.gain_tolerance * self.shunt.shunt_n:
            self._check_gain(f, what, "in and the tip in the air")

    def _reverify_gain(self, what: str) -> Activity:
        """In contact, the arm stopping: switch the resistor out and in again. With a gain g
        the reading moves by (1 - g) x the step at the switch, whatever the force; the level
        out is compared with the mean of the levels in before and after it, so a force that
        still creeps (a cracked bridge settling, the flap relaxing) cancels to first order."""
        n = LEVEL_SAMPLES // 2
        yield from self._wait_still(what)
        levels = []
        for on in (False, True):
            yield from self._wait(
                lambda: self.shunt.settled(n), 0.5, f"{what}: the shunt resistor did not switch"
            )
            levels.append(self.shunt.level(n))
            self.shunt.switch(on)
        yield from self._wait(
            lambda: self.shunt.settled(n), 0.5, f"{what}: the shunt resistor did not switch"
        )
        levels.append(self.shunt.level(n))
        before_in, out, after_in = levels
        self._check_gain((before_in + after_in) / 2 - out, what, "switched out in contact")

    def _check_force_follows(self, contact: _ContactSpan, j: int) -> None:
        """Past the first contact the force must move with the tip's advance: its span since
        then (of an 8-sample mean, so the noise does not fill it) must reach at least
        ``held_stiffness_ratio`` of the shell's stiffness measured at touch-off times the
        advance. A held reading whose noise hides it from the stuck-code check stays within a
        few mN; a flap rises with the tip, a cracking bridge drops the force (both span more)."""
        p = self.cfg.palpation
        if not self.touch_stiffness or p.held_stiffness_ratio <= 0:
            return
        advance = contact.z - self.arm.tip_now()[2]
        if advance < p.held_min_advance_mm:
            return
        k_min = p.held_stiffness_ratio * float(np.median(self.touch_stiffness))
        if contact.span < k_min * advance:
            raise ActivityError(
                f"palpation point {j + 1}: the force moved {contact.span * 1e3:.1f} mN over "
                f"{advance * 1e3:.0f} um past contact, less than {k_min:.3f} N/mm allows "
                "(force-follows-travel check: a held reading?)"
            )

    # --- publishing -------------------------------------------------------------------------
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


class _ContactSpan:
    """The range of a press's force (an 8-sample running mean) since its first contact."""

    def __init__(self, z: float) -> None:
        self.z = z  # the tip's z at the first contact
        self._recent: deque[float] = deque(maxlen=8)
        self.lo = math.inf
        self.hi = -math.inf

    def add(self, f: float) -> None:
        self._recent.append(f)
        if len(self._recent) == self._recent.maxlen:
            m = sum(self._recent) / len(self._recent)
            self.lo, self.hi = min(self.lo, m), max(self.hi, m)

    @property
    def span(self) -> float:
        return self.hi - self.lo if self.hi >= self.lo else 0.0


def _stiffness(pairs: list[tuple[float, float]]) -> float | None:
    """-dF/dz of (tip z, force) pairs by least squares, N/mm (None: too little travel)."""
    if len(pairs) < 3:
        return None
    z = np.array([q[0] for q in pairs])
    f = np.array([q[1] for q in pairs])
    z = z - z.mean()
    denom = float(z @ z)
    if denom < (0.5e-3) ** 2 * len(pairs) / 4:  # under ~0.5 um of travel
        return None
    k = -float(z @ (f - f.mean())) / denom
    return k if k > 0 else None


def _fmt(p: Sequence[float]) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in p) + ") mm"
