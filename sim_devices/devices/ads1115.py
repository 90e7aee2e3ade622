"""Register-level ADS1115 emulator behind the ``smbus2.SMBus`` interface (TI datasheet SBAS444).

Construct it with the analog input and a clock, then hand it to the sampler as its SMBus::

    cell = LoadCell(force_fn=world.contact_force_n)
    chip = Ads1115Emulator(cell.volts, clock=world.clock, osc_error=+0.07)
    source = Ads1115Source(chip, rdy=chip.rdy, ...)   # chip.rdy: the emulated ALERT/RDY line

What is emulated
* Registers: pointer 0x00 conversion (16-bit two's complement), 0x01 config (reset 0x8583),
  0x02 Lo_thresh (reset 0x8000), 0x03 Hi_thresh (reset 0x7FFF); every register is big-endian on
  the wire. Only the block calls the sampler may use: ``write_i2c_block_data`` /
  ``read_i2c_block_data`` (pointer + bytes) and ``i2c_rdwr`` with ``smbus2.i2c_msg`` write/read
  messages (also the general call reset: a one-byte write of 0x06 to address 0x00). The SMBus
  byte and word calls are deliberately absent, so a source that used them fails in tests.
* Conversion timing from the DR bits, with the internal oscillator ``osc_error`` off (the
  datasheet allows +-10 %): the true rate is ``DR * (1 + osc_error)``. Continuous mode converts
  back to back from the config write that started it; single-shot starts one conversion when OS
  is written 1 in power-down, and the OS bit reads 0 while it converts and 1 when done.
* A conversion's value is the input at the middle of its conversion window (a first-order model
  of the delta-sigma's averaging), through the PGA's full scale and saturating at 0x7FFF/0x8000.
  Only the mux the input is wired to (``wired_mux``) sees ``input_volts``; other mux settings
  read 0 V.
* ALERT/RDY as conversion-ready (Hi_thresh MSB 1, Lo_thresh MSB 0, COMP_QUE != 11): one falling
  edge at the end of every conversion, read through ``chip.rdy`` (the same small interface as
  the Pi's GPIO line in ``ards.sampler.gpio``). The comparator modes are not emulated (the pin
  then stays idle).
* Faults, at once or scheduled on the clock with ``inject(kind, at, duration)``:
  ``"nack"`` every transaction raises ``OSError(EREMOTEIO)`` (conversions go on);
  ``"stuck"`` conversions go on (RDY keeps pulsing) but the register keeps its last value;
  ``"lockup"`` the conversion engine hangs (no conversions, no RDY; I2C still answers) until a
  general call reset or the end of its duration; ``"reset"`` a power glitch: every register
  back to its reset value (so conversions stop).

Ground truth for tests: ``stats`` counts conversions produced and how often each was read, so a
test can tell missed from duplicated conversions; ``true_rate_hz`` is the emulated chip's rate.
Nothing here sleeps except ``rdy.wait()``, which uses the injected ``sleep``.
"""

from __future__ import annotations

import ctypes
import errno
import math
import time
from collections import Counter, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

REG_CONVERSION = 0x00
REG_CONFIG = 0x01
REG_LO_THRESH = 0x02
REG_HI_THRESH = 0x03
CONFIG_RESET = 0x8583
LO_THRESH_RESET = 0x8000
HI_THRESH_RESET = 0x7FFF
GENERAL_CALL_ADDRESS = 0x00
GENERAL_CALL_RESET = 0x06
I2C_M_RD = 0x0001

DATA_RATES_SPS = (8, 16, 32, 64, 128, 250, 475, 860)
FULL_SCALE_V = (6.144, 4.096, 2.048, 1.024, 0.512, 0.256, 0.256, 0.256)
MUX_NAMES = ("AIN0-AIN1", "AIN0-AIN3", "AIN1-AIN3", "AIN2-AIN3", "AIN0", "AIN1", "AIN2", "AIN3")
FAULT_KINDS = ("nack", "stuck", "lockup", "reset")


def nack_error() -> OSError:
    return OSError(errno.EREMOTEIO, "Remote I/O error (ADS1115 emulator: NACK)")


@dataclass
class ConversionStats:
    """What the chip produced and what was read of it (the ground truth of exactly-once)."""

    produced: int = 0  # conversions completed
    reads: int = 0  # conversion-register reads that returned a conversion
    duplicate_reads: int = 0  # reads of a conversion that had been read before
    first_read: int | None = None  # index of the first conversion read
    last_read: int | None = None  # index of the last conversion read
    distinct_read: int = 0

    @property
    def missed(self) -> int:
        """Conversions between the first and the last one read that were never read."""
        if self.first_read is None or self.last_read is None:
            return 0
        return self.last_read - self.first_read + 1 - self.distinct_read


class EmulatedRdyLine:
    """The ALERT/RDY pin as conversion-ready: falling-edge timestamps, like a GPIO edge queue."""

    lost_edges = 0  # the emulated event queue never overflows

    def __init__(self, chip: Ads1115Emulator) -> None:
        self._chip = chip

    def read_edges(self) -> list[float]:
        """Times of the falling edges since the last call (non-blocking)."""
        chip = self._chip
        chip._advance(chip.clock())
        edges = list(chip._edges)
        chip._edges.clear()
        return edges

    def next_edge_time(self) -> float | None:
        """When the next edge will come, if the chip is converting with RDY enabled."""
        chip = self._chip
        chip._advance(chip.clock())
        if chip._edges:
            return chip._edges[0]
        if not chip.rdy_enabled:
            return None
        t = chip._next_completion()
        return None if math.isinf(t) else t

    def wait(self, timeout_s: float) -> bool:
        """Block (real time only) until an edge is pending or the timeout; True if one is."""
        chip = self._chip
        now = chip.clock()
        chip._advance(now)
        if chip._edges:
            return True
        t_next = self.next_edge_time()
        target = now + max(timeout_s, 0.0)
        if t_next is not None:
            target = min(target, t_next + 20e-6)  # just past the edge
        if target > now:
            chip.sleep(target - now)
        chip._advance(chip.clock())
        return bool(chip._edges)


class Ads1115Emulator:
    def __init__(
        self,
        input_volts: Callable[[float], float],
        clock: Callable[[], float] = time.monotonic,
        osc_error: float = 0.0,
        *,
        address: int = 0x48,
        wired_mux: str = "AIN0-AIN1",
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        """``input_volts(t)``: the voltage on ``wired_mux`` at time t (e.g. ``LoadCell.volts``).
        ``osc_error``: the oscillator's relative error, -0.10..+0.10 per the datasheet."""
        if not -0.5 < osc_error < 0.5:
            raise ValueError(f"osc_error = {osc_error}: expected a fraction, e.g. 0.05 for +5 %")
        if wired_mux not in MUX_NAMES:
            raise ValueError(f"wired_mux = {wired_mux!r}: one of {', '.join(MUX_NAMES)}")
        self.input_volts = input_volts
        self.clock = clock
        self.sleep = sleep
        self.osc_error = osc_error
        self.address = address
        self.wired_mux = MUX_NAMES.index(wired_mux)
        self.stats = ConversionStats()
        self.rdy = EmulatedRdyLine(self)
        self._read_counts: Counter[int] = Counter()
        self._edges: deque[float] = deque()
        self._faults: list[tuple[float, str, bool]] = []  # (time, kind, on) sorted by time
        self._nack = False
        self._stuck = False
        self._locked = False
        self._now = clock()
        self._period_key: tuple[int, float] | None = None
        self._period_s = math.nan
        self._power_on_reset()
        self._code = 0
        self._latest_index: int | None = None

    # ---- public helpers ------------------------------------------------------------------

    @property
    def config(self) -> int:
        return self._config

    @property
    def rdy_enabled(self) -> bool:
        return bool(self._hi & 0x8000) and not (self._lo & 0x8000) and (self._config & 0x3) != 0x3

    @property
    def data_rate_sps(self) -> int:
        return DATA_RATES_SPS[(self._config >> 5) & 0x7]

    @property
    def true_rate_hz(self) -> float:
        """The rate this chip really converts at: DR * (1 + osc_error)."""
        return self.data_rate_sps * (1.0 + self.osc_error)

    @property
    def full_scale_v(self) -> float:
        return FULL_SCALE_V[(self._config >> 9) & 0x7]

    def inject(self, kind: str, at: float | None = None, duration: float | None = None) -> None:
        """Schedule a fault at clock time ``at`` (default now) for ``duration`` s (None: until
        it is cleared: a lockup by a general call reset, the others by ``clear(kind)``)."""
        if kind not in FAULT_KINDS:
            raise ValueError(f"fault {kind!r}: one of {', '.join(FAULT_KINDS)}")
        t = self.clock() if at is None else at
        self._faults.append((t, kind, True))
        if duration is not None and kind != "reset":
            self._faults.append((t + duration, kind, False))
        self._faults.sort(key=lambda f: f[0])
        self._advance(self.clock())

    def clear(self, kind: str) -> None:
        self._set_fault(kind, False)

    def power_cycle(self) -> None:
        self._advance(self.clock())
        self._power_on_reset()
        self._locked = False

    # ---- smbus2.SMBus interface ------------------------------------------------------------

    def write_i2c_block_data(
        self, i2c_addr: int, register: int, data: Sequence[int], force: bool | None = None
    ) -> None:
        self._write(i2c_addr, [register, *data])

    def read_i2c_block_data(
        self, i2c_addr: int, register: int, length: int, force: bool | None = None
    ) -> list[int]:
        self._write(i2c_addr, [register])
        return self._read(i2c_addr, length)

    def i2c_rdwr(self, *i2c_msgs: Any) -> None:
        for msg in i2c_msgs:
            if msg.flags & I2C_M_RD:
                out = bytes(self._read(msg.addr, msg.len))
                ctypes.memmove(msg.buf, out, msg.len)
            else:
                self._write(msg.addr, list(msg))

    def close(self) -> None:
        pass

    def __enter__(self) -> Ads1115Emulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- the chip --------------------------------------------------------------------------

    def _power_on_reset(self) -> None:
        self._config = CONFIG_RESET & 0x7FFF
        self._lo = LO_THRESH_RESET
        self._hi = HI_THRESH_RESET
        self._pointer = REG_CONVERSION
        self._run_start: float | None = None  # continuous mode: when the run started
        self._run_done = 0  # conversions completed in this run
        self._single_end: float | None = None  # single-shot: when the conversion ends

    def _period(self) -> float:
        # Asked several times per conversion: kept until the DR bits or osc_error change.
        key = ((self._config >> 5) & 0x7, self.osc_error)
        if key != self._period_key:
            self._period_key = key
            self._period_s = 1.0 / self.true_rate_hz
        return self._period_s

    def _next_completion(self) -> float:
        if self._locked:
            return math.inf
        if self._run_start is not None:
            return self._run_start + (self._run_done + 1) * self._period()
        if self._single_end is not None:
            return self._single_end
        return math.inf

    def _set_fault(self, kind: str, on: bool) -> None:
        if kind == "nack":
            self._nack = on
        elif kind == "stuck":
            self._stuck = on
        elif kind == "lockup":
            if on and not self._locked:
                self._locked = True
            elif not on and self._locked:
                self._locked = False
                if self._run_start is not None:  # the engine resumes with a fresh conversion
                    self._run_start, self._run_done = self._now, 0
                if self._single_end is not None:
                    self._single_end = self._now + self._period()
        elif kind == "reset" and on:
            self._power_on_reset()

    def _advance(self, now: float) -> None:
        """Run the chip up to ``now``: conversions and fault events, in time order."""
        if now <= self._now and not (self._faults and self._faults[0][0] <= now):
            # Already run up to here (the next conversion of any state lies after _now); the
            # sampler's calls of one poll all come at the same clock time.
            return
        while True:
            t_conv = self._next_completion()
            t_fault = self._faults[0][0] if self._faults else math.inf
            if min(t_conv, t_fault) > now:
                break
            if t_fault <= t_conv:
                t, kind, on = self._faults.pop(0)
                self._now = max(self._now, t)
                self._set_fault(kind, on)
            else:
                self._now = max(self._now, t_conv)
                self._complete_conversion(t_conv)
        self._now = max(self._now, now)

    def _complete_conversion(self, t_end: float) -> None:
        period = self._period()
        if self._run_start is not None:
            self._run_done += 1
        else:
            self._single_end = None  # single-shot: back to power-down
        index = self.stats.produced
        self.stats.produced += 1
        if not self._stuck:
            mux = (self._config >> 12) & 0x7
            volts = self.input_volts(t_end - period / 2) if mux == self.wired_mux else 0.0
            lsb = self.full_scale_v / 32768.0
            self._code = max(-32768, min(32767, math.floor(volts / lsb + 0.5)))
        self._latest_index = index
        if self.rdy_enabled:
            self._edges.append(t_end)

    def _check_address(self, addr: int) -> None:
        if self._nack or addr != self.address:
            raise nack_error()

    def _write(self, addr: int, data: list[int]) -> None:
        self._advance(self.clock())
        if addr == GENERAL_CALL_ADDRESS:
            if self._nack:
                raise nack_error()
            if data == [GENERAL_CALL_RESET]:
                self._power_on_reset()
                self._locked = False
            return
        self._check_address(addr)
        if not data:
            return
        self._pointer = data[0] & 0x3
        if len(data) < 3:
            return  # a pointer write (a 2-byte write of a register needs both bytes)
        value = (data[1] & 0xFF) << 8 | (data[2] & 0xFF)
        if self._pointer == REG_CONFIG:
            self._write_config(value)
        elif self._pointer == REG_LO_THRESH:
            self._lo = value
        elif self._pointer == REG_HI_THRESH:
            self._hi = value
        # the conversion register is read-only

    def _write_config(self, value: int) -> None:
        now = self._now
        self._config = value & 0x7FFF  # OS is a command when written, a status when read
        if self._locked:
            return  # the registers take the write; the hung engine does not react
        if not value & 0x0100:  # MODE 0: continuous conversion, (re)started by the write
            self._run_start, self._run_done = now, 0
            self._single_end = None
        else:
            self._run_start = None
            if value & 0x8000 and self._single_end is None:
                self._single_end = now + self._period()

    def _register_value(self, reg: int) -> int:
        if reg == REG_CONVERSION:
            if self._latest_index is not None:
                self.stats.reads += 1
                n = self._read_counts[self._latest_index]
                self._read_counts[self._latest_index] = n + 1
                if n:
                    self.stats.duplicate_reads += 1
                else:
                    self.stats.distinct_read += 1
                if self.stats.first_read is None:
                    self.stats.first_read = self._latest_index
                self.stats.last_read = self._latest_index
            return self._code & 0xFFFF
        if reg == REG_CONFIG:
            converting = self._run_start is not None or self._single_end is not None
            return self._config | (0 if converting else 0x8000)
        return self._lo if reg == REG_LO_THRESH else self._hi

    def _read(self, addr: int, length: int) -> list[int]:
        self._advance(self.clock())
        self._check_address(addr)
        value = self._register_value(self._pointer)
        word = [(value >> 8) & 0xFF, value & 0xFF]
        return [word[i % 2] for i in range(length)]
