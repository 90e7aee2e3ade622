"""What every sampler source gives the sampler core: readings and its health."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from ards_msgs.sampler_status_t import sampler_status_t as SamplerStatus

# The sampler's states are SamplerStatus.STATE_* (generated from lcm_types/sampler_status_t.lcm).

# How long a source stays "degraded" after its last error, and marks its samples so.
RECOVERY_HOLD_S = 1.0


@dataclass(frozen=True)
class Reading:
    """One conversion as the sampler read it."""

    raw: int  # ADC counts
    volts: float  # input voltage, V
    t_read: float  # clock time when it was read, s
    lost_before: int = 0  # conversions known (or estimated) lost just before this one
    saturated: bool = False
    degraded: bool = False  # read while the source is recovering or suspect (e.g. stuck)


class Source(Protocol):
    name: str
    nominal_rate_hz: float
    errors: int  # device errors so far (NACKs, timeouts, undecodable frames, ...)

    def start(self) -> None: ...

    def stop(self) -> None: ...

    def poll(self) -> list[Reading]:
        """Read whatever conversions are due now; never blocks or sleeps."""
        ...

    def next_event_time(self) -> float | None:
        """Clock time of the next thing to do (a conversion due, a retry, a watchdog)."""
        ...

    def wait(self, timeout_s: float) -> None:
        """Real-time loop only: block until something may be due, at most ``timeout_s``."""
        ...

    def set_rate(self, rate_hz: float) -> None:
        """Change the sample rate; ValueError if the device cannot do it."""
        ...

    def health(self) -> tuple[int, str]:
        """(STATE_RUNNING / STATE_DEGRADED / STATE_FAULT, a one-line reason or "")."""
        ...

    def close(self) -> None: ...


class HealthTracker:
    """Degraded for RECOVERY_HOLD_S after any error, fault while the device gives nothing."""

    def __init__(self) -> None:
        self.last_error_t = -1e18
        self.message = ""
        self.fault = False

    def error(self, now: float, message: str) -> None:
        self.last_error_t = now
        self.message = message

    def recovering(self, now: float) -> bool:
        return now - self.last_error_t < RECOVERY_HOLD_S

    def state(self, now: float) -> tuple[int, str]:
        if self.fault:
            return SamplerStatus.STATE_FAULT, self.message
        if self.recovering(now):
            return SamplerStatus.STATE_DEGRADED, self.message
        return SamplerStatus.STATE_RUNNING, ""
