"""Whether a run of identical ADC codes is still believable: the sampler's stuck check.

A real load-cell chain has noise: the ADS1115 behind the project's amplifier sees about 8 codes
rms, so two consecutive codes are equal about 4 % of the time and nine in a row essentially
never. A frozen reading (an I2C bus that still answers with the last value, an amplifier held at
a rail below the ADC's full scale, a loose connector on a quiet input) gives the same code over
and over. The check measures the noise floor at tare (and once at start): the share of
consecutive equal codes in the tare window gives ``p``, and the run that flags a reading as
stuck is the shortest whose chance under that noise, ``p ** (run - 1)`` per sample, is below
``false_alarm_per_sample`` (1e-10: one false alarm in 2.5 years of 128 SPS, one in 40 000
2000-s trials), 8 codes (62 ms) at the load cell's noise.

Where the noise floor is too low for that run to fit the detection bound (a well filtered
input), the check still runs with its longer run and ``meets_bound`` says it misses it; the
supervisor's other checks (force against the tip's travel) are then what bounds a held value.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

# Below this many codes in the window, the noise floor is not measured (the check stays off).
MIN_CALIBRATION_CODES = 16


@dataclass(frozen=True)
class NoiseFloor:
    codes_rms: float  # standard deviation of the codes in the window
    p_equal: float  # share of consecutive codes that were equal (add-one smoothed)
    run_codes: int  # identical codes in a row that flag STUCK; 0 = check off

    def detect_s(self, rate_hz: float) -> float:
        """How long after a reading freezes it is flagged (the run's length in time)."""
        return self.run_codes / rate_hz if self.run_codes else math.inf


def measure_noise_floor(
    codes: Sequence[int], false_alarm_per_sample: float = 1e-10, max_run: int = 128
) -> NoiseFloor | None:
    """The noise floor of a window of codes (None when the window is too short). A run longer
    than ``max_run`` codes (a second at 128 SPS) would not be a useful check and would flag a
    quiet input's long plateaus: the check is then off (``run_codes`` 0)."""
    n = len(codes)
    if n < MIN_CALIBRATION_CODES:
        return None
    mean = sum(codes) / n
    rms = math.sqrt(sum((c - mean) ** 2 for c in codes) / n)
    equal = sum(1 for a, b in itertools.pairwise(codes) if a == b)
    # Add-one smoothing: a window without a single repeat does not make repeats impossible.
    p = (equal + 1) / (n - 1 + 2)
    if p >= 1.0:
        return NoiseFloor(rms, p, 0)
    run = 1 + math.ceil(math.log(false_alarm_per_sample) / math.log(p))
    return NoiseFloor(rms, p, run if run <= max_run else 0)


class StuckDetector:
    """Counts identical codes in a row and says when the run is implausible for the noise."""

    def __init__(self) -> None:
        self.floor: NoiseFloor | None = None
        self._last: int | None = None
        self._run = 0

    def calibrate(self, codes: Sequence[int]) -> NoiseFloor | None:
        floor = measure_noise_floor(codes)
        if floor is not None:
            self.floor = floor
        return floor

    def observe(self, code: int) -> bool:
        """Feed one code; True while the current run of identical codes is implausible."""
        if code == self._last:
            self._run += 1
        else:
            self._last, self._run = code, 1
        run = self.floor.run_codes if self.floor is not None else 0
        return run > 0 and self._run >= run

    @property
    def run(self) -> int:
        return self._run
