"""The force chain under the simulated egg: load cell -> ADS1115 emulator or CAN sensor node.

The world gives the force on the load cell (``World.force_input_n``: contact force, cutting
ripple, knocks); the load cell turns it into volts (sim_devices.devices.loadcell), its output stage
applies the faults that act after the cell (``SensorOutput``: stuck, rail, drift, gain), and the
ADC turns that into registers (sim_devices.devices.ads1115) or the sensor node into CAN frames
(sim_devices.devices.can_node). The world's ``sensor_dropout`` faults become ADS1115 NAKs (every
transfer raises OSError EREMOTEIO) or a silent node, also when injected while a run is under way.

Load-cell defaults here (per egg seed): 0.5 V/N, 1 mV rms noise (2 mN), 5 uV/s thermal drift
(10 uN/s) plus a 20 uV/sqrt(s) random walk; the ADS1115's oscillator is off by U(-8 %, +8 %).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from ards import channels

from sim_devices.devices.ads1115 import FULL_SCALE_V, Ads1115Emulator
from sim_devices.devices.can_node import CanSensorNode
from sim_devices.devices.loadcell import DEFAULT_OFFSET_V, DEFAULT_SENSITIVITY_V_PER_N, LoadCell
from sim_devices.state import WorldView


class ForceChainWorld(WorldView, Protocol):
    """What the force chain reads of a world: the force on the load cell, its clock, and a
    hook for faults injected while a run is under way (``World`` is one)."""

    fault_listeners: list[Any]

    def force_input_n(self, t: float | None = None) -> float: ...

    def clock(self) -> float: ...


# The shunt-calibration resistor's step as its certificate states it (as if 0.5 N were added):
# larger than any press force, so a gain that is 5 % off moves the reading 25 mN (12 x the noise).
SHUNT_N = 0.5

LOADCELL_DEFAULTS: dict[str, float] = {
    "noise_v_rms": 0.001,
    "drift_v_per_s": 5e-6,
    "drift_walk_v_per_sqrt_s": 2e-5,
}


def make_loadcell(world: ForceChainWorld, **kwargs: Any) -> Any:
    opts: dict[str, Any] = dict(LOADCELL_DEFAULTS)
    opts.update(kwargs)
    opts.setdefault("seed", world.seed)
    return LoadCell(force_fn=world.force_input_n, **opts)


class SensorOutput:
    """The load cell's output as the ADC's input sees it, with the output stage's faults.

    The load cell is read at every call whether a fault holds the output or not, so its noise
    and drift go on as they would (and a run without faults reads exactly what it did before
    this stage existed)."""

    def __init__(self, world: ForceChainWorld, cell: Any) -> None:
        self.world = world
        self.loadcell = cell
        self.sensitivity_v_per_n = cell.sensitivity_v_per_n
        self.offset_v = cell.offset_v
        self._held: float | None = None  # the output a stuck_sensor fault froze
        self.shunt_n = SHUNT_N  # the certificate's force equivalent of the shunt resistor
        self.shunt_in = False

    def shunt_line(self) -> SimShuntLine:
        """The switch of this cell's shunt-calibration resistor (ards.sampler.shunt.ShuntLine)."""
        return SimShuntLine(self)

    def volts(self, t: float) -> float:
        v = float(self.loadcell.volts(t))
        if self.shunt_in:  # across a bridge arm: inside the cell, before the output stage
            v += self.sensitivity_v_per_n * self.shunt_n
        faults = self.world.faults
        if not faults.specs:
            return v
        zero = self.offset_v
        for spec in faults.active_specs("gain_error", t):
            v = zero + spec.magnitude * (v - zero)
        for spec in faults.active_specs("force_drift", t):
            v += self.sensitivity_v_per_n * spec.magnitude * (t - spec.start_s)
        for spec in faults.active_specs("force_rail", t):
            v = min(v, self.loadcell.ideal_volts(spec.magnitude))
        if faults.active("stuck_sensor", t):
            if self._held is None:
                self._held = v
            return self._held
        self._held = None
        return v


class SimShuntLine:
    """The sampler's GPIO output that switches the shunt resistor in, as the sim wires it."""

    def __init__(self, output: SensorOutput) -> None:
        self.output = output

    def set(self, on: bool) -> None:
        self.output.shunt_in = bool(on)


def make_force_output(world: ForceChainWorld, **loadcell_kwargs: Any) -> SensorOutput:
    """The load cell under ``world``'s egg and its output stage: what an ADC input reads."""
    return SensorOutput(world, make_loadcell(world, **loadcell_kwargs))


def default_osc_error(seed: int) -> float:
    """The emulated ADS1115's oscillator error for an egg seed (U(-8 %, +8 %))."""
    return float(np.random.default_rng([seed, 0xAD5]).uniform(-0.08, 0.08))


def make_ads1115(
    world: ForceChainWorld,
    osc_error: float | None = None,
    *,
    clock: Callable[[], float] | None = None,
    sleep: Callable[[float], None] | None = None,
    **loadcell_kwargs: Any,
) -> Any:
    """An ``Ads1115Emulator`` (SMBus-like) wired to the load cell under ``world``'s egg; the
    world's ``sensor_dropout`` faults, scheduled or injected later, make it NAK. ``clock``: the
    chip's time (default the world's); ``sleep``: how it waits (default real sleeping)."""
    output = make_force_output(world, **loadcell_kwargs)
    if osc_error is None:
        osc_error = default_osc_error(world.seed)
    extra: dict[str, Any] = {} if sleep is None else {"sleep": sleep}
    chip = Ads1115Emulator(output.volts, clock=clock or world.clock, osc_error=osc_error, **extra)
    chip.loadcell = output  # type: ignore[attr-defined]

    def on_fault(spec: Any) -> None:
        if spec.name == "sensor_dropout":
            chip.inject("nack", at=spec.start_s, duration=spec.duration_s)

    for spec in world.faults.specs:
        on_fault(spec)
    world.fault_listeners.append(on_fault)
    return chip


def make_can_node(world: ForceChainWorld, bus: Any, **kwargs: Any) -> Any:
    """The CAN sensor node (``sim_devices.devices.can_node.CanSensorNode``) under ``world``'s egg,
    sending on the python-can ``bus``; step it with ``node.step()`` after each world step. The
    world's ``sensor_dropout`` faults silence it."""
    output = make_force_output(world)
    # A real-time rig passes its wall clock: the node's conversions then keep their own pace
    # rather than the world's 10 ms physics steps (the load cell reads the force at that time).
    clock = kwargs.pop("clock", world.clock)
    node = CanSensorNode(bus, output.volts, clock=clock, **kwargs)
    node.loadcell = output

    def on_fault(spec: Any) -> None:
        if spec.name == "sensor_dropout":
            node.inject("silent", at=spec.start_s, duration=spec.duration_s)

    for spec in world.faults.specs:
        on_fault(spec)
    world.fault_listeners.append(on_fault)
    return node


class ForeignSampler:
    """The ``second_sampler`` fault: another rig's sampler publishing FORCE on this rig's
    channel at 128 SPS while the fault lasts, with its own identity and sequence, reading the
    fault's ``magnitude`` (0 N: a specimen that is "not pressed" while the drill presses)."""

    RATE_HZ = 128.0

    def __init__(self, world: ForceChainWorld, bus: Any) -> None:
        self.world = world
        self.bus = bus
        self._channel = channels.FORCE
        self._cls = channels.message_class("force_sample_t")
        self.source_id = int(np.random.default_rng([world.seed, 0xF0E]).integers(1, 2**62))
        self.seq = 0
        self._next = -math.inf
        self.published = 0

    def step(self, t: float) -> None:
        faults = self.world.faults
        if not faults.specs:
            return
        active = faults.active_specs("second_sampler", t)
        if not active:
            self._next = -math.inf
            return
        period = 1.0 / self.RATE_HZ
        if self._next == -math.inf:
            self._next = t
        while self._next <= t + 1e-9:
            self._publish(self._next, float(active[0].magnitude or 0.0))
            self._next += period

    def _publish(self, t_sample: float, force_n: float) -> None:
        msg = self._cls()
        msg.utime = int(self.world.t * 1e6)
        msg.utime_sample = int(t_sample * 1e6)
        self.seq += 1
        msg.seq = self.seq
        msg.volts = DEFAULT_OFFSET_V + DEFAULT_SENSITIVITY_V_PER_N * force_n
        msg.raw = int(msg.volts / FULL_SCALE_V[1] * 32768)  # at the sampler's +-4.096 V
        msg.force_n = force_n
        msg.status = 0
        msg.source_id = self.source_id
        self.bus.publish(self._channel, msg)
        self.published += 1
