"""The arm bridge's loop: LCM (ARM_COMMAND, FORCE in; ARM_STATE out) <-> a robot driver.

Every joint state from the driver is one control period: the controller steps and the joint
target goes straight back, so targets go out at the driver's rate and a command waits at most
one period for its first target. ARM_STATE goes out at 100 Hz from the newest measured joints.
A driver silent for ``driver_timeout_s`` is a drive fault (the bridge holds its last target);
when joint states come back the commanded joints are re-taken from them and the fault clears.
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from ards import channels
from ards.bridge.controller import TaskController
from ards.bridge.guard import ArmGuardConfig
from ards.bridge.kinematics import Kinematics
from ards.bridge.transport import JointSample, JointTransport

log = logging.getLogger(__name__)
STATE_HZ = 100.0


class BridgeStartError(RuntimeError):
    pass


class ArmBridge:
    def __init__(
        self,
        kin: Kinematics,
        transport: JointTransport,
        bus: Any,
        *,
        guard: ArmGuardConfig | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.kin, self.transport, self.bus, self.clock = kin, transport, bus, clock
        self.cfg = kin.model.control
        self.guard_config = guard
        self.ctrl: TaskController | None = None
        self._sample: JointSample | None = None
        self._last_sample_t = 0.0
        self._driver_silent = False
        self._spindle_sent: bool | None = None
        self._spindle_sent_t = 0.0
        self._next_state = 0.0
        self._cmd_arrivals: deque[float] = deque(maxlen=64)
        self.latencies_s: deque[float] = deque(maxlen=100_000)  # ARM_COMMAND -> joint target
        self.targets_sent = 0
        self._state_cls = channels.message_class("arm_state_t")

    # --- start ----------------------------------------------------------------------------
    def start(
        self,
        timeout_s: float = 30.0,
        poll: Callable[[], None] | None = None,
        limits_timeout_s: float = 2.0,
    ) -> None:
        """Wait for the driver's joint states, then briefly for its limits (they tighten the
        model's; SmartArmStack publishes them, another driver may not)."""
        deadline = self.clock() + timeout_s
        sample = None
        limits_deadline = math.inf
        while sample is None or self.transport.limits() is None:
            sample = self.transport.poll() or sample
            now = self.clock()
            if sample is not None and limits_deadline == math.inf:
                limits_deadline = now + limits_timeout_s
            if sample is None and now > deadline:
                raise BridgeStartError(f"no joint states from the driver in {timeout_s:.0f} s")
            if now > limits_deadline:
                log.warning("the driver sent no joint limits: using the model's")
                break
            if poll is not None:
                poll()
            else:
                time.sleep(0.005)
        assert sample is not None
        if len(sample.position) != self.kin.dof:
            raise BridgeStartError(
                f"the driver reports {len(sample.position)} joints; the model has {self.kin.dof}"
            )
        self._tighten_limits()
        self.ctrl = TaskController(self.kin, self.clock, sample.position, guard=self.guard_config)
        self._sample, self._last_sample_t = sample, self.clock()
        self.bus.subscribe(channels.ARM_COMMAND, self.on_command)
        self.bus.subscribe(channels.FORCE, self.on_force)
        tip = self.kin.tip_mm(sample.position)
        log.info("driver up: tip at %s mm (task frame)", np.round(tip, 3).tolist())

    def _tighten_limits(self) -> None:
        got = self.transport.limits()
        if got is None:
            return
        lo, hi = got
        if len(lo) != self.kin.dof or len(hi) != self.kin.dof:
            log.warning("the driver's limits have %d/%d values: ignored", len(lo), len(hi))
            return
        self.kin.lower = np.maximum(self.kin.lower, lo)
        self.kin.upper = np.minimum(self.kin.upper, hi)

    # --- LCM inputs -----------------------------------------------------------------------
    def on_command(self, msg: Any) -> None:
        assert self.ctrl is not None
        self._cmd_arrivals.append(self.clock())
        self.ctrl.on_command(msg)

    def on_force(self, msg: Any) -> None:
        assert self.ctrl is not None
        self.ctrl.on_force(float(msg.force_n), int(msg.status))

    # --- the loop -------------------------------------------------------------------------
    def tick(self) -> None:
        """Serve whatever is due now: a new joint state, the driver watchdog, ARM_STATE."""
        ctrl = self.ctrl
        assert ctrl is not None
        now = self.clock()
        sample = self.transport.poll()
        if sample is not None:
            self._on_sample(sample, now)
        elif not self._driver_silent and now - self._last_sample_t > self.cfg.driver_timeout_s:
            self._driver_silent = True
            ctrl.drive_fault(
                f"the robot driver stopped publishing joint states "
                f"({now - self._last_sample_t:.2f} s silent)"
            )
            log.error("driver silent: %s", ctrl.ref.fault_message)
        if now >= self._next_state:
            self._publish_state(now)
            period = 1.0 / STATE_HZ
            self._next_state = max(self._next_state + period, now + 0.5 * period)

    def _on_sample(self, sample: JointSample, now: float) -> None:
        ctrl = self.ctrl
        assert ctrl is not None
        nominal = 1.0 / self.cfg.rate_hz
        dt = min(max(now - self._last_sample_t, 0.25 * nominal), 4.0 * nominal)
        self._last_sample_t = now
        self._sample = sample
        if self._driver_silent:
            self._driver_silent = False
            ctrl.resync(sample.position)
            ctrl.clear_drive_fault()
            log.warning("driver back: holding where the joints are")
        target = ctrl.step(dt, sample.position)
        self.transport.send_target(target)
        self.targets_sent += 1
        sent = self.clock()
        while self._cmd_arrivals:
            self.latencies_s.append(sent - self._cmd_arrivals.popleft())
        spindle = ctrl.spindle_on
        if spindle != self._spindle_sent or sent - self._spindle_sent_t > 1.0:
            self.transport.send_spindle(spindle)
            self._spindle_sent, self._spindle_sent_t = spindle, sent

    def _publish_state(self, now: float) -> None:
        ctrl = self.ctrl
        assert ctrl is not None
        qd = self._sample.velocity if self._sample is not None else None
        if qd is not None and len(qd) != self.kin.dof:
            qd = None
        fields = ctrl.state(qd)
        m = self._state_cls()
        m.utime = int(now * 1e6)
        for name, value in fields.items():
            setattr(m, name, value)
        self.bus.publish(channels.ARM_STATE, m)

    def run(self, should_stop: Callable[[], bool]) -> None:
        while not should_stop():
            self.bus.handle(0.001)
            self.bus.drain()
            self.tick()
