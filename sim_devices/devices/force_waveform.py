"""The deterministic test input of ``ards sampler --source sim`` and of the HIL tests.

A staircase of force levels on the absolute clock: level ``k = floor(t / step_s)`` is
``max_force_n * ((k * 37) % 101) / 100`` N, so neighbouring levels always differ and a test in
another process (CLOCK_MONOTONIC is shared between processes) can compute what the input was at
any sample's timestamp. The force goes through the load-cell model into the ADS1115 emulator.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from sim_devices.devices.ads1115 import FAULT_KINDS, Ads1115Emulator
from sim_devices.devices.loadcell import LoadCell

DEFAULT_STEP_S = 0.25
DEFAULT_MAX_FORCE_N = 1.0


def staircase_force_n(
    t: float, step_s: float = DEFAULT_STEP_S, max_force_n: float = DEFAULT_MAX_FORCE_N
) -> float:
    k = math.floor(t / step_s)
    return max_force_n * ((k * 37) % 101) / 100.0


def step_boundaries(t0: float, t1: float, step_s: float = DEFAULT_STEP_S) -> list[float]:
    """The level changes in [t0, t1]."""
    k0, k1 = math.ceil(t0 / step_s), math.floor(t1 / step_s)
    return [k * step_s for k in range(k0, k1 + 1)]


def build_sim_chip(
    clock: Callable[[], float],
    *,
    osc_error: float = 0.0,
    noise_v_rms: float = 0.0,
    sensitivity_v_per_n: float = 0.5,
    offset_v: float = 0.2,
    step_s: float = DEFAULT_STEP_S,
    max_force_n: float = DEFAULT_MAX_FORCE_N,
    wired_mux: str = "AIN0-AIN1",
    seed: int = 0,
    sleep: Callable[[float], None] | None = None,
) -> tuple[Ads1115Emulator, LoadCell]:
    """An emulated ADS1115 whose input is a load cell pressed by the staircase force."""
    cell = LoadCell(
        lambda t: staircase_force_n(t, step_s, max_force_n),
        sensitivity_v_per_n=sensitivity_v_per_n,
        offset_v=offset_v,
        noise_v_rms=noise_v_rms,
        seed=seed,
    )
    kwargs = {"sleep": sleep} if sleep is not None else {}
    chip = Ads1115Emulator(
        cell.volts, clock=clock, osc_error=osc_error, wired_mux=wired_mux, **kwargs
    )
    return chip, cell


def sampler_chip(
    clock: Callable[[], float],
    *,
    faults: Sequence[tuple[str, float, float | None]] = (),
    **kwargs: Any,
) -> Ads1115Emulator:
    """``ards sampler --source sim``'s chip (entry point ``ards.sampler.emulators: ads1115``):
    ``build_sim_chip(clock, **kwargs)`` with ``faults`` (kind, seconds after now, duration)
    scheduled on it."""
    chip, _cell = build_sim_chip(clock, **kwargs)
    t0 = clock()
    for kind, at, duration in faults:
        if kind not in FAULT_KINDS:
            raise ValueError(f"fault kind {kind!r}: one of {', '.join(FAULT_KINDS)}")
        chip.inject(kind, t0 + at, duration)
    return chip
