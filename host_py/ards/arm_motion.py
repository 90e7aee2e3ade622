"""The contract's task-space arm: the drill tip driven by ARM_COMMAND, reporting ARM_STATE.

The one motion law of every arm ARDS drives (deploy/rig/README.md's bridge contract): the
simulated arm is this object plus the world's fault injection (sim_devices.devices.arm), and the
real arm's bridge runs it, without latency, as its task-space reference (ards.bridge.controller).
Motion law (per physics step dt, all in the task frame):
* a command takes effect ``latency + U(0, jitter)`` after it was received (10-14 ms);
* MOVE_TO: desired velocity points at the target with magnitude
  min(speed limit, sqrt(2 a_max d), d / dt) (trapezoidal profile, no overshoot), the speed limit
  being the command's ``max_speed_mm_s`` (0 = default 5 mm/s) capped at the arm's 10 mm/s;
* VELOCITY: the commanded velocity, its norm capped at the speed limit; it needs a fresh
  command at least every ``velocity_timeout_s`` (0.5 s), else the arm stops with
  FAULT_COMMAND_TIMEOUT (cleared by the next command);
* STOP and HOLD: decelerate and hold; RETRACT: decelerate, then move straight up to the safe
  height (z = 5 mm);
* the actual velocity moves towards the desired one by at most a_max * dt (50 mm/s^2).
A MOVE_TO target outside the workspace box is refused: the arm decelerates, holds and reports
FAULT_WORKSPACE (cleared by the next valid command); velocity mode stops at the box's wall with
the same fault. An injected drive fault brakes at once, drops the spindle and ignores commands
until ``clear_fault()``.

On a bus the arm also enforces the arm-side guard (``ards.arm_guard``, configured by
``ArmConfig.guard``), as every real arm's bridge must: it subscribes FORCE, feeds the guard every
FORCE and ARM_COMMAND as they arrive, and checks it at every physics step. A guard stop is a
controlled stop at the arm's full deceleration (MODE_STOP, drives on and holding), not a drive
fault's instant brake: the drives keep the tip under position control against the specimen, the
guard can be released for a retract, and at the speeds used near the specimen (0.05 mm/s press,
1 mm/s feed) the braking distance is at most 0.01 mm. The spindle is dropped at once, pending
motion commands are discarded, ARM_STATE reports FAULT_GUARD with the guard's reason, and only
STOP, HOLD and RETRACT are taken until the guard releases (fresh FORCE and a new command).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from ards_msgs.arm_command_t import arm_command_t
from ards_msgs.arm_state_t import arm_state_t

from ards import channels
from ards.arm_guard import ArmGuard, ArmGuardConfig
from ards.config import ConfigError

# The wire's constants (lcm_types/*.lcm, generated at build time), under the names tests use.
MODE_HOLD, MODE_MOVE_TO, MODE_VELOCITY = (
    arm_command_t.MODE_HOLD,
    arm_command_t.MODE_MOVE_TO,
    arm_command_t.MODE_VELOCITY,
)
MODE_STOP, MODE_RETRACT = arm_command_t.MODE_STOP, arm_command_t.MODE_RETRACT
FAULT_NONE, FAULT_WORKSPACE, FAULT_DRIVE = (
    arm_state_t.FAULT_NONE,
    arm_state_t.FAULT_WORKSPACE,
    arm_state_t.FAULT_DRIVE,
)
FAULT_COMMAND_TIMEOUT, FAULT_GUARD = arm_state_t.FAULT_COMMAND_TIMEOUT, arm_state_t.FAULT_GUARD
SAFE_MODES = (MODE_STOP, MODE_HOLD, MODE_RETRACT)  # what a latched guard still takes


@dataclass
class ArmConfig:
    max_speed_mm_s: float = field(default=10.0, metadata={"min": 0.0})
    default_speed_mm_s: float = 5.0
    max_accel_mm_s2: float = field(default=50.0, metadata={"min": 1e-3})
    latency_s: float = field(default=0.010, metadata={"min": 0.0})
    latency_jitter_s: float = field(default=0.004, metadata={"min": 0.0})
    publish_hz: float = field(default=100.0, metadata={"min": 1.0})
    velocity_timeout_s: float = 0.5  # velocity mode needs a fresh command this often
    position_tolerance_mm: float = 0.0005
    workspace_min_mm: tuple[float, float, float] = (-15.0, -15.0, -3.0)
    workspace_max_mm: tuple[float, float, float] = (15.0, 15.0, 30.0)
    safe_height_mm: float = 5.0  # where RETRACT goes
    start_mm: tuple[float, float, float] = (0.0, 0.0, 5.0)
    # The arm-side guard (ards.arm_guard) it enforces on a bus; widen it in a WorldConfig TOML
    # ([arm.guard], `ards up --sim --world-config`) for a host that wakes processes late.
    guard: ArmGuardConfig = field(default_factory=ArmGuardConfig)

    def validate(self) -> None:
        if self.guard.safe_height_mm > self.safe_height_mm:
            raise ConfigError(
                f"arm.guard.safe_height_mm = {self.guard.safe_height_mm!r}: must be <= "
                f"arm.safe_height_mm ({self.safe_height_mm!r}), or a retracted arm would sit "
                "below it and stop when nobody commands it"
            )


class TaskSpaceArm:
    def __init__(
        self,
        config: ArmConfig | None = None,
        clock: Callable[[], float] | None = None,
        seed: int = 0,
    ) -> None:
        self.cfg = config or ArmConfig()
        self._clock = clock or (lambda: 0.0)
        self._rng = np.random.default_rng([seed, 0xA53])
        self.pos = [float(v) for v in self.cfg.start_mm]
        self.vel = [0.0, 0.0, 0.0]
        self.mode = MODE_HOLD
        self.target = list(self.pos)
        self.cmd_velocity = [0.0, 0.0, 0.0]
        self.speed_limit = self.cfg.default_speed_mm_s
        self.spindle_cmd = False
        self.spindle = 0.0  # speed fraction 0..1
        self.seq_ack = -1
        self.fault = FAULT_NONE
        self.fault_message = ""
        self._drive_fault = False
        self._retract_phase = 0
        self._pending: deque[tuple[float, Any]] = deque()
        self._last_apply = -math.inf
        self._last_cmd_t = 0.0
        self._bus: Any = None
        self._next_publish = 0.0
        self.published = 0
        self.guard: ArmGuard | None = None  # on a bus only: without one there is no FORCE
        self._arrival_clock = self._clock

    # --- LCM side ---------------------------------------------------------------------------
    def attach(self, bus: Any, arrival_clock: Callable[[], float] | None = None) -> None:
        """Subscribe to ARM_COMMAND and FORCE and publish ARM_STATE on ``bus`` (an
        ards.lcm_bus.Bus). ``arrival_clock`` stamps what arrives for the guard: in real time the
        host's clock (``time.monotonic``, the world's time base), as the arm's own clock is the
        physics step's time, up to a step behind, and a world that catches up after a stall
        would see the messages it had not yet read as a silence; default: the arm's clock."""
        self._bus = bus
        self._arrival_clock = arrival_clock or self._clock
        self._state_channel = channels.ARM_STATE
        self.guard = ArmGuard(self.cfg.guard)
        bus.subscribe(channels.ARM_COMMAND, self.on_command)
        bus.subscribe(channels.FORCE, self.on_force)

    def on_force(self, msg: Any) -> None:
        if self.guard is not None:
            self.guard.on_force(self._arrival_clock(), msg.force_n, msg.status)

    def on_command(self, msg: Any) -> None:
        t = self._clock()
        if self.guard is not None:
            self.guard.on_command(self._arrival_clock(), seq=int(msg.seq))
        t_apply = t + self.cfg.latency_s + float(self._rng.uniform(0, self.cfg.latency_jitter_s))
        t_apply = max(t_apply, self._last_apply)  # jitter never reorders commands
        self._last_apply = t_apply
        self._pending.append((t_apply, msg))

    def state_message(self) -> Any:
        m = arm_state_t()
        m.utime = round(self._clock() * 1e6)
        m.seq_ack = self.seq_ack
        m.tip_mm = list(self.pos)
        m.tip_velocity_mm_s = list(self.vel)
        m.mode = self.mode
        m.moving = self.moving
        m.spindle_on = self.spindle_cmd
        m.fault = self.fault
        m.fault_message = self.fault_message
        return m

    def _published_state(self, now: float) -> Any:
        """The ARM_STATE to publish now (the simulator's frozen-state fault overrides it)."""
        return self.state_message()

    # --- faults ---------------------------------------------------------------------------
    def set_fault(self, code: int = FAULT_DRIVE, message: str = "drive fault (injected)") -> None:
        self.fault, self.fault_message = code, message
        if code == FAULT_DRIVE:
            self._drive_fault = True
            self.vel = [0.0, 0.0, 0.0]
            self.spindle_cmd = False
            self.mode = MODE_STOP
            self.target = list(self.pos)

    def clear_fault(self) -> None:
        self._drive_fault = False
        self.fault, self.fault_message = FAULT_NONE, ""

    # --- kinematics -----------------------------------------------------------------------
    @property
    def moving(self) -> bool:
        v0, v1, v2 = self.vel
        if abs(v0) > 1e-9 or abs(v1) > 1e-9 or abs(v2) > 1e-9:
            return True
        if self.mode == MODE_MOVE_TO or (self.mode == MODE_RETRACT):
            return _dist(self.pos, self.target) > self.cfg.position_tolerance_mm
        return self.mode == MODE_VELOCITY and any(abs(v) > 0 for v in self.cmd_velocity)

    def tip(self) -> tuple[float, float, float]:
        return (self.pos[0], self.pos[1], self.pos[2])

    def _apply(self, msg: Any) -> None:
        if self._drive_fault:
            return  # a faulted drive takes nothing
        mode = int(msg.mode)
        guarded = self.guard is not None and self.guard.tripped is not None
        if guarded and mode not in SAFE_MODES:
            return  # a latched guard takes no motion
        self.seq_ack = int(msg.seq)
        self._last_cmd_t = self._clock()
        self.spindle_cmd = bool(msg.spindle_on) and not guarded
        lim = float(msg.max_speed_mm_s) or self.cfg.default_speed_mm_s
        self.speed_limit = min(max(lim, 0.0), self.cfg.max_speed_mm_s)
        if self.fault in (FAULT_WORKSPACE, FAULT_COMMAND_TIMEOUT):
            self.fault, self.fault_message = FAULT_NONE, ""
        if mode == MODE_MOVE_TO:
            tgt = [float(v) for v in msg.target_mm]
            if not self._in_workspace(tgt):
                self.fault = FAULT_WORKSPACE
                lo, hi = self.cfg.workspace_min_mm, self.cfg.workspace_max_mm
                shown = [round(v, 3) for v in tgt]
                self.fault_message = f"target {shown} outside workspace {lo}..{hi}"
                self.mode = MODE_STOP
                return
            self.target = tgt
        elif mode == MODE_VELOCITY:
            self.cmd_velocity = [float(v) for v in msg.velocity_mm_s]
        elif mode == MODE_RETRACT:
            self._retract_phase = 0
        elif mode not in (MODE_HOLD, MODE_STOP):
            self.fault_message = f"unknown mode {mode} ignored; holding"
            mode = MODE_STOP
        self.mode = mode

    def _in_workspace(self, p: list[float]) -> bool:
        lo, hi = self.cfg.workspace_min_mm, self.cfg.workspace_max_mm
        return lo[0] <= p[0] <= hi[0] and lo[1] <= p[1] <= hi[1] and lo[2] <= p[2] <= hi[2]

    def advance(self, dt: float) -> None:
        """Take due commands, move one step of ``dt`` and publish ARM_STATE when it is due."""
        now = self._clock()
        while self._pending and self._pending[0][0] <= now:
            self._apply(self._pending.popleft()[1])
        if (
            self.mode == MODE_VELOCITY
            and now - self._last_cmd_t > self.cfg.velocity_timeout_s
            and not self._drive_fault
        ):
            self.mode = MODE_STOP
            self.fault = FAULT_COMMAND_TIMEOUT
            self.fault_message = f"no velocity command for {self.cfg.velocity_timeout_s} s"
        if self.guard is not None and not self._drive_fault:
            self._check_guard(now)
        self._spin(dt)
        if not self._drive_fault:
            self._move(dt)
        if self._bus is not None and now + 1e-9 >= self._next_publish:
            self._bus.publish(self._state_channel, self._published_state(now))
            self.published += 1
            period = 1.0 / self.cfg.publish_hz
            self._next_publish = max(self._next_publish + period, now + 0.5 * period)

    def _check_guard(self, now: float) -> None:
        assert self.guard is not None
        reason = self.guard.check(
            now, tip_z_mm=self.pos[2], moving_down=self._heading_down(), spindle_on=self.spindle_cmd
        )
        if reason is None:
            if self.fault == FAULT_GUARD:  # released; the next command is taken as usual
                self.fault, self.fault_message = FAULT_NONE, ""
            return
        if self.fault != FAULT_GUARD:  # the stop itself, once; then only safe commands
            self.fault, self.fault_message = FAULT_GUARD, reason
            self.mode = MODE_STOP
            self.target = list(self.pos)
            self.spindle_cmd = False
            self._pending = deque(p for p in self._pending if int(p[1].mode) in SAFE_MODES)

    def _heading_down(self) -> bool:
        """The tip moves down, or the command in force is about to move it down."""
        if self.vel[2] < -1e-9:
            return True
        if self.mode == MODE_MOVE_TO:
            return self.target[2] < self.pos[2] - self.cfg.position_tolerance_mm
        return self.mode == MODE_VELOCITY and self.cmd_velocity[2] < 0

    def _spin(self, dt: float) -> None:
        goal = 1.0 if self.spindle_cmd else 0.0
        self.spindle += (goal - self.spindle) * min(dt / 0.2, 1.0)
        if abs(goal - self.spindle) < 1e-3:
            self.spindle = goal

    def _move(self, dt: float) -> None:
        a_max = self.cfg.max_accel_mm_s2
        mode = self.mode
        if mode == MODE_RETRACT:
            if self._retract_phase == 0:
                if all(abs(v) < 1e-9 for v in self.vel):
                    self._retract_phase = 1
                    self.target = [self.pos[0], self.pos[1], self.cfg.safe_height_mm]
                    self.speed_limit = self.cfg.default_speed_mm_s
                desired = [0.0, 0.0, 0.0]
            else:
                desired = self._toward_target(dt, a_max)
        elif mode == MODE_MOVE_TO:
            desired = self._toward_target(dt, a_max)
        elif mode == MODE_VELOCITY:
            desired = list(self.cmd_velocity)
            n = math.sqrt(sum(v * v for v in desired))
            if n > self.speed_limit > 0 or (n > 0 and self.speed_limit <= 0):
                s = self.speed_limit / n if n > 0 else 0.0
                desired = [v * s for v in desired]
        else:  # HOLD, STOP
            desired = [0.0, 0.0, 0.0]
        # Scalars, not list comprehensions: this runs at every physics step (same arithmetic).
        v0, v1, v2 = self.vel
        d0, d1, d2 = desired[0] - v0, desired[1] - v1, desired[2] - v2
        n = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        step = a_max * dt
        if n > step:
            d0, d1, d2 = d0 * step / n, d1 * step / n, d2 * step / n
        v0, v1, v2 = v0 + d0, v1 + d1, v2 + d2
        self.vel = [v0, v1, v2]
        p = self.pos
        new = [p[0] + v0 * dt, p[1] + v1 * dt, p[2] + v2 * dt]
        if not self._in_workspace(new):
            lo, hi = self.cfg.workspace_min_mm, self.cfg.workspace_max_mm
            new = [min(max(new[k], lo[k]), hi[k]) for k in range(3)]
            self.vel = [0.0, 0.0, 0.0]
            self.mode = MODE_STOP
            self.fault = FAULT_WORKSPACE
            self.fault_message = "stopped at the workspace boundary"
        self.pos = new
        targeting = mode == MODE_MOVE_TO or (mode == MODE_RETRACT and self._retract_phase == 1)
        if targeting and _dist(self.pos, self.target) < self.cfg.position_tolerance_mm:
            speed = math.sqrt(sum(v * v for v in self.vel))
            if speed <= step * 1.01:
                self.pos, self.vel = list(self.target), [0.0, 0.0, 0.0]

    def _toward_target(self, dt: float, a_max: float) -> list[float]:
        d = [self.target[k] - self.pos[k] for k in range(3)]
        dist = math.sqrt(sum(v * v for v in d))
        if dist < 1e-9:
            return [0.0, 0.0, 0.0]
        speed = min(self.speed_limit, math.sqrt(2 * a_max * dist), dist / dt)
        return [v / dist * speed for v in d]


def _dist(a: list[float], b: list[float]) -> float:
    return math.sqrt(sum((a[k] - b[k]) ** 2 for k in range(3)))


def make_command(
    mode: int,
    *,
    seq: int = 0,
    target: tuple[float, float, float] = (0.0, 0.0, 0.0),
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0),
    max_speed: float = 0.0,
    spindle: bool = False,
    utime: int = 0,
) -> Any:
    """An arm_command_t (for tests, scripts and the standalone arm's self-check)."""
    m = arm_command_t()
    m.utime, m.seq, m.mode = utime, seq, mode
    m.target_mm = list(target)
    m.velocity_mm_s = list(velocity)
    m.max_speed_mm_s = max_speed
    m.spindle_on = spindle
    return m
