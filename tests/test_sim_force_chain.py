"""The world's force reaches the sampler through the load cell and the emulated ADS1115 or CAN
node, as hardware would give it."""

from __future__ import annotations

import uuid

import can
import numpy as np
import pytest
from ards import channels
from ards.lcm_bus import Bus
from ards.sampler.ads1115 import Ads1115Source
from ards.sampler.can_source import CanSource
from ards.sampler.config import SamplerConfig
from ards.sampler.core import Sampler
from fake_clock import FakeClock

from sim_devices.devices.ads1115 import Ads1115Emulator
from sim_devices.devices.arm import MODE_MOVE_TO
from sim_devices.devices.force_chain import make_loadcell
from sim_devices.scoring import scorer
from sim_devices.scripted import Driver
from sim_devices.world import World


def _run(world: World, clock: FakeClock, sampler: Sampler, bus: Bus, seconds: float, node=None):
    t_end = clock.t + seconds
    while clock.t < t_end - 1e-9:
        t1 = clock.t + 0.01
        world.run_until(t1)
        if node is not None:
            node.step_until(t1, clock.set)
        sampler.step_until(t1, clock.set)
        clock.set(t1)
        bus.drain()


def _press(world: World, depth_mm: float) -> None:
    drv = Driver(world)
    zs = scorer.surface_z(world, -2.0, 1.0)
    drv.move_to((-2.0, 1.0, zs + 0.02))
    drv.send(MODE_MOVE_TO, target=(-2.0, 1.0, zs - depth_mm), max_speed=0.05)


@pytest.mark.slow
def test_sampler_reads_the_contact_force_through_the_ads1115() -> None:
    world = World("fresh", 21)
    world.step(0.01)
    clock = FakeClock(world.t)
    bus = Bus("memq://", clock=clock)
    got = []
    bus.subscribe(channels.FORCE, got.append)
    cell = make_loadcell(world)
    chip = Ads1115Emulator(cell.volts, clock=clock, osc_error=0.03, sleep=lambda s: None)
    cfg = SamplerConfig(source="sim", sensitivity=cell.sensitivity_v_per_n, offset=cell.offset_v)
    source = Ads1115Source(
        chip,
        address=cfg.address,
        input=cfg.input,
        gain=cfg.gain,
        rate=cfg.rate,
        ready="rdy",
        rdy=chip.rdy,
        clock=clock,
        sleep=lambda s: None,
        name="sim",
    )
    sampler = Sampler(source, bus, cfg, clock=clock)
    sampler.start()
    _run(world, clock, sampler, bus, 1.0)
    assert abs(np.mean([m.force_n for m in got[-64:]])) < 0.01  # nothing touches the egg
    _press(world, 0.004)
    _run(world, clock, sampler, bus, 3.0)
    f_true = world.contact_force_n()
    assert f_true > 0.1
    measured = np.mean([m.force_n for m in got[-32:]])
    assert measured == pytest.approx(f_true, abs=0.01)
    rate = len([m for m in got if m.utime_sample > (clock.t - 1.0) * 1e6])
    assert 125 <= rate <= 140  # 128 SPS, the chip's oscillator 3 % fast


@pytest.mark.slow
def test_sampler_reads_the_contact_force_through_the_can_node() -> None:
    world = World("fresh", 22)
    world.step(0.01)
    clock = FakeClock(world.t)
    channel = f"sim_{uuid.uuid4().hex[:8]}"
    node_bus = can.Bus(interface="virtual", channel=channel)
    host_bus = can.Bus(interface="virtual", channel=channel)
    try:
        cell = make_loadcell(world)
        from sim_devices.devices.can_node import CanSensorNode

        node = CanSensorNode(node_bus, cell.volts, clock)
        bus = Bus("memq://", clock=clock)
        got = []
        bus.subscribe(channels.FORCE, got.append)
        cfg = SamplerConfig(
            source="can", sensitivity=cell.sensitivity_v_per_n, offset=cell.offset_v
        )
        sampler = Sampler(CanSource(host_bus, node_id=1, clock=clock), bus, cfg, clock)
        sampler.start()
        _press(world, 0.004)
        _run(world, clock, sampler, bus, 3.0, node=node)
        assert len(got) > 200
        measured = np.mean([m.force_n for m in got[-32:]])
        assert measured == pytest.approx(world.contact_force_n(), abs=0.01)
    finally:
        node_bus.shutdown()
        host_bus.shutdown()
