"""Test doubles for the supervisor: a kinematic arm, a spring-model egg, a force stream, a vision
stream and a completion rater, all on one memq:// Bus with a fake clock.

This is deliberately simple (the real simulated world is sim_devices); it is enough to make the
supervisor's decisions observable: contact forces come from where the tip is, the flap's
deflection from its stiffness, completion from how deep the groove is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from ards import channels
from ards.channels import message_class
from ards.lcm_bus import Bus
from ards.workflow import Supervisor, WorkflowConfig
from ards.workflow.config import load_config
from fake_clock import FakeClock

ArmCommand = message_class("arm_command_t")
ArmState = message_class("arm_state_t")
Force = message_class("force_sample_t")
Deflection = message_class("deflection_t")
VisionCommand = message_class("vision_command_t")

BINS = 720


@dataclass
class FakeEgg:
    radius_mm: float = 4.0
    z0: float = 0.02
    tilt: tuple[float, float] = (0.02, -0.01)  # dz/dx, dz/dy
    curvature_radius_mm: float = 25.0
    thickness_mm: float = 0.35
    initial_fraction: float = 0.0  # groove depth already cut, as a fraction of the thickness
    k_contact: float = 8.0  # N/mm, the tip on the shell
    k_free: float = 1.0  # N/mm, a cut-through flap on the membrane
    k_attached: float = 30.0  # N/mm, a flap held by bridges
    residual_after_pass: float = 0.5  # each pass at the same depth leaves this fraction of the rest
    thrust_n: float = 0.15
    crack_at: float | None = None  # clock time of a crack (the flap drops)
    depth: np.ndarray = field(default_factory=lambda: np.zeros(BINS))
    passes: np.ndarray = field(default_factory=lambda: np.zeros(BINS))

    def __post_init__(self) -> None:
        self.depth[:] = self.initial_fraction * self.thickness_mm
        self.deflection_mm = 0.0

    def surface(self, x: float, y: float) -> float:
        return (
            self.z0
            + self.tilt[0] * x
            + self.tilt[1] * y
            - (x * x + y * y) / (2 * self.curvature_radius_mm)
        )

    def bin_of(self, x: float, y: float) -> int:
        return int((math.atan2(y, x) % (2 * math.pi)) / (2 * math.pi) * BINS) % BINS

    def attached_fraction(self) -> float:
        return float(np.mean(self.depth < self.thickness_mm - 0.02))

    def free(self) -> bool:
        return self.attached_fraction() < 0.02

    def force(self, tip: tuple[float, float, float], spindle: bool, now: float) -> float:
        x, y, z = tip
        r = math.hypot(x, y)
        s = self.surface(x, y)
        self.deflection_mm = 0.0
        if abs(r - self.radius_mm) < 0.3:  # in the groove
            b = self.bin_of(x, y)
            top = s - self.depth[b]
            if z >= top:
                return 0.0
            if spindle:
                want = s - z
                rest = want - self.depth[b]
                self.depth[b] += rest * (1 - self.residual_after_pass)
                self.depth[b] = min(self.depth[b], self.thickness_mm + 0.2)
                return self.thrust_n
            return self.k_contact * (top - z)
        if z >= s:
            return 0.0
        if r < self.radius_mm - 0.3:  # on the flap: contact spring in series with the flap
            k_flap = self.k_free if self.free() else self.k_attached
            k = 1 / (1 / self.k_contact + 1 / k_flap)
            f = k * (s - z)
            self.deflection_mm = f / k_flap
            return f
        return self.k_contact * (s - z)

    def d_mean(self, now: float) -> float:
        if self.crack_at is not None and now >= self.crack_at:
            return -0.25
        return -0.8 * self.deflection_mm


class FakeArm:
    """Moves the tip in a straight line at the commanded speed; publishes ARM_STATE."""

    def __init__(
        self, bus: Bus, clock: FakeClock, tip=(0.0, 0.0, 5.0), latency_s: float = 0.0
    ) -> None:
        self.bus = bus
        self.clock = clock
        self.latency_s = latency_s
        self._pending: list = []
        self.tip = np.array(tip, dtype=float)
        self.target = self.tip.copy()
        self.speed = 0.0
        self.velocity = np.zeros(3)
        self.mode = ArmCommand.MODE_HOLD
        self.spindle = False
        self.seq_ack = 0
        self.fault = 0
        self.commands: list = []
        bus.subscribe(channels.ARM_COMMAND, self._on_command)

    def _on_command(self, msg) -> None:
        self.commands.append(msg)
        if self.latency_s > 0:
            self._pending.append((self.clock() + self.latency_s, msg))
            return
        self._apply(msg)

    def _apply(self, msg) -> None:
        self.seq_ack = msg.seq
        self.mode = msg.mode
        self.spindle = msg.spindle_on
        if msg.mode == ArmCommand.MODE_MOVE_TO:
            self.target = np.array(msg.target_mm, dtype=float)
            self.speed = msg.max_speed_mm_s or 10.0
        elif msg.mode == ArmCommand.MODE_STOP:
            self.target = self.tip.copy()
        elif msg.mode == ArmCommand.MODE_RETRACT:
            self.target = np.array([self.tip[0], self.tip[1], 5.0])
            self.speed = 10.0

    def step(self, dt: float) -> None:
        while self._pending and self._pending[0][0] <= self.clock():
            self._apply(self._pending.pop(0)[1])
        d = self.target - self.tip
        dist = float(np.linalg.norm(d))
        step = self.speed * dt
        old = self.tip.copy()
        self.tip = self.target.copy() if dist <= step else self.tip + d / dist * step
        self.velocity = (self.tip - old) / dt

    @property
    def moving(self) -> bool:
        return float(np.linalg.norm(self.target - self.tip)) > 1e-6

    def publish(self) -> None:
        m = ArmState()
        m.utime = int(self.clock() * 1e6)
        m.seq_ack = self.seq_ack
        m.tip_mm = [float(v) for v in self.tip]
        m.tip_velocity_mm_s = [float(v) for v in self.velocity]
        m.mode = self.mode
        m.moving = self.moving
        m.spindle_on = self.spindle
        m.fault = self.fault
        m.fault_message = "drive fault" if self.fault else ""
        self.bus.publish(channels.ARM_STATE, m)


class FakeRig:
    """Everything around the supervisor, stepped in order like the lockstep runtime."""

    def __init__(
        self,
        cfg: WorkflowConfig | None = None,
        egg: FakeEgg | None = None,
        dt: float = 0.002,
        vision_hz: float = 20.0,
        arm_latency_s: float = 0.0,
        force_noise_sd: float = 0.0,
        force_burst_s: float = 0.0,
    ) -> None:
        """``force_burst_s``: FORCE samples are held and delivered together every so often, a
        tenth of a millisecond apart (a loaded host catching up), stamped with their sample
        times; ``force_noise_sd``: the load cell's noise, N."""
        self.clock = FakeClock(100.0)
        self.bus = Bus("memq://", "", clock=self.clock)
        self.cfg = cfg or fast_config()
        self.egg = egg or FakeEgg()
        self.dt = dt
        self.arm = FakeArm(self.bus, self.clock, latency_s=arm_latency_s)
        self.sup = Supervisor(self.bus, self.cfg, self.rate, self.clock)
        self.force_on = True
        self.vision_on = True
        self.vision_hz = vision_hz
        self.force_offset = 0.0
        self.force_n = 0.0
        self.force_seq = 0
        self.force_noise_sd = force_noise_sd
        self.force_burst_s = force_burst_s
        self._held: list = []
        self._next_burst = self.clock.t + force_burst_s
        self._rng = np.random.default_rng(7)
        self.frame_seq = 0
        self.baseline = False
        self._next_force = self.clock.t
        self._next_arm = self.clock.t
        self._next_frame = self.clock.t
        self.published: dict[str, list] = {}
        self.max_palpation_force = 0.0
        for ch in (channels.WORKFLOW, channels.COMPLETION, channels.TRAJECTORY):
            self.bus.subscribe(ch, lambda m, ch=ch: self.published.setdefault(ch, []).append(m))
        self.bus.subscribe(channels.VISION_COMMAND, self._on_vision_command)

    def _on_vision_command(self, msg) -> None:
        if msg.command == VisionCommand.COMMAND_CAPTURE_BASELINE:
            self.baseline = True

    def rate(self) -> list[float]:
        xs, ys = self.sup.planner.x, self.sup.planner.y
        return [
            float(np.clip(self.egg.depth[self.egg.bin_of(x, y)] / self.egg.thickness_mm, 0, 1))
            for x, y in zip(xs, ys)
        ]

    def publish_force(self, value: float) -> None:
        m = Force()
        t = self.clock()
        m.utime = m.utime_sample = int(t * 1e6)
        self.force_seq += 1
        m.seq = self.force_seq
        m.raw = 0
        m.volts = 0.0
        m.force_n = value + (self._rng.normal(0, self.force_noise_sd) if self.force_noise_sd else 0)
        m.status = 0
        if self.force_burst_s > 0:
            self._held.append(m)
        else:
            self.bus.publish(channels.FORCE, m)

    def _deliver_held_force(self) -> None:
        for m in self._held:
            self.clock.t += 1e-4
            m.utime = int(self.clock.t * 1e6)
            self.bus.publish(channels.FORCE, m)
            self.bus.drain()
            self.sup.step()
        self._held.clear()

    def publish_frame(self) -> None:
        m = Deflection()
        t = self.clock()
        m.utime = m.utime_frame = int(t * 1e6)
        self.frame_seq += 1
        m.frame_seq = self.frame_seq
        if self.baseline:
            m.state = Deflection.STATE_NON_DETACHABLE
            m.d_mean_mm = self.egg.d_mean(t)
            if abs(m.d_mean_mm) > 0.12:
                m.state = Deflection.STATE_DETACHABLE
            m.valid_fraction = 0.9
        else:
            m.state = Deflection.STATE_INVALID
        m.threshold_mm = 0.12
        self.bus.publish(channels.DEFLECTION, m)

    def tick(self) -> None:
        self.clock.t += self.dt
        t = self.clock.t
        self.arm.step(self.dt)
        self.force_n = self.egg.force(tuple(self.arm.tip), self.arm.spindle, t)
        if self.sup.phase.name == "PALPATION":
            self.max_palpation_force = max(self.max_palpation_force, abs(self.force_n))
        if t >= self._next_arm:
            self._next_arm += 0.01
            self.arm.publish()
        if t >= self._next_force:
            self._next_force += 1 / 128
            if self.force_on:
                self.publish_force(self.force_n + self.force_offset)
        if self.force_burst_s > 0 and t >= self._next_burst:
            self._next_burst += self.force_burst_s
            self._deliver_held_force()
        if t >= self._next_frame:
            self._next_frame += 1 / self.vision_hz
            if self.vision_on:
                self.publish_frame()
        self.bus.drain()
        self.sup.step()
        self.bus.drain()

    def run(self, seconds: float, until=None) -> None:
        end = self.clock.t + seconds
        while self.clock.t < end:
            self.tick()
            if until is not None and until():
                return

    def run_trial(self, max_seconds: float = 600.0) -> str | None:
        self.sup.start()
        self.bus.drain()
        self.run(max_seconds, until=lambda: self.sup.finished)
        return self.sup.outcome


def fast_config(**sections) -> WorkflowConfig:
    """The defaults with faster travel, so a fake trial takes little simulated time."""
    cfg = load_config(None)
    cfg.motion.travel_speed_mm_s = 20.0
    cfg.motion.approach_speed_mm_s = 5.0
    cfg.motion.settle_s = 0.05
    cfg.touch_off.speed_mm_s = 1.0
    cfg.touch_off.contact_speed_mm_s = 1.0
    cfg.touch_off.ring_points = 4
    cfg.drilling.feed_mm_s = 10.0
    cfg.drilling.plunge_mm_s = 1.0
    cfg.palpation.start_above_mm = 0.05
    cfg.palpation.zero_window_s = 0.1
    for name, values in sections.items():
        for k, v in values.items():
            setattr(getattr(cfg, name), k, v)
    return cfg
