"""Load-cell model: contact force (N) -> voltage at the ADC input (V), with noise and drift.

Usage by the simulated world::

    cell = LoadCell(seed=3)                 # defaults: 0.5 V/N, 0.2 V at zero force
    adc = Ads1115Emulator(cell.volts, clock=world.clock)
    ...
    cell.force_n = world.contact_force_n()  # each physics step (or pass force_fn=...)

``volts(t) = offset_v + sensitivity_v_per_n * force + drift(t) + noise``, where the drift is a
linear thermal term plus a random walk, and the noise is white Gaussian per reading. Everything
random comes from one ``numpy`` generator seeded by ``seed``, so a run is reproducible for the
same sequence of calls. Positive force = pressing on the specimen (compressing the cell).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

DEFAULT_SENSITIVITY_V_PER_N = 0.5
DEFAULT_OFFSET_V = 0.2


class LoadCell:
    def __init__(
        self,
        force_fn: Callable[[float], float] | None = None,
        *,
        sensitivity_v_per_n: float = DEFAULT_SENSITIVITY_V_PER_N,
        offset_v: float = DEFAULT_OFFSET_V,
        noise_v_rms: float = 0.0,
        drift_v_per_s: float = 0.0,
        drift_walk_v_per_sqrt_s: float = 0.0,
        seed: int = 0,
    ) -> None:
        """``force_fn(t)`` gives the force at time t; without it, set ``force_n`` directly."""
        if sensitivity_v_per_n == 0:
            raise ValueError("sensitivity_v_per_n must not be 0")
        if noise_v_rms < 0 or drift_walk_v_per_sqrt_s < 0:
            raise ValueError("noise and random-walk amplitudes must be >= 0")
        self.force_fn = force_fn
        self.force_n = 0.0
        self.sensitivity_v_per_n = sensitivity_v_per_n
        self.offset_v = offset_v
        self.noise_v_rms = noise_v_rms
        self.drift_v_per_s = drift_v_per_s
        self.drift_walk_v_per_sqrt_s = drift_walk_v_per_sqrt_s
        self._rng = np.random.default_rng(seed)
        self._t0: float | None = None
        self._walk_t: float | None = None
        self._walk_v = 0.0

    def force_at(self, t: float) -> float:
        return self.force_fn(t) if self.force_fn is not None else self.force_n

    def ideal_volts(self, force_n: float) -> float:
        """The noise- and drift-free output for a force."""
        return self.offset_v + self.sensitivity_v_per_n * force_n

    def drift_v(self, t: float) -> float:
        """Drift at time t (advances the random walk; call with non-decreasing t)."""
        if self._t0 is None:
            self._t0 = self._walk_t = t
        assert self._walk_t is not None
        if self.drift_walk_v_per_sqrt_s > 0 and t > self._walk_t:
            step = self.drift_walk_v_per_sqrt_s * math.sqrt(t - self._walk_t)
            self._walk_v += float(self._rng.normal(0.0, step))
        self._walk_t = max(self._walk_t, t)
        return self.drift_v_per_s * (t - self._t0) + self._walk_v

    def volts(self, t: float) -> float:
        """The ADC input voltage at time t: pass this method as an emulator's ``input_volts``."""
        v = self.ideal_volts(self.force_at(t)) + self.drift_v(t)
        if self.noise_v_rms > 0:
            v += float(self._rng.normal(0.0, self.noise_v_rms))
        return v
