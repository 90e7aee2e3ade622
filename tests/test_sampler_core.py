"""The sampler core, stepped in lockstep with a simulated clock against the ADS1115 emulator:
every conversion exactly once at any oscillator error, force = input within the ADC's
resolution, each fault counted and recovered, the commands obeyed."""

from __future__ import annotations

import itertools
import math
from typing import Any

import pytest
from ards import channels
from ards.lcm_bus import Bus
from ards.sampler import Ads1115Source, Sampler, SamplerConfig
from ards.sampler.factory import (
    EMULATOR_GROUP,
    SimOptions,
    build_source,
    load_emulator,
    parse_faults,
)
from ards_msgs.enums import SamplerStatusState as State
from fake_clock import FakeClock

from sim_devices.devices.force_waveform import sampler_chip, staircase_force_n, step_boundaries

LSB_N = 4.096 / 32768 / 0.5  # one ADC count in newtons at the default gain and sensitivity


class Rig:
    """Sampler + emulated chip + an LCM memq bus, all on one simulated clock."""

    def __init__(self, config: SamplerConfig | None = None, **sim: Any) -> None:
        self.clock = FakeClock(1000.0, strict=True)
        self.config = config or SamplerConfig(source="sim")
        self.bus = Bus("memq://", clock=self.clock)
        self.force: list[Any] = []
        self.status: list[Any] = []
        self.bus.subscribe(channels.FORCE, self.force.append)
        self.bus.subscribe(channels.SAMPLER_STATUS, self.status.append)
        self.source, self.chip = build_source(
            self.config, self.clock, SimOptions(**sim), sleep=self._no_sleep
        )
        self.sampler = Sampler(self.source, self.bus, self.config, clock=self.clock)

    @staticmethod
    def _no_sleep(_s: float) -> None:
        raise AssertionError("nothing may sleep when stepped")

    def run(self, seconds: float, tick: float = 0.005) -> None:
        """The runtime's loop: coarse ticks; the sampler steps event by event within them."""
        t_end = self.clock.t + seconds
        while self.clock.t < t_end - 1e-9:
            self.sampler.step_until(min(self.clock.t + tick, t_end), self.clock.set)
            self.bus.drain()

    def command(self, command: int, arg: float = 0.0) -> None:
        msg = channels.channel(channels.SAMPLER_COMMAND).msg_class()
        msg.command, msg.arg = command, arg
        self.bus.publish(channels.SAMPLER_COMMAND, msg)
        self.bus.drain()


def assert_exactly_once(rig: Rig) -> None:
    st = rig.chip.stats
    seqs = [m.seq for m in rig.force]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), "contiguous seq"
    assert st.duplicate_reads == 0 and st.missed == 0
    assert len(rig.force) == st.distinct_read
    assert st.produced - len(rig.force) <= 1  # at most the conversion in flight at the end


def assert_force_matches_input(rig: Rig, period: float) -> int:
    """Every sample equals the staircase within one ADC count; a sample whose conversion
    window may straddle a step must equal one of the two levels. Returns how many did."""
    straddling = 0
    for m in rig.force:
        t = m.utime_sample / 1e6
        window = (t - 1.5 * period, t)
        f = m.force_n
        if step_boundaries(*window):
            straddling += 1
            levels = [staircase_force_n(window[0]), staircase_force_n(window[1])]
            assert min(abs(f - lv) for lv in levels) <= LSB_N, (t, f, levels)
        else:
            assert abs(f - staircase_force_n(t)) <= LSB_N, (t, f)
    return straddling


@pytest.mark.parametrize("osc_error", [-0.10, -0.04, 0.0, 0.07, 0.10])
def test_every_conversion_exactly_once_at_any_oscillator_error(osc_error: float) -> None:
    rig = Rig(osc_error=osc_error)
    rig.sampler.start()
    rig.run(5.0, tick=0.02)  # the runtime's tick is longer than a conversion
    assert_exactly_once(rig)
    true_rate = 128 * (1 + osc_error)
    assert rig.sampler.rate_measured_hz() == pytest.approx(true_rate, rel=1e-3)
    straddling = assert_force_matches_input(rig, 1 / true_rate)
    assert straddling <= 2 * (5.0 / 0.25 + 1)  # only around the 20 steps
    assert all(m.status == 0 for m in rig.force)
    assert rig.status[-1].state == State.RUNNING
    assert rig.status[-1].rate_measured_hz == pytest.approx(true_rate, rel=2e-3)


def test_single_shot_polling_fallback_is_exactly_once_but_slower() -> None:
    rig = Rig(SamplerConfig(source="sim", ready="poll"), osc_error=0.05)
    rig.sampler.start()
    rig.run(3.0)
    st = rig.chip.stats
    assert st.duplicate_reads == 0 and st.produced - len(rig.force) <= 1
    seqs = [m.seq for m in rig.force]
    assert seqs == list(range(len(seqs)))
    # Each conversion waits for the poll that sees OS=1: below the chip's own rate.
    assert 100 < rig.sampler.rate_measured_hz() < 128 * 1.05
    assert_force_matches_input(rig, 1 / (128 * 1.05))


def test_nack_is_counted_gap_flagged_and_recovered() -> None:
    rig = Rig(faults=parse_faults("nack@1.0+0.3"))
    rig.sampler.start()
    rig.run(3.5)
    st = rig.chip.stats
    assert st.duplicate_reads == 0
    assert rig.sampler.counters.drops_total == st.missed  # every loss is known
    assert st.missed == pytest.approx(0.3 * 128, abs=3)
    gaps = [m for m in rig.force if m.status & 4]
    assert len(gaps) == 1 and gaps[0].utime_sample / 1e6 > 1001.3
    seqs = [m.seq for m in rig.force]
    assert seqs[-1] - seqs[0] + 1 == len(seqs) + st.missed  # seq counts the lost ones
    states = [s.state for s in rig.status]
    assert State.DEGRADED in states and states[-1] == State.RUNNING
    assert rig.status[-1].errors_total > 0 and rig.status[-1].drops_total == st.missed
    degraded = [m for m in rig.force if m.status & 2]
    assert degraded and all(1001.3 <= m.utime_sample / 1e6 <= 1002.4 for m in degraded)
    assert_force_matches_input(rig, 1 / 128)  # no invented values


def test_lockup_is_cured_by_a_general_call_reset() -> None:
    rig = Rig(faults=parse_faults("lockup@1.0"))  # hangs until a reset
    rdwr: list[list[tuple[int, list[int]]]] = []
    chip_rdwr = rig.chip.i2c_rdwr

    def recording_rdwr(*msgs: Any) -> None:
        rdwr.append([(m.addr, list(m)) for m in msgs])
        chip_rdwr(*msgs)

    rig.chip.i2c_rdwr = recording_rdwr
    rig.sampler.start()
    rig.run(3.5)
    assert rig.source.resets >= 1
    assert [(0x00, [0x06])] in rdwr  # the general call reset, as an i2c_rdwr block transfer
    last = rig.force[-1].utime_sample / 1e6
    assert last > 1002.9  # converting again
    messages = " ".join(s.message for s in rig.status)
    assert "general call reset" in messages
    assert rig.chip.stats.duplicate_reads == 0
    gap = next(m for m in rig.force if m.status & 4)
    lost = rig.sampler.counters.drops_total
    assert lost == pytest.approx((gap.utime_sample / 1e6 - 1001.0) * 128, abs=3)  # estimated
    assert rig.status[-1].state == State.RUNNING


def test_chip_reset_is_reconfigured() -> None:
    rig = Rig(faults=parse_faults("reset@1.0"))
    rig.sampler.start()
    rig.run(3.5)
    assert rig.source.resets == 1
    assert "chip reset" in " ".join(s.message for s in rig.status)
    assert rig.chip.stats.duplicate_reads == 0
    assert rig.status[-1].state == State.RUNNING
    assert rig.force[-1].utime_sample / 1e6 > 1002.9


def test_a_fault_shorter_than_the_status_period_is_still_reported() -> None:
    """The value last changes at 1.0 s (the input's step) and is stuck from 1.2 s: suspected
    0.4 s after the change, changing again at 1.9 s. Both messages fall between two 1 Hz
    statuses, so each goes out in a status of its own when it happens."""
    rig = Rig(SamplerConfig(source="sim", stuck_seconds=0.4), faults=parse_faults("stuck@1.2+0.7"))
    rig.sampler.start()
    rig.run(3.5)
    messages = [s.message for s in rig.status]
    assert any("stuck?" in m for m in messages), messages
    assert any("value changes again" in m for m in messages), messages
    extra = [s for s in rig.status if "stuck?" in s.message]
    assert 1001.3 < extra[0].utime / 1e6 < 1001.6  # when it was suspected, not at the next 1 Hz
    times = [s.utime / 1e6 for s in rig.status]
    for k in range(4):  # the 1 Hz statuses keep their times
        assert any(abs(t - (1000 + k)) < 0.02 for t in times), times


def test_stuck_value_is_reported_and_clears() -> None:
    rig = Rig(SamplerConfig(source="sim", stuck_seconds=0.5), faults=parse_faults("stuck@1+1.5"))
    rig.sampler.start()
    rig.run(4.5)
    flagged = [m for m in rig.force if m.status & 2]
    assert flagged, "stuck samples are marked degraded"
    # Flagged from 0.5 s after the value last changed (a step at 1.0 s) to the hold after it
    # changes again (2.5 s + 1 s).
    assert all(1001.2 < m.utime_sample / 1e6 < 1003.6 for m in flagged)
    assert any("stuck" in s.message for s in rig.status)
    assert any(s.state == State.DEGRADED for s in rig.status)
    assert rig.status[-1].state == State.RUNNING
    assert rig.chip.stats.duplicate_reads == 0


def test_long_outage_is_a_fault() -> None:
    rig = Rig(faults=parse_faults("nack@1+2"))
    rig.sampler.start()
    rig.run(2.5)
    assert rig.status[-1].state == State.FAULT
    rig.run(2.0)
    assert rig.status[-1].state == State.RUNNING


def test_commands_tare_stop_start_set_rate() -> None:
    rig = Rig()
    rig.sampler.start()
    rig.run(1.0)
    before = rig.force[-1].force_n
    rig.command(1)  # tare
    assert rig.sampler.tare_n == pytest.approx(staircase_force_n(rig.clock.t), abs=0.2)
    assert "tared" in rig.status[-1].message
    rig.run(0.1)
    assert rig.force[-1].force_n == pytest.approx(before - rig.sampler.tare_n, abs=0.6)
    rig.command(3)  # stop
    n = len(rig.force)
    rig.run(1.0)
    assert len(rig.force) == n and rig.status[-1].state == State.STOPPED
    rig.command(2)  # start
    rig.run(1.0)
    assert len(rig.force) > n + 120
    rig.command(4, 250)  # set rate
    assert "rate set" in rig.status[-1].message
    rig.run(2.0)
    assert rig.sampler.rate_measured_hz() == pytest.approx(250, rel=1e-3)
    rig.command(4, 100)  # not an ADS1115 rate
    assert "refused" in rig.status[-1].message and rig.source.nominal_rate_hz == 250
    assert rig.chip.stats.duplicate_reads == 0


def test_status_at_one_hertz() -> None:
    rig = Rig()
    rig.sampler.start()
    rig.run(5.0)
    times = [s.utime / 1e6 for s in rig.status]
    assert len(times) in (5, 6)
    assert all(abs((b - a) - 1.0) < 0.02 for a, b in itertools.pairwise(times))
    s = rig.status[-1]
    assert s.source == "sim" and s.rate_nominal_hz == 128
    assert len(rig.force) - 130 <= s.samples_total <= len(rig.force)


def test_ads1115_source_needs_the_rdy_line_and_a_chip_rate() -> None:
    with pytest.raises(ValueError):
        Ads1115Source(object(), ready="rdy", rdy=None)
    with pytest.raises(ValueError):
        Ads1115Source(object(), ready="poll", rate=100)


def test_absent_chip_is_a_fault_not_a_crash() -> None:
    class NoChip:
        def write_i2c_block_data(self, *a: Any) -> None:
            raise OSError(121, "Remote I/O error")

        read_i2c_block_data = i2c_rdwr = write_i2c_block_data

    clk = FakeClock(1000.0, strict=True)
    src = Ads1115Source(NoChip(), ready="poll", clock=clk)
    bus = Bus("memq://", clock=clk)
    sampler = Sampler(src, bus, SamplerConfig(), clock=clk)
    sampler.start()
    sampler.step_until(clk.t + 2.0, clk.set)
    assert src.errors > 3 and sampler.state()[0] == State.FAULT
    assert sampler.counters.samples_total == 0


def test_states_status_bits_and_commands_are_the_generated_constants() -> None:
    from ards.sampler import core, source

    status_t = channels.channel(channels.SAMPLER_STATUS).msg_class
    assert source.SamplerStatus is status_t  # the states are the generated class's STATE_*
    for module in (core, source):  # nothing restates them
        assert not [n for n in vars(module) if n.startswith(("STATE_", "STATUS_", "COMMAND_"))]
    force_t = channels.channel(channels.FORCE).msg_class
    rig = Rig(faults=parse_faults("nack@0.5+0.1"))
    rig.sampler.start()
    rig.run(1.0)
    assert force_t.STATUS_GAP_BEFORE in {m.status & force_t.STATUS_GAP_BEFORE for m in rig.force}
    rig.command(channels.channel(channels.SAMPLER_COMMAND).msg_class.COMMAND_STOP)
    assert rig.sampler.state()[0] == status_t.STATE_STOPPED


class ScheduledSource:
    """A source with an event every 10 ms on a fake clock; ``wait`` oversleeps and ``poll``
    runs long at the events told (a host that does not schedule the loop)."""

    name = "fake"
    nominal_rate_hz = 100.0
    errors = 0

    def __init__(self, clock: FakeClock, late: dict[int, float], busy: dict[int, float]) -> None:
        self.clock, self.late, self.busy = clock, late, busy
        self.t0 = clock.t
        self.served = 0  # events up to this one are served
        self.polls = 0

    def _due(self) -> int:  # the last event due now
        return math.floor((self.clock.t - self.t0) * 100.0 + 1e-6)

    def start(self) -> None:
        self.clock.t += self.busy.get(-1, 0.0)  # the start configures the device

    def stop(self) -> None: ...

    def close(self) -> None: ...

    def poll(self) -> list[Any]:
        self.polls += 1
        k = self._due()
        if k > self.served:
            self.served = k
            self.clock.t += self.busy.get(k, 0.0)
        return []

    def next_event_time(self) -> float:
        return self.t0 + (self.served + 1) / 100.0

    def wait(self, timeout_s: float) -> None:
        self.clock.t += timeout_s
        self.clock.t += self.late.get(self._due(), 0.0)

    def set_rate(self, rate_hz: float) -> None: ...

    def health(self) -> tuple[int, str]:
        return State.RUNNING, ""


@pytest.mark.parametrize(
    ("late", "busy", "max_ms", "events"),
    [
        ({}, {}, 0.0, 0),
        ({5: 0.004}, {}, 0.0, 0),  # 4 ms late: under half a period, not a stall
        ({5: 0.004}, {5: 0.004}, 8.0, 1),  # late and then slow: one stall of 8 ms
        # A pass overran the next event by 0.9 ms, and the one serving it took 4.5 ms: that
        # event waited 5.4 ms, a second stall.
        ({}, {5: 0.0109, 6: 0.0045}, 10.9, 2),
        ({}, {-1: 0.012}, 12.0, 1),  # a slow start delays the first event
    ],
)
def test_stall_monitor_measures_how_long_an_event_can_wait(
    late: dict[int, float], busy: dict[int, float], max_ms: float, events: int
) -> None:
    clk = FakeClock(1000.0, strict=True)
    src = ScheduledSource(clk, late, busy)
    sampler = Sampler(src, Bus("memq://", clock=clk), SamplerConfig(source="sim"), clock=clk)
    sampler.run(0.2)
    assert src.polls >= 15
    assert sampler.stalls.max_s * 1e3 == pytest.approx(max_ms, abs=1e-6)
    assert sampler.stalls.events == events


def test_the_sim_source_is_the_simulators_entry_point() -> None:
    """``--source sim`` finds the emulated chip through the entry point the simulator registers
    (ards.sampler never imports sim_devices); a missing one says what is missing."""
    assert load_emulator("ads1115") is sampler_chip
    with pytest.raises(ValueError, match=EMULATOR_GROUP):
        load_emulator("no-such-chip")
