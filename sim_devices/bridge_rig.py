"""The arm bridge and the joint-space robot in one process, in lockstep (tests and bench).

``BridgeRig`` joins ``ards.bridge.process.ArmBridge`` to ``JointServoArm`` through the in-memory
transport and an LCM memq:// bus on a simulated clock: each ``step()`` is one driver period
(the robot moves and publishes its joints, the bridge answers with a target, ARM_STATE goes
out). FORCE is fed at the sampler's rate unless ``force_n`` is None (a silent sampler).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from ards import channels
from ards.bridge.guard import ArmGuardConfig
from ards.bridge.kinematics import Kinematics
from ards.bridge.model import RobotModel
from ards.bridge.process import ArmBridge
from ards.bridge.transport import loopback_pair
from ards.lcm_bus import Bus

from sim_devices.arm import make_command
from sim_devices.joint_arm import JointServoArm

ForceSample = channels.message_class("force_sample_t")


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
        bridge_side, driver_side = loopback_pair(self.clock)
        self.robot = JointServoArm(
            Kinematics(model),
            driver_side,
            self.clock,
            start_mm,
            latency_s=latency_s,
            latency_jitter_s=latency_jitter_s,
        )
        self.transport = bridge_side
        self.bus = Bus("memq://", "", clock=self.clock)
        self.states: list[Any] = []
        self.bus.subscribe(channels.ARM_STATE, self.states.append)
        self.bridge = ArmBridge(
            Kinematics(model), bridge_side, self.bus, guard=guard, clock=self.clock
        )
        self.robot.advance(self.dt)
        self.bridge.start(1.0)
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
            self.robot.advance(self.dt)
            self.bus.drain()
            self.bridge.tick()

    @property
    def state(self) -> Any:
        self.bus.drain()  # the ARM_STATE of the last step
        return self.states[-1]

    def tip(self) -> np.ndarray:
        return np.array(self.state.tip_mm)
