"""The sim arm enforces the arm-side guard on its bus (memq): FORCE silent or over the limit while
descending or cutting, no command below the safe height; the stop, its fault, its latch."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from ards import channels
from ards.arm_guard import ArmGuardConfig
from ards.channels import message_class
from ards.lcm_bus import Bus

from sim_devices.devices.arm import (
    FAULT_GUARD,
    FAULT_NONE,
    MODE_MOVE_TO,
    MODE_RETRACT,
    MODE_STOP,
    SimArm,
    make_command,
)
from sim_devices.params import ArmConfig

ForceSample = message_class("force_sample_t")
PERIOD = 1 / 128


class Rig:
    """A sim arm on a memq bus with a FORCE source and a supervisor's keep-alive, each of which
    a test can silence."""

    def __init__(self, suffix: str, start_z: float = 0.5, **guard: Any) -> None:
        self.t = 0.0
        cfg = ArmConfig(start_mm=(0.0, 0.0, start_z), latency_jitter_s=0.0)
        if guard:
            cfg.guard = ArmGuardConfig(**guard)
        self.arm = SimArm(cfg, clock=lambda: self.t)
        self.bus = Bus("memq://", suffix, clock=lambda: self.t)
        self.arm.attach(self.bus)
        self.states: list[Any] = []
        self.bus.subscribe(channels.ARM_STATE, self.states.append)
        self.force_on = True
        self.force_n = 0.05
        self.commands_on = True
        self.command: Any = None
        self.seq = 0
        self._next_force = 0.0
        self._next_command = 0.0

    def send(self, mode: int, **kw: Any) -> None:
        self.seq += 1
        self.command = make_command(mode, seq=self.seq, **kw)
        self.bus.publish(channels.ARM_COMMAND, self.command)
        self._next_command = self.t + 0.2
        self.bus.drain()

    def run(self, seconds: float, dt: float = 0.01) -> None:
        for _ in range(round(seconds / dt)):
            self.t += dt
            while self.force_on and self._next_force <= self.t:
                msg = ForceSample()
                msg.utime = msg.utime_sample = round(self._next_force * 1e6)
                msg.force_n = self.force_n
                self.bus.publish(channels.FORCE, msg)
                self._next_force += PERIOD
            if not self.force_on:
                self._next_force = self.t
            if self.commands_on and self.command is not None and self.t >= self._next_command:
                self.bus.publish(channels.ARM_COMMAND, self.command)  # keep-alive: same seq
                self._next_command += 0.2
            self.bus.drain()
            self.arm.advance(dt)
        self.bus.drain()

    def first_fault(self) -> Any:
        return next((s for s in self.states if s.fault != FAULT_NONE), None)


def press(rig: Rig, speed: float = 0.05, spindle: bool = False) -> None:
    rig.send(MODE_MOVE_TO, target=(0.0, 0.0, -1.0), max_speed=speed, spindle=spindle)


def test_silent_force_while_moving_down_stops_the_arm_and_reports_the_fault(suffix: str) -> None:
    rig = Rig(suffix)
    press(rig, speed=1.0)
    rig.run(0.5)
    assert rig.arm.vel[2] < -0.9 and rig.first_fault() is None
    rig.force_on = False
    t_silent = rig.t
    rig.run(0.2)
    s = rig.first_fault()
    assert s is not None and s.fault == FAULT_GUARD
    t_fault = s.utime * 1e-6
    # 3 periods (23.4 ms) after the last sample, to within one physics step.
    assert t_silent - PERIOD + 3 * PERIOD < t_fault <= t_silent + 3 * PERIOD + 0.011
    assert "no FORCE sample" in s.fault_message and "tip moved down" in s.fault_message
    assert rig.arm.vel == [0.0, 0.0, 0.0] and rig.arm.mode == MODE_STOP and not rig.arm.moving
    # A controlled stop at 50 mm/s^2 from 1 mm/s: 0.01 mm of travel after the fault.
    assert s.tip_mm[2] - rig.arm.pos[2] <= 0.011
    # The keep-alive (same seq) goes on and FORCE is still silent: it stays stopped.
    rig.run(1.0)
    assert rig.states[-1].fault == FAULT_GUARD and rig.arm.vel == [0.0, 0.0, 0.0]


def test_silent_command_stream_below_the_safe_height_stops_it(suffix: str) -> None:
    rig = Rig(suffix)
    press(rig)
    rig.run(2.0)
    assert rig.first_fault() is None and rig.arm.moving
    rig.commands_on = False  # the supervisor died; FORCE goes on
    last_command = rig._next_command - 0.2
    rig.run(1.0)
    s = rig.first_fault()
    assert s is not None and s.fault == FAULT_GUARD
    assert 0.5 < s.utime * 1e-6 - last_command <= 0.5 + 0.011
    assert (
        "no ARM_COMMAND for 0.5" in s.fault_message and "below the safe height" in s.fault_message
    )
    assert not rig.arm.moving and rig.arm.vel == [0.0, 0.0, 0.0]


def test_above_the_safe_height_nothing_trips(suffix: str) -> None:
    rig = Rig(suffix, start_z=3.0)
    rig.send(MODE_MOVE_TO, target=(4.0, 0.0, 3.0), max_speed=2.0)
    rig.commands_on = False  # commands silent for seconds, FORCE too, the arm level
    rig.force_on = False
    rig.run(4.0)
    assert rig.first_fault() is None, rig.first_fault().fault_message
    assert rig.arm.tip() == (4.0, 0.0, 3.0)
    # Retracted to its safe height at the end of a trial and left there by the supervisor, the
    # arm stays unfaulted (FORCE goes on: the sim arm settles its last 0.02 mm downwards).
    rig.commands_on = rig.force_on = True
    rig.send(MODE_MOVE_TO, target=(4.0, 0.0, 0.5), max_speed=5.0)
    rig.run(2.0)
    rig.send(MODE_RETRACT)
    rig.run(0.3)
    rig.commands_on = False
    rig.run(3.0)
    assert rig.first_fault() is None, rig.first_fault().fault_message
    assert rig.arm.tip()[2] == pytest.approx(5.0)


def test_over_limit_force_with_the_spindle_on_stops_it_and_drops_the_spindle(suffix: str) -> None:
    rig = Rig(suffix, start_z=0.5)
    rig.send(MODE_MOVE_TO, target=(2.0, 0.0, 0.5), max_speed=1.0, spindle=True)  # level
    rig.run(0.5)
    assert rig.arm.spindle > 0.9 and rig.first_fault() is None
    rig.force_n = 2.3
    rig.run(0.05)
    s = rig.first_fault()
    assert s is not None and s.fault == FAULT_GUARD and not s.spindle_on
    assert "+2.300 N over the arm's hard limit of 2 N while the spindle ran" in s.fault_message
    rig.run(1.5)  # it spins down in about 1 s
    assert rig.arm.spindle == 0.0 and rig.arm.vel == [0.0, 0.0, 0.0]


def test_a_nan_force_stops_a_descent_and_the_keep_alive_does_not_release_it(suffix: str) -> None:
    rig = Rig(suffix)
    press(rig, speed=0.5)
    rig.run(0.3)
    rig.force_n = math.nan
    rig.run(0.05)
    assert rig.arm.fault == FAULT_GUARD and "not a number" in rig.arm.fault_message
    here = rig.arm.tip()
    rig.force_n = 0.05  # good again; the supervisor's keep-alive re-sends the press (same seq)
    rig.run(1.0)
    assert rig.arm.tip() == here and rig.states[-1].fault == FAULT_GUARD


def test_the_latch_order_release_then_take(suffix: str) -> None:
    rig = Rig(suffix)
    press(rig, speed=0.5)
    rig.run(0.3)
    rig.force_on = False
    rig.run(0.1)
    assert rig.arm.fault == FAULT_GUARD
    here = rig.arm.tip()
    # FORCE still silent: a new motion command is neither taken nor releases the latch.
    rig.send(MODE_MOVE_TO, target=(3.0, 0.0, 0.0), max_speed=2.0)
    rig.run(0.3)
    assert rig.arm.tip() == here and rig.arm.fault == FAULT_GUARD and rig.arm.seq_ack < rig.seq
    # A retract is taken while latched: up is safe.
    rig.send(MODE_RETRACT)
    rig.run(0.3)
    assert rig.arm.seq_ack == rig.seq and rig.arm.tip()[2] > here[2]
    assert rig.arm.fault == FAULT_GUARD
    # FORCE back and a new command: released, the fault cleared, the command taken.
    rig.force_on = True
    rig.run(0.05)
    rig.send(MODE_MOVE_TO, target=(1.0, 0.0, 2.0), max_speed=5.0)
    rig.run(1.5)
    assert rig.arm.fault == FAULT_NONE and rig.arm.tip() == (1.0, 0.0, 2.0)
    assert rig.states[-1].fault == FAULT_NONE and rig.arm.guard is not None
    assert rig.arm.guard.trips == 1


def test_the_guard_is_widened_from_the_arm_config(suffix: str) -> None:
    rig = Rig(suffix, force_silence_periods=64, command_timeout_s=1.0)  # 0.5 s and 1 s
    press(rig)
    rig.run(0.5)
    rig.force_on = False
    rig.run(0.4)
    assert rig.first_fault() is None
    rig.run(0.2)
    s = rig.first_fault()
    assert s is not None and "64 periods" in s.fault_message


def test_after_a_stall_of_its_process_the_arm_takes_no_unread_force_for_a_silence(
    suffix: str,
) -> None:
    """In real time (``ards sim arm``) the arm's clock is the physics step's; a process that slept
    reads what came meanwhile, then catches up in steps. Stamped by the host's clock as read, the
    FORCE that waited unread is no silence; a FORCE that stopped still is."""
    host, phys = [0.0], [0.0]
    arm = SimArm(ArmConfig(start_mm=(0.0, 0.0, 0.5)), clock=lambda: phys[0])
    bus = Bus("memq://", suffix, clock=lambda: host[0])
    arm.attach(bus, arrival_clock=lambda: host[0])
    press = make_command(MODE_MOVE_TO, seq=1, target=(0.0, 0.0, -1.0), max_speed=0.05)
    next_force, next_command = [0.0], [0.0]

    def live(until: float, force: bool = True) -> None:  # what the sampler and supervisor send
        while force and next_force[0] <= until:
            bus.publish(channels.FORCE, ForceSample())
            next_force[0] += PERIOD
        while next_command[0] <= until:
            bus.publish(channels.ARM_COMMAND, press)
            next_command[0] += 0.2

    def loop(seconds: float, stall_s: float = 0.0, force: bool = True) -> None:
        for _ in range(round(seconds / 0.01)):
            host[0] += stall_s or 0.01
            stall_s = 0.0
            live(host[0], force)
            bus.drain()  # as the real-time loop: read first, then the physics catches up
            while phys[0] < host[0] - 1e-9:
                phys[0] += 0.01
                arm.advance(0.01)

    loop(1.0)
    assert arm.vel[2] < 0 and arm.fault == FAULT_NONE
    loop(0.5, stall_s=0.2)  # the process slept 200 ms (FORCE was sent all along)
    assert arm.fault == FAULT_NONE and arm.vel[2] < 0
    next_force[0] = math.inf  # the sampler is gone
    loop(0.1, force=False)
    assert arm.fault == FAULT_GUARD and "no FORCE sample" in arm.fault_message


def test_ards_up_refuses_a_bad_world_config_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from ards.cli import run

    bad = tmp_path / "world.toml"
    bad.write_text("[arm.guard]\ncommand_timeout_s = -1.0\n")
    out = tmp_path / "run"
    assert run(["up", "--sim", "--world-config", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"ards up: {bad}: arm.guard.command_timeout_s = -1.0: must be >= 1e-09"]
    assert not out.exists()  # refused before anything started
