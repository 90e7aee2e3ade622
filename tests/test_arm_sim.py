"""The sim arm: limits, latency, workspace, faults, ARM_STATE on the bus, and its own process."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ards import channels
from ards.auth import Authenticator, write_key_file
from ards.lcm_bus import Bus
from fake_clock import FakeClock

from sim_devices.devices.arm import (
    FAULT_COMMAND_TIMEOUT,
    FAULT_DRIVE,
    FAULT_NONE,
    FAULT_WORKSPACE,
    MODE_MOVE_TO,
    MODE_RETRACT,
    MODE_STOP,
    MODE_VELOCITY,
    SimArm,
    make_command,
)
from sim_devices.params import ArmConfig


def run(arm: SimArm, clock: FakeClock, seconds: float, dt: float = 0.01) -> list[tuple]:
    trace = []
    for _ in range(round(seconds / dt)):
        clock.t += dt
        arm.advance(dt)
        trace.append((clock.t, *arm.tip(), *arm.vel))
    return trace


def test_move_to_respects_speed_and_acceleration_and_arrives() -> None:
    clock = FakeClock(0.0)
    arm = SimArm(ArmConfig(), clock)
    arm.on_command(make_command(MODE_MOVE_TO, seq=1, target=(6.0, -2.0, 1.0), max_speed=4.0))
    tr = np.array(run(arm, clock, 4.0))
    speed = np.linalg.norm(tr[:, 4:7], axis=1)
    assert speed.max() <= 4.0 + 1e-9
    acc = np.linalg.norm(np.diff(tr[:, 4:7], axis=0), axis=1) / 0.01
    assert acc.max() <= ArmConfig().max_accel_mm_s2 + 1e-6
    assert arm.tip() == (6.0, -2.0, 1.0) and not arm.moving and arm.seq_ack == 1
    # A speed above the arm's own limit is capped at it.
    arm.on_command(make_command(MODE_MOVE_TO, seq=2, target=(-6.0, 2.0, 6.0), max_speed=99.0))
    tr = np.array(run(arm, clock, 3.0))
    assert np.linalg.norm(tr[:, 4:7], axis=1).max() <= ArmConfig().max_speed_mm_s + 1e-9


def test_commands_take_effect_after_the_latency() -> None:
    clock = FakeClock(0.0)
    cfg = ArmConfig(latency_s=0.03, latency_jitter_s=0.0)
    arm = SimArm(cfg, clock)
    z0 = arm.tip()[2]
    arm.on_command(make_command(MODE_VELOCITY, seq=1, velocity=(0, 0, -1.0), max_speed=1.0))
    tr = run(arm, clock, 0.1)
    moved = [t for (t, _x, _y, z, *_v) in tr if z < z0]
    assert moved and 0.03 <= moved[0] <= 0.05
    assert arm.seq_ack == 1


def test_workspace_refusal_sets_fault_and_next_valid_command_clears_it() -> None:
    clock = FakeClock(0.0)
    arm = SimArm(ArmConfig(), clock)
    start = arm.tip()
    arm.on_command(make_command(MODE_MOVE_TO, seq=1, target=(0.0, 0.0, -10.0)))
    run(arm, clock, 0.5)
    assert arm.fault == FAULT_WORKSPACE and "outside workspace" in arm.fault_message
    assert arm.tip() == start
    arm.on_command(make_command(MODE_MOVE_TO, seq=2, target=(1.0, 0.0, 4.0)))
    run(arm, clock, 2.0)
    assert arm.fault == FAULT_NONE and arm.tip() == (1.0, 0.0, 4.0)
    # Velocity mode stops at the wall with the same fault.
    arm.on_command(make_command(MODE_VELOCITY, seq=3, velocity=(0, 0, -10.0), max_speed=10.0))
    for _ in range(40):
        run(arm, clock, 0.1)
        arm.on_command(make_command(MODE_VELOCITY, seq=3, velocity=(0, 0, -10.0), max_speed=10))
    assert arm.fault == FAULT_WORKSPACE
    assert arm.tip()[2] == pytest.approx(ArmConfig().workspace_min_mm[2])


def test_velocity_mode_needs_refreshing() -> None:
    clock = FakeClock(0.0)
    arm = SimArm(ArmConfig(velocity_timeout_s=0.5), clock)
    arm.on_command(make_command(MODE_VELOCITY, seq=1, velocity=(0.5, 0, 0), max_speed=1.0))
    run(arm, clock, 0.4)
    assert arm.fault == FAULT_NONE and arm.vel[0] > 0
    run(arm, clock, 0.5)
    assert arm.fault == FAULT_COMMAND_TIMEOUT
    run(arm, clock, 0.2)
    assert arm.vel == [0.0, 0.0, 0.0]


def test_drive_fault_brakes_and_ignores_commands_until_cleared() -> None:
    clock = FakeClock(0.0)
    arm = SimArm(ArmConfig(), clock)
    arm.on_command(make_command(MODE_MOVE_TO, seq=1, target=(5.0, 0.0, 5.0), spindle=True))
    run(arm, clock, 0.3)
    arm.set_fault(FAULT_DRIVE, "test")
    here = arm.tip()
    assert arm.spindle_cmd is False
    arm.on_command(make_command(MODE_MOVE_TO, seq=2, target=(-5.0, 0.0, 5.0)))
    run(arm, clock, 1.0)
    assert arm.tip() == here and arm.fault == FAULT_DRIVE and arm.seq_ack == 1
    arm.clear_fault()
    arm.on_command(make_command(MODE_MOVE_TO, seq=3, target=(-5.0, 0.0, 5.0)))
    run(arm, clock, 4.0)
    assert arm.tip() == (-5.0, 0.0, 5.0)


def test_retract_stops_then_goes_straight_up() -> None:
    clock = FakeClock(0.0)
    arm = SimArm(ArmConfig(), clock)
    arm.on_command(make_command(MODE_MOVE_TO, seq=1, target=(3.0, 0.0, 0.0)))
    run(arm, clock, 3.0)
    arm.on_command(make_command(MODE_VELOCITY, seq=2, velocity=(1.0, 0, 0), max_speed=1.0))
    run(arm, clock, 0.5)
    arm.on_command(make_command(MODE_RETRACT, seq=3))
    tr = np.array(run(arm, clock, 3.0))
    x_stop = tr[-1, 1]
    assert arm.tip()[2] == pytest.approx(ArmConfig().safe_height_mm)
    rising = tr[tr[:, 3] > 0.01]
    assert np.allclose(rising[:, 1], x_stop)  # no sideways motion once it goes up
    assert arm.mode == MODE_RETRACT and not arm.moving


def test_arm_state_at_100_hz_on_the_bus_with_seq_ack() -> None:
    from sim_devices.world import World

    world = World("fresh", 1)
    bus = world.make_bus("memq://", "_arm")
    states = []
    bus.subscribe(channels.ARM_STATE, states.append)
    # Level, not down: there is no FORCE on this bus, and the arm's guard stops a descent then.
    cmd = make_command(MODE_MOVE_TO, seq=7, target=(1.0, 1.0, 5.0), max_speed=2.0)
    bus.publish(channels.ARM_COMMAND, cmd)
    for _ in range(100):  # 1 s
        bus.drain()
        world.step(0.01)
    bus.drain()
    assert 99 <= len(states) <= 101
    utimes = np.array([s.utime for s in states])
    assert np.allclose(np.diff(utimes), 10_000)
    assert states[-1].seq_ack == 7 and states[-1].fault == FAULT_NONE
    assert states[-1].tip_mm[0] > 0.5
    bus.publish(channels.ARM_COMMAND, make_command(MODE_STOP, seq=8))
    bus.drain()
    world.step(0.1)
    assert world.arm.seq_ack == 8


@pytest.mark.hil
def test_standalone_sim_arm_process_over_udpm(udpm_url: str, suffix: str, tmp_path: Path) -> None:
    key_file = write_key_file(tmp_path / "rig.key")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ards",
            "sim",
            "arm",
            "--scenario",
            "fresh",
            "--lcm-url",
            udpm_url,
            "--channel-suffix",
            suffix,
            "--duration",
            "20",
            "--key-file",
            str(key_file),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        bus = Bus(
            udpm_url, suffix, clock=time.monotonic, auth=Authenticator.from_key_file(key_file)
        )
        states = []
        bus.subscribe(channels.ARM_STATE, states.append)
        deadline = time.monotonic() + 10
        while not states and time.monotonic() < deadline:
            bus.handle(0.1)
        assert states, "no ARM_STATE from the sim arm process"
        # Forged (another key), tampered and plain commands for 1 s: the arm does not move.
        tip0 = list(states[-1].tip_mm)
        full = bus.full_name(channels.ARM_COMMAND)
        forger = Authenticator.ephemeral(clock=time.time)
        t_end = time.monotonic() + 1.0
        seq = 100
        while time.monotonic() < t_end:
            seq += 1
            bad = make_command(MODE_MOVE_TO, seq=seq, target=(3.0, 0.0, 4.0), max_speed=5.0)
            data = bad.encode()
            bus.lc.publish(full, forger.sign(full, data))
            bus.lc.publish(full, data)
            good = bytearray(bus.auth.sign(full, data))
            good[40] ^= 0x01  # a payload byte changed on the way
            bus.lc.publish(full, bytes(good))
            bus.handle(0.02)
        assert all(s.seq_ack < 100 for s in states), "a refused ARM_COMMAND was applied"
        assert list(states[-1].tip_mm) == pytest.approx(tip0, abs=1e-9)
        # Level: without --can there is no FORCE, and the arm's guard would stop a descent.
        cmd = make_command(MODE_MOVE_TO, seq=42, target=(2.0, 0.0, 5.0), max_speed=5.0)
        sent = False
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            if not sent:
                bus.publish(channels.ARM_COMMAND, cmd)
                sent = True
            bus.handle(0.05)
            last = states[-1]
            if last.seq_ack == 42 and not last.moving:
                break
        last = states[-1]
        assert last.seq_ack == 42
        assert math.isclose(last.tip_mm[0], 2.0, abs_tol=1e-3)
        # Real time: about 100 states per second.
        n0, t0 = len(states), time.monotonic()
        while time.monotonic() - t0 < 1.0:
            bus.handle(0.05)
        assert 60 <= len(states) - n0 <= 140
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=10)
    assert proc.returncode in (0, -15), err
