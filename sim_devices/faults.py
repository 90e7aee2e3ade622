"""Faults by name, injected at the device boundary so the rig sees what broken hardware shows.

* ``sensor_dropout`` (0.5 s): the ADS1115 NAKs every transfer (OSError EREMOTEIO) and the CAN
  node sends nothing;
* ``stuck_sensor`` (2 s): the load cell's output freezes at its value when the fault starts;
* ``force_spike`` (15 ms, 1.5 N): ``magnitude`` N added to the measured force (a knock, a cable
  tug);
* ``camera_freeze`` (1 s): both camera sources keep returning their last frame (same seq, utime);
* ``arm_fault`` (latched): the arm reports FAULT_DRIVE, brakes, drops the spindle and ignores
  commands.

A duration of None means the fault lasts until the end of the run.
"""

from __future__ import annotations

from dataclasses import dataclass

FAULT_NAMES = ("sensor_dropout", "stuck_sensor", "force_spike", "camera_freeze", "arm_fault")
DEFAULT_DURATION_S: dict[str, float | None] = {
    "sensor_dropout": 0.5,
    "stuck_sensor": 2.0,
    "force_spike": 0.015,
    "camera_freeze": 1.0,
    "arm_fault": None,
}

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
