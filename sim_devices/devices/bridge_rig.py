"""The arm bridge and the joint-space robot in one process, in lockstep (tests and bench).

``BridgedArm`` is the pair as a world's arm: the world steps the robot and then the bridge
(which answers the robot's joint state with a target and publishes ARM_STATE), on whatever bus
the world is attached to, so the lockstep runtime runs a whole trial through the bridge.
``BridgeRig`` joins ``ards.bridge.process.ArmBridge`` to ``JointServoArm`` through the in-memory
transport and an LCM memq:// bus on a simulated clock: each ``step()`` is one driver period
(the robot moves and publishes its joints, the bridge answers with a target, ARM_STATE goes
out). FORCE is fed at the sampler's rate unless ``force_n`` is None (a silent sampler).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from ards import channels
from ards.bridge.guard import ArmGuardConfig
from ards.bridge.kinematics import Kinematics
from ards.bridge.model import RobotModel
from ards.bridge.process import ArmBridge
from ards.bridge.transport import loopback_pair
from ards.lcm_bus import Bus

from sim_devices.devices.arm import make_command
from sim_devices.devices.joint_arm import JointServoArm

ForceSample = channels.message_class("force_sample_t")


class BridgedArm:
    """The bridge and the joint-space robot behind the world-facing surface of an arm."""

    def __init__(
        self,
        model: RobotModel,
        clock: Callable[[], float],
        start_mm: tuple[float, float, float] = (0.0, 0.0, 5.0),
        *,
        guard: ArmGuardConfig | None = None,
        latency_s: float = 0.008,
        latency_jitter_s: float = 0.004,
        seed: int = 0,
    ) -> None:
        self.model, self._clock, self.guard = model, clock, guard
        self.transport, driver_side = loopback_pair(clock)
        self.robot = JointServoArm(
            Kinematics(model),
            driver_side,
            clock,
            start_mm,
            latency_s=latency_s,
            latency_jitter_s=latency_jitter_s,
            seed=seed,
        )
        self.bridge: ArmBridge | None = None

    def attach(self, bus: Any) -> None:
        self.bridge = ArmBridge(
            Kinematics(self.model), self.transport, bus, guard=self.guard, clock=self._clock
        )
        self.robot.advance(1.0 / self.model.control.rate_hz)  # its first joint state
        self.bridge.start(1.0)

    def advance(self, dt: float) -> None:
        self.robot.advance(dt)
        if self.bridge is not None:
            self.bridge.tick()

    def tip(self) -> tuple[float, float, float]:
        return self.robot.tip()

    @property
    def vel(self) -> list[float]:
        return self.robot.vel

    @property
    def spindle(self) -> float:
        return self.robot.spindle

    @property
    def published(self) -> int:
        return self.robot.published

    def set_fault(self, code: int = 2, message: str = "drive fault (injected)") -> None:
        self.robot.set_fault(code, message)

    def clear_fault(self) -> None:
        self.robot.clear_fault()


class BridgeRig:
    def __init__(
        self,
        model: RobotModel,
        start_mm: tuple[float, float, float] = (0.0, 0.0, 5.0),
        *,
        guard: ArmGuardConfig | None = None,
        latency_s: float = 0.008,
        latency_jitter_s: float = 0.004,
    ) -> None:
        self.t = 1000.0
        self.dt = 1.0 / model.control.rate_hz
        self.arm = BridgedArm(
            model,
            self.clock,
            start_mm,
            guard=guard,
            latency_s=latency_s,
            latency_jitter_s=latency_jitter_s,
        )
        self.robot = self.arm.robot
        self.bus = Bus("memq://", "", clock=self.clock)
        self.states: list[Any] = []
        self.bus.subscribe(channels.ARM_STATE, self.states.append)
        self.arm.attach(self.bus)
        self.bridge = self.arm.bridge
        self.seq = 0
        self.force_n: float | None = 0.0
        self._next_force = self.t
        self.last_command: Any = None
        self.step()  # the first ARM_STATE

    def clock(self) -> float:
        return self.t

    @property
    def ctrl(self) -> Any:
        return self.bridge.ctrl

    def command(self, mode: int, **kw: Any) -> Any:
        self.seq += 1
        self.last_command = make_command(mode, seq=self.seq, **kw)
        self.bus.publish(channels.ARM_COMMAND, self.last_command)
        return self.last_command

    def resend(self) -> None:
        """The supervisor's keepalive: the last command again."""
        if self.last_command is not None:
            self.bus.publish(channels.ARM_COMMAND, self.last_command)

    def step(self, n: int = 1, *, keepalive_s: float | None = 0.2) -> None:
        for _ in range(n):
            self.t += self.dt
            while self.force_n is not None and self._next_force <= self.t:
                f = ForceSample()
                f.force_n, f.status = self.force_n, 0
                self.bus.publish(channels.FORCE, f)
                self._next_force += 1 / 128
            if self.force_n is None:
                self._next_force = self.t
            if keepalive_s and round(self.t / self.dt) % round(keepalive_s / self.dt) == 0:
                self.resend()
            self.bus.drain()
            self.arm.advance(self.dt)

    @property
    def state(self) -> Any:
        self.bus.drain()  # the ARM_STATE of the last step
        return self.states[-1]

    def tip(self) -> np.ndarray:
        return np.array(self.state.tip_mm)
