"""Faults by name at the device boundary: the force chain's (dropout, stuck, rail, drift, gain,
spike, a second sampler), the cameras' (freeze, repeat) and the arm's (drive fault, frozen
state)."""

from __future__ import annotations

import errno

import pytest
from ards import channels
from ards.services.vision import VisionStats

from sim_devices.devices.arm import FAULT_DRIVE, MODE_MOVE_TO, MODE_VELOCITY
from sim_devices.devices.force_chain import make_ads1115, make_force_output
from sim_devices.scenarios.faults import FAULT_NAMES, FaultSpec, parse_fault
from sim_devices.scoring import scorer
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
        "force_rail",
        "force_drift",
        "gain_error",
        "force_spike",
        "second_sampler",
        "camera_freeze",
        "stereo_repeat",
        "arm_fault",
        "arm_state_frozen",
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


def test_stuck_sensor_freezes_the_output_noise_and_all_while_the_world_moves_on() -> None:
    world, drv = _pressing_world()
    out = make_force_output(world)
    live = [out.volts(world.t + k * 1e-3) for k in range(3)]
    assert len(set(live)) == 3  # the load cell's noise: no two readings alike
    world.inject("stuck_sensor", duration_s=1.0)
    stuck = out.volts(world.t)
    drv.send(MODE_MOVE_TO, target=(0.0, 0.0, 3.0), max_speed=2.0)  # lift off
    world.step(0.5)
    assert world.contact_force_n() == 0.0
    assert out.volts(world.t) == stuck  # the same bits: the same ADC code
    world.step(0.6)
    assert out.volts(world.t) == pytest.approx(out.loadcell.ideal_volts(0.0), abs=0.01)


def test_output_stage_faults_rail_drift_and_gain() -> None:
    world, _ = _pressing_world()
    out = make_force_output(world, noise_v_rms=0.0)
    sens, true = out.sensitivity_v_per_n, world.force_input_n()
    assert true > 0.1

    def reading() -> float:
        return (out.volts(world.t) - out.offset_v) / sens

    world.inject("gain_error")  # half the true force
    assert reading() == pytest.approx(0.5 * world.force_input_n(), abs=2e-3)
    world.faults.specs.clear()
    world.inject("force_rail", magnitude=0.05)  # clipped at 0.05 N, below the full scale
    assert reading() == pytest.approx(0.05, abs=1e-9)
    world.faults.specs.clear()
    world.inject("force_drift")  # -0.05 N/s from now
    f0 = reading()
    world.step(1.0)  # the flap is held: the true force hardly changes
    assert reading() - world.force_input_n() == pytest.approx(f0 - true - 0.05, abs=0.01)


def test_a_dropout_injected_mid_run_reaches_the_lockstep_chip() -> None:
    # The lockstep runtime builds its chip through make_ads1115, which listens to the world's
    # faults: a dropout thrown after the build must make it NAK (it silently did nothing).
    world = World("fresh", 4)
    clock = [0.0]
    chip = make_ads1115(world, 0.0, clock=lambda: clock[0], sleep=lambda s: None)
    chip.write_i2c_block_data(ADS_ADDR, REG_CONFIG, [0x83, 0x83])
    clock[0] = world.t = 0.05
    chip.read_i2c_block_data(ADS_ADDR, 0x00, 2)
    world.inject("sensor_dropout", duration_s=0.2)
    clock[0] = world.t = 0.06
    with pytest.raises(OSError):
        chip.read_i2c_block_data(ADS_ADDR, 0x00, 2)


def test_second_sampler_publishes_force_with_its_own_identity() -> None:
    world = World("fresh", 4)
    bus = world.make_bus()
    got: list = []
    bus.subscribe(channels.FORCE, got.append)
    world.step(0.1)
    bus.drain()
    assert got == []
    world.inject("second_sampler", duration_s=0.5)
    world.step(0.25)
    bus.drain()
    assert 30 <= len(got) <= 34  # 128 SPS
    assert len({m.source_id for m in got}) == 1 and got[0].source_id != 0
    assert [m.seq for m in got] == list(range(1, len(got) + 1))
    assert all(m.force_n == 0.0 for m in got)
    world.step(0.5)
    n = len(got)
    bus.drain()
    assert len(got) - n <= 34  # it stops with the fault


def test_arm_state_frozen_repeats_the_state_while_the_arm_moves() -> None:
    world = World("fresh", 4)
    bus = world.make_bus()
    states: list = []
    bus.subscribe(channels.ARM_STATE, states.append)
    drv = Driver(world)
    drv.send(MODE_VELOCITY, velocity=(1.0, 0.0, 0.0), max_speed=1.0)
    world.step(0.2)
    world.inject("arm_state_frozen", duration_s=0.3)
    world.step(0.01)
    bus.drain()
    states.clear()
    x0 = world.arm.tip()[0]
    world.step(0.2)
    bus.drain()
    assert world.arm.tip()[0] > x0 + 0.15  # the arm moves on
    assert len({tuple(m.tip_mm) for m in states}) == 1  # what it reports does not
    assert len({m.utime for m in states}) == len(states)
    world.step(0.2)
    states.clear()
    world.step(0.05)
    bus.drain()
    assert states[-1].tip_mm[0] == pytest.approx(world.arm.tip()[0], abs=0.02)


@pytest.mark.slow
def test_stereo_repeat_sends_the_last_images_under_new_seqs() -> None:
    world = World("fresh", 4)
    world.inject(FaultSpec("stereo_repeat", start_s=0.2, duration_s=0.3))
    cam = world.stereo_camera(fps=10.0)
    stats = VisionStats()
    frames = []
    for _ in range(16):
        f = cam.read()
        if f is not None:
            frames.append((round(world.t, 2), f, stats.count(f)))
        world.step(0.05)
    seqs = [f.seq for _, f, _ in frames]
    assert seqs == sorted(set(seqs))  # every frame has a new seq
    during = [new for t, _, new in frames if 0.2 <= t < 0.5]
    assert during and not any(during)  # ... but the vision service sees none of them as new
    assert stats.frames_repeated == len(during)
    assert frames[-1][2]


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
