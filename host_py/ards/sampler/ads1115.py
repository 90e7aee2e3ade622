"""The ADS1115 source: the chip on I2C, by the datasheet (SBAS444), through an SMBus object.

Two ways to take every conversion exactly once:

* ``ready="rdy"`` (the default): continuous mode, with ALERT/RDY programmed as conversion-ready
  (Hi_thresh MSB 1, Lo_thresh MSB 0, COMP_QUE 00) and wired to a GPIO line. The chip then
  pulses the pin once per conversion, whatever its oscillator's error, and each edge is answered
  with exactly one read of the conversion register. Edges that arrive faster than they are
  served (the loop was late) merge into one read and are counted as lost, never read twice.
* ``ready="poll"``: single-shot mode: write OS=1, poll the config register until OS reads 1,
  read the result, start the next. One read per conversion by construction, but the rate is
  the chip's conversion time plus the I2C and polling overhead, so below nominal.

Faults: an I2C error (OSError) is counted, the conversions that pass meanwhile are counted as
lost (the edges keep coming), and the chip is reconfigured with a backoff. No edge for several
periods means the chip stopped: a reset chip (config lost) is reconfigured, a hung one gets a
general call reset first. A conversion value unchanged for ``stuck_seconds`` is reported as a
suspected stuck chip (samples marked degraded, one reset tried). Nothing here sleeps except
``wait()``, which only the real-time loop calls.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from ards_msgs.sampler_status_t import sampler_status_t as SamplerStatus

from ards.sampler.config import ADS1115_GAINS, ADS1115_INPUTS, ADS1115_RATES
from ards.sampler.gpio import RdyLine
from ards.sampler.source import HealthTracker, Reading

REG_CONVERSION = 0x00
REG_CONFIG = 0x01
REG_LO_THRESH = 0x02
REG_HI_THRESH = 0x03
GENERAL_CALL_ADDRESS = 0x00
GENERAL_CALL_RESET = 0x06
OS_BIT = 0x8000
MODE_SINGLE = 0x0100

RDY_LO_THRESH = 0x0000  # MSB 0 ...
RDY_HI_THRESH = 0x8000  # ... and Hi MSB 1: ALERT/RDY is conversion-ready
FAULT_AFTER_S = 1.0  # no conversion for this long while running: state FAULT


def config_word(mux: str, gain: float, rate: float, *, single_shot: bool, start: bool) -> int:
    """The config register: OS | MUX | PGA | MODE | DR | COMP_MODE=0 COMP_POL=0 (active low)
    COMP_LAT=0 | COMP_QUE=00 (ALERT/RDY after each conversion)."""
    word = ADS1115_INPUTS.index(mux) << 12
    word |= ADS1115_GAINS.index(gain) << 9
    word |= ADS1115_RATES.index(int(rate)) << 5
    if single_shot:
        word |= MODE_SINGLE
    if start:
        word |= OS_BIT
    return word


class DeviceError(RuntimeError):
    """The chip answered, but not as configured."""


class Ads1115Source:
    def __init__(
        self,
        bus: Any,
        *,
        address: int = 0x48,
        input: str = "AIN0-AIN1",
        gain: float = 4.096,
        rate: float = 128,
        ready: str = "rdy",
        rdy: RdyLine | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        stuck_seconds: float = 2.0,
        name: str = "ads1115",
    ) -> None:
        """``bus``: an ``smbus2.SMBus`` (or anything with its block calls); ``rdy``: the
        ALERT/RDY line, required for ``ready="rdy"``."""
        if ready not in ("rdy", "poll"):
            raise ValueError(f"ready = {ready!r}: 'rdy' or 'poll'")
        if ready == "rdy" and rdy is None:
            raise ValueError("ready='rdy' needs the ALERT/RDY line (rdy=...)")
        if int(rate) not in ADS1115_RATES or rate != int(rate):
            raise ValueError(f"rate {rate}: the ADS1115 converts at {ADS1115_RATES} samples/s")
        self.bus = bus
        self.address = address
        self.input = input
        self.gain = gain
        self.nominal_rate_hz = float(rate)
        self.ready = ready
        self.rdy = rdy
        self.clock = clock
        self.sleep = sleep
        self.stuck_seconds = stuck_seconds
        self.name = name
        self.errors = 0
        self.resets = 0  # reconfigurations after a fault
        self._health = HealthTracker()
        self._running = False
        self._configured = False
        self._retry_at = 0.0
        self._backoff = 0.01
        self._t_cfg = -math.inf  # edges before the last config write belong to an old run
        self._lost_pending = 0
        self._last_edge: float | None = None
        self._last_good: float | None = None
        self._outage_from: float | None = None  # last edge before the chip stopped converting
        self._watchdog_at = math.inf
        self._edge_period = 1.0 / self.nominal_rate_hz  # measured from edge timestamps
        self._last_raw: int | None = None
        self._same_count = 0
        self._stuck_reported = False
        self._ss_started: float | None = None  # poll mode: when the conversion was started
        self._ss_check_at = math.inf
        self._hw_lost_seen = 0

    # ---- configuration ------------------------------------------------------------------

    @property
    def lsb_volts(self) -> float:
        return self.gain / 32768.0

    @property
    def period(self) -> float:
        return 1.0 / self.nominal_rate_hz

    def _write_reg(self, reg: int, value: int) -> None:
        self.bus.write_i2c_block_data(self.address, reg, [(value >> 8) & 0xFF, value & 0xFF])

    def _read_reg(self, reg: int) -> int:
        hi: int
        lo: int
        hi, lo = self.bus.read_i2c_block_data(self.address, reg, 2)[:2]
        return (hi << 8) | lo

    def _expected_config(self) -> int:
        return config_word(
            self.input, self.gain, self.nominal_rate_hz, single_shot=self.ready == "poll",
            start=False,
        )  # fmt: skip

    def _configure(self) -> None:
        """Program thresholds and config, and check them by reading back."""
        if self.ready == "rdy":
            self._write_reg(REG_LO_THRESH, RDY_LO_THRESH)
            self._write_reg(REG_HI_THRESH, RDY_HI_THRESH)
        self._write_reg(REG_CONFIG, self._expected_config())
        self._t_cfg = self.clock()
        got = self._read_reg(REG_CONFIG) & ~OS_BIT
        if got != self._expected_config():
            raise DeviceError(f"config reads 0x{got:04X}, wrote 0x{self._expected_config():04X}")
        if self.ready == "rdy":
            lo, hi = self._read_reg(REG_LO_THRESH), self._read_reg(REG_HI_THRESH)
            if (lo, hi) != (RDY_LO_THRESH, RDY_HI_THRESH):
                raise DeviceError(f"thresholds read 0x{lo:04X}/0x{hi:04X}")
        self._configured = True
        self._backoff = 0.01
        self._watchdog_at = self._t_cfg + self._watchdog_s()
        self._ss_started = None
        self._ss_check_at = self._t_cfg

    def _watchdog_s(self) -> float:
        return max(4.0 * self.period / 0.9, 0.05)

    def _fail(self, now: float, what: str, exc: BaseException) -> None:
        self.errors += 1
        self._configured = False
        self._retry_at = now + self._backoff
        self._backoff = min(self._backoff * 2, 0.2)
        self._health.error(now, f"{what}: {exc}")

    def _try_configure(self, now: float, *, reset_first: bool = False) -> bool:
        try:
            if reset_first:
                # One byte to address 0x00, as a block transfer: write_byte is no block call,
                # and a zero-length block write is refused by the kernel. (smbus2 is imported
                # here, not with the module, so that `ards doctor` runs without it.)
                from smbus2 import i2c_msg

                self.bus.i2c_rdwr(i2c_msg.write(GENERAL_CALL_ADDRESS, [GENERAL_CALL_RESET]))
            self._configure()
        except (OSError, DeviceError) as exc:
            self._fail(now, "configure", exc)
            return False
        return True

    # ---- Source interface -----------------------------------------------------------------

    def start(self) -> None:
        now = self.clock()
        self._running = True
        self._last_edge = None
        self._last_good = now
        self._outage_from = None
        if self.rdy is not None:
            self.rdy.read_edges()  # an old run's edges
            self._hw_lost_seen = self.rdy.lost_edges
        self._try_configure(now)

    def stop(self) -> None:
        self._running = False
        try:  # power-down: single-shot mode, no conversion started
            self._write_reg(REG_CONFIG, self._expected_config() | MODE_SINGLE)
        except OSError as exc:
            self.errors += 1
            self._health.error(self.clock(), f"stop: {exc}")

    def close(self) -> None:
        close = getattr(self.bus, "close", None)
        if callable(close):
            close()
        rdy_close = getattr(self.rdy, "close", None)
        if callable(rdy_close):
            rdy_close()

    def set_rate(self, rate_hz: float) -> None:
        if rate_hz != int(rate_hz) or int(rate_hz) not in ADS1115_RATES:
            raise ValueError(f"the ADS1115 converts at {', '.join(map(str, ADS1115_RATES))} /s")
        self.nominal_rate_hz = float(rate_hz)
        self._edge_period = self.period
        self._same_count = 0
        if self._running:
            self._try_configure(self.clock())

    def health(self) -> tuple[int, str]:
        now = self.clock()
        if self._running and self._last_good is not None and now - self._last_good > FAULT_AFTER_S:
            return SamplerStatus.STATE_FAULT, self._health.message or "no conversions"
        if self._stuck_reported:
            return SamplerStatus.STATE_DEGRADED, self._health.message
        return self._health.state(now)

    def next_event_time(self) -> float | None:
        if not self._running:
            return None
        if not self._configured:
            return self._retry_at
        if self.ready == "poll":
            return self._ss_check_at
        t_edge = getattr(self.rdy, "next_edge_time", lambda: None)()
        return t_edge if t_edge is not None and t_edge < self._watchdog_at else self._watchdog_at

    def wait(self, timeout_s: float) -> None:
        now = self.clock()
        t_next = self.next_event_time()
        if self._configured and self.ready == "rdy":
            assert self.rdy is not None
            until = now + timeout_s if t_next is None else min(now + timeout_s, t_next)
            if until > now:
                self.rdy.wait(until - now)
            return
        until = now + timeout_s if t_next is None else min(now + timeout_s, t_next)
        if until > now:
            self.sleep(until - now)

    def poll(self) -> list[Reading]:
        if not self._running:
            return []
        now = self.clock()
        if not self._configured:
            if now < self._retry_at:
                self._drain_edges_as_lost()
                return []
            self._drain_edges_as_lost()
            if not self._try_configure(now):
                return []
            self.resets += 1
        if self.ready == "poll":
            return self._poll_single_shot(now)
        return self._poll_rdy(now)

    # ---- continuous mode + ALERT/RDY --------------------------------------------------------

    def _drain_edges_as_lost(self) -> None:
        assert self.rdy is not None or self.ready == "poll"
        if self.rdy is not None and self.ready == "rdy":
            edges = self.rdy.read_edges()
            # Conversions that happened while the chip could not be read are lost.
            self._lost_pending += sum(1 for e in edges if e >= self._t_cfg)
            if edges:
                self._note_edges(edges)

    def _note_edges(self, edges: list[float]) -> None:
        if self._last_edge is not None and len(edges) >= 1:
            span = edges[-1] - self._last_edge
            n = len(edges)
            if span > 0 and n <= 4:  # a smoothed edge period, for outage estimates
                self._edge_period += 0.05 * (span / n - self._edge_period)
        self._last_edge = edges[-1]
        self._watchdog_at = edges[-1] + self._watchdog_s()

    def _hw_lost(self) -> int:
        assert self.rdy is not None
        lost = self.rdy.lost_edges - self._hw_lost_seen
        self._hw_lost_seen = self.rdy.lost_edges
        return lost

    def _poll_rdy(self, now: float) -> list[Reading]:
        assert self.rdy is not None
        edges = self.rdy.read_edges()
        # Edges from before the last config write are the old run's last conversions: lost.
        self._lost_pending += sum(1 for e in edges if e < self._t_cfg) + self._hw_lost()
        edges = [e for e in edges if e >= self._t_cfg]
        if not edges:
            if now >= self._watchdog_at:
                self._on_silence(now)
            return []
        if self._outage_from is not None:
            # The chip converts again: estimate how many conversions the outage cost.
            missed = round((edges[0] - self._outage_from) / self._edge_period) - 1
            self._lost_pending += max(missed, 0)
            self._outage_from = None
        self._note_edges(edges)
        t0 = self.clock()
        try:
            raw_bytes = self.bus.read_i2c_block_data(self.address, REG_CONVERSION, 2)
        except OSError as exc:
            self._lost_pending += len(edges)
            self._fail(now, "read conversion", exc)
            return []
        t1 = self.clock()
        # Edges before the read began merged into it: only the newest of them was read.
        later = [e for e in self.rdy.read_edges() if e >= self._t_cfg]
        merged = [e for e in later if e <= t0]
        ambiguous = len(later) - len(merged)  # during the read: we cannot tell which we got
        if later:
            self._note_edges(later)
        lost_before = self._lost_pending + len(edges) + len(merged) - 1
        self._lost_pending = ambiguous
        raw = int.from_bytes(bytes(raw_bytes[:2]), "big", signed=True)
        return [self._reading(raw, t1, lost_before)]

    def _on_silence(self, now: float) -> None:
        """No conversion-ready edge for several periods: find out why and restart the chip."""
        self.errors += 1
        if self._outage_from is None:
            self._outage_from = self._last_edge if self._last_edge is not None else self._t_cfg
        try:
            config = self._read_reg(REG_CONFIG) & ~OS_BIT
        except OSError as exc:
            self._fail(now, "no conversions, and the chip does not answer", exc)
            return
        hung = config == self._expected_config()
        why = "chip hung (general call reset)" if hung else f"chip reset (config 0x{config:04X})"
        self._health.error(now, f"no conversion-ready for {now - self._outage_from:.2f} s: {why}")
        if self._try_configure(now, reset_first=hung):
            self.resets += 1
        # Back off while the chip stays silent.
        self._watchdog_at = now + min(max(self._watchdog_s(), now - self._outage_from), 0.5)

    # ---- single-shot + OS polling ----------------------------------------------------------

    def _poll_single_shot(self, now: float) -> list[Reading]:
        if now < self._ss_check_at:
            return []
        try:
            if self._ss_started is None:
                self._write_reg(REG_CONFIG, self._expected_config() | OS_BIT)
                self._ss_started = self.clock()
                # The conversion takes 1/DR +-10 %: look first just before it can be done.
                self._ss_check_at = self._ss_started + 0.9 * self.period
                return []
            if not self._read_reg(REG_CONFIG) & OS_BIT:
                if now - self._ss_started > 3 * self.period:
                    raise DeviceError("single-shot conversion did not finish")
                self._ss_check_at = now + self.period / 40
                return []
            raw = self._read_reg(REG_CONVERSION)
            t_read = self.clock()
            self._write_reg(REG_CONFIG, self._expected_config() | OS_BIT)  # the next one
            self._ss_started = self.clock()
            self._ss_check_at = self._ss_started + 0.9 * self.period
        except (OSError, DeviceError) as exc:
            self._fail(now, "single-shot", exc)
            self._ss_started = None
            return []
        raw = raw - 0x10000 if raw & 0x8000 else raw
        return [self._reading(raw, t_read, self._lost_pending)]

    # ---- readings ------------------------------------------------------------------------------

    def _reading(self, raw: int, t_read: float, lost_before: int) -> Reading:
        self._lost_pending = 0 if self.ready == "poll" else self._lost_pending
        self._last_good = t_read
        degraded = self._health.recovering(t_read)
        if self.stuck_seconds > 0:
            self._same_count = self._same_count + 1 if raw == self._last_raw else 0
            if self._same_count >= self.stuck_seconds * self.nominal_rate_hz:
                degraded = True
                if not self._stuck_reported:
                    self._stuck_reported = True
                    self.errors += 1
                    n = self._same_count + 1
                    self._health.error(t_read, f"value {raw} unchanged for {n} conversions: stuck?")
                    self._try_configure(t_read, reset_first=True)  # one reset per episode
            elif self._stuck_reported:
                self._stuck_reported = False
                self._health.error(t_read, "value changes again after a suspected stuck chip")
        self._last_raw = raw
        return Reading(
            raw=raw,
            volts=raw * self.lsb_volts,
            t_read=t_read,
            lost_before=lost_before,
            saturated=raw in (32767, -32768),
            degraded=degraded,
        )
