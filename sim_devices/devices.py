"""The force chain under the simulated egg: load cell -> ADS1115 emulator or CAN sensor node.

The world gives the force on the load cell (``World.force_input_n``: contact force, cutting
ripple, stuck/spike faults); the force-chain engineer's models turn it into volts and registers
(sim_devices.loadcell, sim_devices.ads1115) or CAN frames (sim_devices.can_node). The world's
``sensor_dropout`` faults become ADS1115 NAKs (every transfer raises OSError EREMOTEIO).

Load-cell defaults here (per egg seed): 0.5 V/N, 1 mV rms noise (2 mN), 5 uV/s thermal drift
(10 uN/s) plus a 20 uV/sqrt(s) random walk; the ADS1115's oscillator is off by U(-8 %, +8 %).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from sim_devices.world import World

LOADCELL_DEFAULTS: dict[str, float] = {
    "noise_v_rms": 0.001,
    "drift_v_per_s": 5e-6,
    "drift_walk_v_per_sqrt_s": 2e-5,
}


def make_loadcell(world: World, **kwargs: Any) -> Any:
    from sim_devices.loadcell import LoadCell

    opts: dict[str, Any] = dict(LOADCELL_DEFAULTS)
    opts.update(kwargs)
    opts.setdefault("seed", world.seed)
    return LoadCell(force_fn=world.force_input_n, **opts)


def make_ads1115(world: World, osc_error: float | None = None, **loadcell_kwargs: Any) -> Any:
    """An ``Ads1115Emulator`` (SMBus-like) wired to the load cell under ``world``'s egg."""
    from sim_devices.ads1115 import Ads1115Emulator

    cell = make_loadcell(world, **loadcell_kwargs)
    if osc_error is None:
        osc_error = float(np.random.default_rng([world.seed, 0xAD5]).uniform(-0.08, 0.08))
    chip = Ads1115Emulator(cell.volts, clock=world.clock, osc_error=osc_error)
    chip.loadcell = cell  # type: ignore[attr-defined]

    def on_fault(spec: Any) -> None:
        if spec.name == "sensor_dropout":
            chip.inject("nack", at=spec.start_s, duration=spec.duration_s)

    for spec in world.faults.specs:
        on_fault(spec)
    world.fault_listeners.append(on_fault)
    return chip


def make_can_node(world: World, bus: Any, **kwargs: Any) -> Any:
    """The CAN sensor node (``sim_devices.can_node.CanSensorNode``) under ``world``'s egg, sending
    on the python-can ``bus``; step it with ``node.step()`` after each world step. The world's
    ``sensor_dropout`` faults silence it."""
    from sim_devices.can_node import CanSensorNode

    cell = make_loadcell(world)
    # A real-time rig passes its wall clock: the node's conversions then keep their own pace
    # rather than the world's 10 ms physics steps (the load cell reads the force at that time).
    clock = kwargs.pop("clock", world.clock)
    node = CanSensorNode(bus, cell.volts, clock=clock, **kwargs)
    node.loadcell = cell

    def on_fault(spec: Any) -> None:
        if spec.name == "sensor_dropout":
            node.inject("silent", at=spec.start_s, duration=spec.duration_s)

    for spec in world.faults.specs:
        on_fault(spec)
    world.fault_listeners.append(on_fault)
    return node
