"""The shunt-calibration line through the sampler: the emulated load cell under a world's egg,
its ADS1115, the sampler on a simulated clock. With the resistor in, the sampler flags the
samples and takes the certified step off; the conversions around a switch are flagged and
repeat the last force; a gain error shows as a move of the reading at the switch."""

from __future__ import annotations

from typing import Any

import numpy as np
from ards import channels
from ards.lcm_bus import Bus
from ards.sampler import Ads1115Source, Sampler, SamplerConfig
from ards.sampler.shunt import SWITCHING_SAMPLES

from sim_devices.devices.force_chain import make_ads1115
from sim_devices.scenarios.faults import FaultSpec
from sim_devices.world import World

ForceSample = channels.message_class("force_sample_t")
Command = channels.message_class("sampler_command_t")


class ShuntRig:
    def __init__(self, gain: float | None = None, wired: bool = True) -> None:
        self.world = World("fresh", 3)
        if gain is not None:
            self.world.faults.add(FaultSpec("gain_error", 0.0, magnitude=gain))
        self.t = [self.world.t]
        clock = lambda: self.t[0]  # noqa: E731
        chip = make_ads1115(self.world, 0.0, clock=clock, sleep=lambda s: None)
        cell = chip.loadcell
        cfg = SamplerConfig(
            source="sim",
            sensitivity=cell.sensitivity_v_per_n,
            offset=cell.offset_v,
            shunt_n=cell.shunt_n,
        )
        source = Ads1115Source(chip, rdy=chip.rdy, clock=clock, sleep=lambda s: None, name="sim")
        self.bus = Bus("memq://", clock=clock)
        self.force: list[Any] = []
        self.status: list[Any] = []
        self.bus.subscribe(channels.FORCE, self.force.append)
        self.bus.subscribe(channels.SAMPLER_STATUS, self.status.append)
        line = cell.shunt_line() if wired else None
        self.sampler = Sampler(source, self.bus, cfg, clock=clock, source_id=7, shunt=line)
        self.cell = cell
        self.sampler.start()

    def run(self, seconds: float) -> list[Any]:
        n = len(self.force)
        t_end = self.t[0] + seconds
        while self.t[0] < t_end - 1e-9:
            t1 = min(self.t[0] + 0.01, t_end)
            self.world.run_until(t1)
            self.sampler.step_until(t1, self._set)
            self.t[0] = t1
            self.bus.drain()
        return self.force[n:]

    def _set(self, t: float) -> None:
        self.bus.drain()
        self.t[0] = t

    def shunt(self, on: bool) -> None:
        msg = Command()
        msg.command, msg.arg = Command.COMMAND_SHUNT, 1.0 if on else 0.0
        self.bus.publish(channels.SAMPLER_COMMAND, msg)
        self.bus.drain()


def _mean(samples: list[Any]) -> float:
    return float(np.mean([m.force_n for m in samples]))


def test_with_the_resistor_in_the_step_comes_off_and_the_samples_say_so() -> None:
    rig = ShuntRig()
    before = rig.run(0.5)
    assert rig.status[-1].shunt_n == rig.cell.shunt_n > 0
    rig.shunt(True)
    during = rig.run(0.3)
    flags = [m.status for m in during]
    assert all(f & ForceSample.STATUS_SWITCHING for f in flags[:SWITCHING_SAMPLES])
    assert all(f & ForceSample.STATUS_SHUNT for f in flags[SWITCHING_SAMPLES:])
    # The switching conversions repeat the last force: no spike for a reader that ignores flags.
    assert all(m.force_n == before[-1].force_n for m in during[:SWITCHING_SAMPLES])
    clean = during[SWITCHING_SAMPLES:]
    assert abs(_mean(clean) - _mean(before[-32:])) < 0.003  # the gain is right: no move
    volts_step = np.mean([m.volts for m in clean]) - np.mean([m.volts for m in before[-32:]])
    assert abs(volts_step - rig.cell.sensitivity_v_per_n * rig.cell.shunt_n) < 0.003
    rig.shunt(False)
    after = rig.run(0.2)
    assert not any(m.status & ForceSample.STATUS_SHUNT for m in after)


def test_a_half_gain_moves_the_reading_by_half_the_step() -> None:
    rig = ShuntRig(gain=0.5)
    before = rig.run(0.5)
    rig.shunt(True)
    during = rig.run(0.3)[SWITCHING_SAMPLES:]
    move = _mean(during) - _mean(before[-32:])
    assert abs(move - (0.5 - 1) * rig.cell.shunt_n) < 0.005


def test_tare_is_refused_with_the_resistor_in_and_no_line_is_refused() -> None:
    rig = ShuntRig()
    rig.run(0.6)
    rig.shunt(True)
    tare = Command()
    tare.command = Command.COMMAND_TARE
    rig.bus.publish(channels.SAMPLER_COMMAND, tare)
    rig.bus.drain()
    assert "tare refused" in rig.status[-1].message
    bare = ShuntRig(wired=False)
    bare.run(0.2)
    assert bare.status[-1].shunt_n == 0.0
    bare.shunt(True)
    assert "no shunt-calibration line" in bare.status[-1].message
    assert not any(m.status & ForceSample.STATUS_SHUNT for m in bare.run(0.1))
