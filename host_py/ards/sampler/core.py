"""The sampler core: readings from a source -> FORCE per sample, SAMPLER_STATUS at 1 Hz, and
SAMPLER_COMMAND obeyed. Runs stepped (``poll`` / ``step_until``, lockstep runtime with a
simulated clock) or in its own real-time loop (``run``); the logic is the same."""

from __future__ import annotations

import math
import os
import time
from array import array
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ards import channels, validate
from ards.lcm_bus import Bus
from ards.sampler.config import SamplerConfig
from ards.sampler.plausibility import StuckDetector
from ards.sampler.shunt import SWITCHING_SAMPLES, ShuntLine
from ards.sampler.source import Reading, Source

# The status bits (force_sample_t.STATUS_*), states (sampler_status_t.STATE_*) and commands
# (sampler_command_t.COMMAND_*) are read from the generated message classes of the channels.

RATE_WINDOW_S = 10.0


@dataclass
class StallMonitor:
    """When the real-time loop itself was not running on time (the OS or a hypervisor did not
    schedule it). Each pass of the loop is due at the time it asked to wake for (or, when the
    pass before overran it, when that event fell due); its stall is how long after that it
    finished, oversleeping and a slow pass together. With a source that knows when its next
    event is due (the emulated chip's conversion-ready edges), an event waits at most that long
    to be served, so a conversion can only be lost in a stall longer than the conversion period:
    ``max_s`` below the period means none was. Tests compare losses with ``budget``:
    conversions that the stalls could have cost (an upper bound; stalls may overlap)."""

    events: int = 0
    max_s: float = 0.0
    budget: int = 0  # sum over stalls of ceil(stall / period)

    def note(self, stall_s: float, rate_hz: float) -> None:
        period = 1.0 / rate_hz
        if stall_s > 0.5 * period:
            self.events += 1
            self.max_s = max(self.max_s, stall_s)
            self.budget += math.ceil(stall_s / period)


@dataclass
class SamplerCounters:
    samples_total: int = 0
    drops_total: int = 0
    commands: int = 0
    status_published: int = 0


class Sampler:
    def __init__(
        self,
        source: Source,
        bus: Bus,
        config: SamplerConfig | None = None,
        clock: Callable[[], float] = time.monotonic,
        source_id: int | None = None,
        shunt: ShuntLine | None = None,
    ) -> None:
        """``source_id``: this sampler's identity in every FORCE and SAMPLER_STATUS; a fresh
        random one per start of the process unless given (the lockstep runtime derives it from
        the seed, so a trial is reproducible). ``shunt``: the load cell's shunt-calibration
        switch (None: not wired; SAMPLER_STATUS then says ``shunt_n`` 0)."""
        self.source = source
        self.shunt = shunt
        self.shunt_in = False
        self._switching = 0  # samples still to flag STATUS_SWITCHING after a switch
        self._last_force_n = 0.0
        self.source_id = source_id if source_id is not None else _boot_identity()
        self.bus = bus
        self.config = config or SamplerConfig()
        self.clock = clock
        self.counters = SamplerCounters()
        self.stalls = StallMonitor()
        self._publish_delay_s = array("d")  # read -> FORCE handed to LCM, per sample
        self.tare_n = 0.0
        self.message = ""
        self._seq = -1
        self._running = False
        self._stopped_by_command = False
        self._window: deque[tuple[float, int]] = deque()  # (t_read, seq) for the rate
        # (t_read, untared force, raw code) over the tare window: the tare and the noise floor
        self._recent: deque[tuple[float, float, int]] = deque()
        self.stuck = StuckDetector()
        self._floor_pending = True  # the noise floor is measured once the first window is full
        self._next_status = clock()
        self._reported_health: tuple[Any, ...] | None = None  # _health_key() at the last status
        self._force_cls = channels.channel(channels.FORCE).msg_class
        self._status_cls = channels.channel(channels.SAMPLER_STATUS).msg_class
        self._command_cls = channels.channel(channels.SAMPLER_COMMAND).msg_class
        self.refusals = validate.Refusals("sampler")
        self._cmd_sub = bus.subscribe(channels.SAMPLER_COMMAND, self._on_command)

    # ---- lifecycle -------------------------------------------------------------------------

    def start(self) -> None:
        self._running = True
        self._stopped_by_command = False
        self.source.start()

    def stop(self) -> None:
        if self._running:
            self.source.stop()
        self._running = False

    def close(self) -> None:
        self.stop()
        if self.shunt_in:
            self._switch_shunt(False)
        self._stopped_by_command = True  # the last status says "stopped"
        self.publish_status()
        self.bus.unsubscribe(self._cmd_sub)
        self.source.close()

    # ---- stepping ----------------------------------------------------------------------------

    def poll(self) -> int:
        """Publish every reading the source has now, and the status when due. Returns the
        number of FORCE messages published. Never blocks; does not handle the LCM bus (the
        runtime does, which delivers SAMPLER_COMMAND to this sampler)."""
        published = 0
        if self._running:
            for reading in self.source.poll():
                self._publish(reading)
                published += 1
        if self.clock() >= self._next_status:
            self.publish_status()
        elif self._running and self._health_key() != self._reported_health:
            # A fault, or the recovery from one, goes out at once: a short one (a stuck value
            # for 0.4 s) could otherwise be overwritten before the next 1 Hz status.
            self.publish_status(scheduled=False)
        return published

    def next_due(self) -> float:
        """Clock time at which ``poll`` next has something to do."""
        t = self._next_status
        if self._running:
            t_src = self.source.next_event_time()
            if t_src is not None:
                t = min(t, t_src)
        return t

    def step_until(self, t_end: float, set_clock: Callable[[float], None]) -> int:
        """Lockstep: move the simulated clock (through ``set_clock``) from event to event up to
        ``t_end``, polling at each, so no conversion waits for a coarse runtime tick."""
        published = 0
        last = -math.inf
        while True:
            t = max(self.next_due(), self.clock())
            if t >= t_end:
                break
            if t <= last:  # no progress at this instant: move on a little
                t = min(last + 1e-4, t_end)
            set_clock(t)
            last = t
            published += self.poll()
        set_clock(max(t_end, self.clock()))
        return published + self.poll()

    # ---- real time ---------------------------------------------------------------------------

    def run(
        self,
        duration_s: float | None = None,
        should_stop: Callable[[], bool] = lambda: False,
        on_progress: Callable[[Sampler], None] | None = None,
    ) -> None:
        """The real-time loop: wait on the source, publish, handle commands, until
        ``should_stop()`` or ``duration_s`` (clock seconds) has passed."""
        t_start = self.clock()
        t_end = math.inf if duration_s is None else t_start + duration_s
        next_progress = t_start + 5.0
        t_due = self.clock()  # when this pass should run (see StallMonitor); the first one
        self.start()  # includes the start, which configures the device
        while not should_stop():
            now = self.clock()
            if now >= t_end:
                break
            self.poll()
            self.bus.drain()
            if on_progress is not None and now >= next_progress:
                on_progress(self)
                next_progress += 5.0
            t_poll_end = self.clock()
            self.stalls.note(t_poll_end - t_due, self.source.nominal_rate_hz)
            # Wake for the next conversion, the status, or a command (at most 20 ms late).
            wake = min(self.next_due(), t_end, t_poll_end + 0.02)
            if wake > t_poll_end:
                if self._running:
                    self.source.wait(wake - t_poll_end)
                else:
                    self.bus.handle(wake - t_poll_end)
                t_due = wake
            else:  # already due (it fell due during this pass): the next pass is late from then
                t_due = max(wake, now)
        self.stop()
        self._drain_after_stop()
        self.close()

    def _drain_after_stop(self, timeout_s: float = 0.5) -> None:
        """Real time: publish what was still in flight when the source was told to stop, until
        the device confirms the stop (a CAN node's ACK) or the timeout."""
        acknowledged = getattr(self.source, "stop_acknowledged", None)
        if acknowledged is None:
            return
        deadline = self.clock() + timeout_s
        while self.clock() < deadline:
            for reading in self.source.poll():
                self._publish(reading)
            if acknowledged():
                return
            self.source.wait(0.005)

    # ---- publishing -------------------------------------------------------------------------

    def _publish(self, r: Reading) -> None:
        self._seq += 1 + r.lost_before
        self.counters.drops_total += r.lost_before
        self.counters.samples_total += 1
        force_untared = (r.volts - self.config.offset) / self.config.sensitivity
        cls = self._force_cls
        status = cls.STATUS_OK
        if r.saturated:
            status |= cls.STATUS_SATURATED
        if r.degraded:
            status |= cls.STATUS_DEGRADED
        if r.lost_before:
            status |= cls.STATUS_GAP_BEFORE
        if self.stuck.observe(r.raw):
            status |= cls.STATUS_STUCK
        force_n = force_untared - self.tare_n
        if self._switching:
            # This conversion mixes both states of the resistor: it repeats the last force so a
            # reader that ignores the flag sees no spike, and says so.
            self._switching -= 1
            status |= cls.STATUS_SWITCHING
            force_n = self._last_force_n
        elif self.shunt_in:
            # The certified step comes off: with the gain right the force reads as without it.
            status |= cls.STATUS_SHUNT
            force_n -= self.config.shunt_n
        self._last_force_n = force_n
        msg = cls()
        msg.utime = int(self.clock() * 1e6)
        msg.utime_sample = int(r.t_read * 1e6)
        msg.seq = self._seq
        msg.raw = r.raw
        msg.volts = r.volts
        msg.force_n = force_n
        msg.status = status
        msg.source_id = self.source_id
        self.bus.publish(channels.FORCE, msg)
        self._publish_delay_s.append(self.clock() - r.t_read)
        self._window.append((r.t_read, self._seq))
        while self._window and self._window[0][0] < r.t_read - RATE_WINDOW_S:
            self._window.popleft()
        if not status & (cls.STATUS_SHUNT | cls.STATUS_SWITCHING):
            # A tare's window holds only readings without the shunt resistor's step.
            self._recent.append((r.t_read, force_untared, r.raw))
        window = max(self.config.tare_seconds, 0)
        if self._floor_pending and self._recent and r.t_read - self._recent[0][0] >= window * 0.99:
            self._floor_pending = not self._measure_noise_floor()
        while self._recent and self._recent[0][0] < r.t_read - window:
            self._recent.popleft()

    def _measure_noise_floor(self) -> bool:
        """The stuck check's noise floor from the tare window; False when it is too short."""
        return self.stuck.calibrate([c for _, _, c in self._recent]) is not None

    def rate_measured_hz(self) -> float:
        """Conversions per second (lost ones included) over the last RATE_WINDOW_S."""
        if len(self._window) < 2:
            return 0.0
        (t0, s0), (t1, s1) = self._window[0], self._window[-1]
        return (s1 - s0) / (t1 - t0) if t1 > t0 else 0.0

    def _stuck_now(self) -> bool:
        floor = self.stuck.floor
        return floor is not None and floor.run_codes > 0 and self.stuck.run >= floor.run_codes

    def _health_key(self) -> tuple[Any, ...]:
        """What a status reports that changes with a fault: the source's health, a stuck run."""
        return (*self.source.health(), self._stuck_now())

    def state(self) -> tuple[int, str]:
        states = self._status_cls
        if not self._running:
            stopped = self._stopped_by_command
            return (states.STATE_STOPPED if stopped else states.STATE_IDLE), self.message
        state, why = self.source.health()
        floor = self.stuck.floor
        if floor is not None and self._stuck_now():
            return states.STATE_DEGRADED, (
                f"reading stuck: {self.stuck.run} identical codes in a row "
                f"(noise floor {floor.codes_rms:.1f} codes rms allows {floor.run_codes - 1})"
            )
        if self.message and state == states.STATE_RUNNING:
            return state, self.message
        return state, why

    def publish_status(self, scheduled: bool = True) -> None:
        """SAMPLER_STATUS now; ``scheduled``: this is the 1 Hz one (the next is due a period
        later), else an extra one for a change of health."""
        now = self.clock()
        state, why = self.state()
        self._reported_health = self._health_key() if self._running else None
        msg = self._status_cls()
        msg.utime = int(now * 1e6)
        msg.source = self.source.name
        msg.rate_nominal_hz = float(self.source.nominal_rate_hz)
        msg.rate_measured_hz = float(self.rate_measured_hz())
        msg.samples_total = self.counters.samples_total
        msg.drops_total = self.counters.drops_total
        msg.errors_total = self.source.errors
        msg.tare_n = float(self.tare_n)
        msg.state = state
        msg.message = why
        msg.source_id = self.source_id
        floor = self.stuck.floor
        msg.noise_codes_rms = floor.codes_rms if floor is not None else 0.0
        msg.stuck_run_codes = floor.run_codes if floor is not None else 0
        msg.shunt_n = float(self.config.shunt_n) if self.shunt is not None else 0.0
        if why == self.message:
            self.message = ""  # a command's answer is reported once
        auth = self._auth_status()
        if auth:
            msg.message = f"{why}; {auth}" if why else auth
        self.bus.publish(channels.SAMPLER_STATUS, msg)
        self.counters.status_published += 1
        if scheduled:
            period = self.config.status_period_s
            self._next_status = max(self._next_status + period, now + period * 0.5)

    def _auth_status(self) -> str:
        """What SAMPLER_STATUS says of authentication: refused SAMPLER_COMMANDs (forged, replayed,
        untagged) while there are any, and the insecure mode in every status while it is on."""
        bus = self.bus
        if not bus.auth.secure:
            return bus.auth.note()
        if not bus.stats.refused:
            return ""
        return f"auth: {bus.stats.refused_total()} refused ({bus.refusal_report()})"

    # ---- commands ------------------------------------------------------------------------------

    def _on_command(self, msg: Any) -> None:
        self.counters.commands += 1
        self.message = ""
        commands = self._command_cls
        reason = validate.sampler_command(msg)
        if self.refusals.refused(channels.SAMPLER_COMMAND, reason):
            self.message = f"command refused: {reason}"
        elif msg.command == commands.COMMAND_TARE:
            if self.shunt_in:
                self.message = "tare refused: the shunt-calibration resistor is in"
            elif not self._recent:
                self.message = "tare refused: no samples in the tare window"
            else:
                self.tare_n = sum(f for _, f, _ in self._recent) / len(self._recent)
                self._measure_noise_floor()
                self.message = f"tared at {self.tare_n:.4f} N over {len(self._recent)} samples"
        elif msg.command == commands.COMMAND_START:
            if not self._running:
                self.start()
        elif msg.command == commands.COMMAND_STOP:
            self.stop()
            self._stopped_by_command = True
        elif msg.command == commands.COMMAND_SET_RATE:
            try:
                self.source.set_rate(float(msg.arg))
            except ValueError as exc:
                self.message = f"set_rate {msg.arg:g} refused: {exc}"
            else:
                self._window.clear()
                self.message = f"rate set to {msg.arg:g} /s"
        elif msg.command == commands.COMMAND_SHUNT:
            self._switch_shunt(bool(msg.arg))
        self.publish_status()

    def _switch_shunt(self, on: bool) -> None:
        if self.shunt is None:
            self.message = "shunt refused: no shunt-calibration line is wired"
            return
        if on != self.shunt_in:
            self.shunt.set(on)
            self.shunt_in = on
            self._switching = SWITCHING_SAMPLES
        self.message = f"shunt {'in' if on else 'out'}"

    def summary(self) -> dict[str, Any]:
        state, why = self.state()
        return {
            "source": self.source.name,
            "samples_total": self.counters.samples_total,
            "drops_total": self.counters.drops_total,
            "errors_total": self.source.errors,
            "last_seq": self._seq,
            "rate_nominal_hz": self.source.nominal_rate_hz,
            "rate_measured_hz": self.rate_measured_hz(),
            "tare_n": self.tare_n,
            "state": state,
            "message": why,
            "commands_refused": sum(self.refusals.counts.values()),
            "handler_errors": sum(self.bus.stats.handler_errors.values()),
            "loop_stalls": self.stalls.events,
            "loop_stall_max_ms": self.stalls.max_s * 1e3,
            "loop_stall_budget": self.stalls.budget,
            "publish_delay_p50_ms": _percentile(self._publish_delay_s, 50) * 1e3,
            "publish_delay_p99_ms": _percentile(self._publish_delay_s, 99) * 1e3,
            "auth": self.bus.auth_summary(),
        }


def _boot_identity() -> int:
    """A random positive 63-bit identity: another sampler, or this one restarted, differs."""
    return int.from_bytes(os.urandom(8), "big") >> 1


def _percentile(values: array[float], q: float) -> float:
    if not values:
        return 0.0
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q / 100 * len(ordered)))]
