"""Faults by name, injected at the device boundary so the rig sees what broken hardware shows.

Force chain (the load cell's output stage, so the ADS1115 and the CAN node both see them):

* ``sensor_dropout`` (0.5 s): the ADS1115 NAKs every transfer (OSError EREMOTEIO) and the CAN
  node sends nothing;
* ``stuck_sensor`` (2 s): the output voltage freezes at its value when the fault starts, noise
  and all (a frozen I2C bus that still answers, a stuck ADC): the same code over and over;
* ``force_rail`` (until the end, 0.25 N): the amplifier's output is clipped at the level of
  ``magnitude`` N, below the ADC's full scale (an amplifier rail): normal below it, flat above;
* ``force_drift`` (until the end, -0.05 N/s): the zero drifts by ``magnitude`` N/s from the onset
  (negative: the reading falls below the true force, the direction that hides a press);
* ``gain_error`` (until the end, 0.5): the output's gain about its zero is ``magnitude`` times
  the calibrated one (0.5: the reading is half the true force);
* ``force_spike`` (15 ms, 1.5 N): ``magnitude`` N added to the measured force (a knock, a cable
  tug);
* ``second_sampler`` (until the end, 0 N): another sampler publishes FORCE on the same channel
  (another rig on the network) at 128 SPS, reading ``magnitude`` N, with its own identity.

Cameras and arm:

* ``camera_freeze`` (1 s): both camera sources keep returning their last frame (same seq, utime);
* ``stereo_repeat`` (1 s): the stereo camera repeats its last images under new sequence numbers
  and times (a capture driver that re-sends its buffer);
* ``arm_fault`` (latched): the arm reports FAULT_DRIVE, brakes, drops the spindle and ignores
  commands;
* ``arm_state_frozen`` (1 s): ARM_STATE repeats the last state before the onset (new utime,
  nothing else changes) while the arm goes on obeying its commands (a frozen encoder read-out).

A duration of None means the fault lasts until the end of the run.
"""

from __future__ import annotations

from dataclasses import dataclass

DEFAULT_DURATION_S: dict[str, float | None] = {
    "sensor_dropout": 0.5,
    "stuck_sensor": 2.0,
    "force_rail": None,
    "force_drift": None,
    "gain_error": None,
    "force_spike": 0.015,
    "second_sampler": None,
    "camera_freeze": 1.0,
    "stereo_repeat": 1.0,
    "arm_fault": None,
    "arm_state_frozen": 1.0,
}
DEFAULT_MAGNITUDE: dict[str, float] = {
    "force_rail": 0.25,  # N
    "force_drift": -0.05,  # N/s
    "gain_error": 0.5,  # times the calibrated gain
    "force_spike": 1.5,  # N
    "second_sampler": 0.0,  # N
}
FAULT_NAMES = tuple(DEFAULT_DURATION_S)

_UNSET = -1.0


@dataclass(frozen=True)
class FaultSpec:
    name: str
    start_s: float | None = None  # None: when injected
    duration_s: float | None = _UNSET  # _UNSET: the fault's default; None: until the end
    magnitude: float | None = None

    def __post_init__(self) -> None:
        if self.name not in FAULT_NAMES:
            raise ValueError(f"unknown fault {self.name!r}; known: {', '.join(FAULT_NAMES)}")
        if self.duration_s == _UNSET:
            object.__setattr__(self, "duration_s", DEFAULT_DURATION_S[self.name])
        if self.duration_s is not None and self.duration_s < 0:
            raise ValueError(f"fault {self.name}: duration_s = {self.duration_s} must be >= 0")
        if self.magnitude is None and self.name in DEFAULT_MAGNITUDE:
            object.__setattr__(self, "magnitude", DEFAULT_MAGNITUDE[self.name])

    @property
    def end_s(self) -> float | None:
        """When the fault ends (None: never, or not started)."""
        if self.start_s is None or self.duration_s is None:
            return None
        return self.start_s + self.duration_s

    def active(self, t: float) -> bool:
        if self.start_s is None or t < self.start_s:
            return False
        return self.duration_s is None or t < self.start_s + self.duration_s


class FaultSchedule:
    def __init__(self, specs: list[FaultSpec] | None = None) -> None:
        self.specs: list[FaultSpec] = list(specs or [])

    def add(self, spec: FaultSpec) -> None:
        self.specs.append(spec)

    def active(self, name: str, t: float) -> bool:
        return any(s.name == name and s.active(t) for s in self.specs)

    def active_specs(self, name: str, t: float) -> list[FaultSpec]:
        return [s for s in self.specs if s.name == name and s.active(t)]


def parse_fault(text: str) -> FaultSpec:
    """``name@start[+duration][:magnitude]``, e.g. ``force_spike@12.5+0.02:2.0`` (CLI syntax)."""
    name, _, rest = text.partition("@")
    if not rest:
        return FaultSpec(name.strip())
    mag = None
    if ":" in rest:
        rest, m = rest.split(":", 1)
        mag = float(m)
    if "+" in rest:
        start, dur = rest.split("+", 1)
        return FaultSpec(name.strip(), float(start), float(dur), mag)
    return FaultSpec(name.strip(), float(rest), magnitude=mag)
