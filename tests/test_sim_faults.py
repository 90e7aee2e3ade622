"""Faults by name at the device boundary: sensor dropout, stuck sensor, force spike, camera
freeze, arm fault."""

from __future__ import annotations

import errno

import pytest

from sim_devices import scorer
from sim_devices.arm import FAULT_DRIVE, MODE_MOVE_TO, MODE_VELOCITY
from sim_devices.faults import FAULT_NAMES, FaultSpec, parse_fault
from sim_devices.scripted import Driver
from sim_devices.world import World

ADS_ADDR = 0x48
REG_CONFIG = 0x01  # written 0x8383: AIN0-AIN1, +-2.048 V, continuous, 128 SPS


def _pressing_world() -> tuple[World, Driver]:
    world = World("fresh", 4)
    drv = Driver(world)
    zs = scorer.surface_z(world, 0.0, 0.0)
    drv.move_to((0.0, 0.0, zs + 0.01))
    drv.send(MODE_MOVE_TO, target=(0.0, 0.0, zs - 0.005), max_speed=0.05)
    world.step(0.5)
    return world, drv


def test_unknown_fault_names_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown fault 'melt'"):
        FaultSpec("melt")
    assert set(FAULT_NAMES) == {
        "sensor_dropout",
        "stuck_sensor",
        "force_spike",
        "camera_freeze",
        "arm_fault",
    }
    spec = parse_fault("force_spike@12.5+0.02:2.0")
    assert (spec.start_s, spec.duration_s, spec.magnitude) == (12.5, 0.02, 2.0)


def test_force_spike_adds_to_the_measured_force_only() -> None:
    world, _ = _pressing_world()
    f0 = world.force_input_n()
    assert f0 > 0.1
    world.inject("force_spike", magnitude=2.0, duration_s=0.02)
    assert world.force_input_n() == pytest.approx(world.contact_force_n() + 2.0)
    world.step(0.03)
    assert world.force_input_n() == pytest.approx(world.contact_force_n())


def test_stuck_sensor_freezes_the_reading_while_the_world_moves_on() -> None:
    world, drv = _pressing_world()
    world.inject("stuck_sensor", duration_s=1.0)
    stuck = world.force_input_n()
    drv.send(MODE_MOVE_TO, target=(0.0, 0.0, 3.0), max_speed=2.0)  # lift off
    world.step(0.5)
    assert world.contact_force_n() == 0.0
    assert world.force_input_n() == stuck
    world.step(0.6)
    assert world.force_input_n() == 0.0


def test_sensor_dropout_makes_the_ads1115_nak() -> None:
    world = World("fresh", 4)
    chip = world.ads1115()
    chip.write_i2c_block_data(ADS_ADDR, REG_CONFIG, [0x83, 0x83])
    world.step(0.05)
    chip.read_i2c_block_data(ADS_ADDR, 0x00, 2)  # answers
    world.inject("sensor_dropout", duration_s=0.2)
    world.step(0.01)
    with pytest.raises(OSError) as exc:
        chip.read_i2c_block_data(ADS_ADDR, 0x00, 2)
    assert exc.value.errno == errno.EREMOTEIO
    world.step(0.3)
    chip.read_i2c_block_data(ADS_ADDR, 0x00, 2)  # back


def test_arm_fault_stops_the_arm_and_shows_in_arm_state() -> None:
    world = World("fresh", 4)
    drv = Driver(world)
    drv.send(MODE_VELOCITY, velocity=(1.0, 0.0, 0.0), max_speed=1.0, spindle=True)
    world.step(0.3)
    world.inject("arm_fault", duration_s=0.5)
    world.step(0.02)
    x = world.arm.tip()[0]
    msg = world.arm.state_message()
    assert msg.fault == FAULT_DRIVE and not msg.spindle_on and "drive fault" in msg.fault_message
    drv.send(MODE_VELOCITY, velocity=(1.0, 0.0, 0.0), max_speed=1.0)
    world.step(0.2)
    assert world.arm.tip()[0] == x  # commands are ignored while faulted
    world.step(0.4)
    assert world.arm.fault == 0  # the injected fault had a duration


@pytest.mark.slow
def test_camera_freeze_is_scheduled_by_time() -> None:
    world = World("fresh", 4)
    world.inject(FaultSpec("camera_freeze", start_s=0.2, duration_s=0.3))
    cam = world.stereo_camera(fps=10.0)
    seqs = []
    for _ in range(16):
        f = cam.read()
        if f is not None:
            seqs.append((round(world.t, 2), f.seq))
        world.step(0.05)
    frozen = [s for t, s in seqs if 0.2 <= t < 0.5]
    assert len(set(frozen)) == 1  # one frame, again and again
    assert seqs[-1][1] > frozen[0]
