"""The ADS1115 emulator behaves like the datasheet (SBAS444) at register level."""

from __future__ import annotations

import errno

import pytest
from fake_clock import FakeClock
from smbus2 import i2c_msg

from sim_devices.devices.ads1115 import CONFIG_RESET, Ads1115Emulator
from sim_devices.devices.loadcell import LoadCell

ADDR = 0x48


def reg(chip: Ads1115Emulator, r: int) -> int:
    hi, lo = chip.read_i2c_block_data(ADDR, r, 2)
    return hi << 8 | lo


def write(chip: Ads1115Emulator, r: int, value: int) -> None:
    chip.write_i2c_block_data(ADDR, r, [value >> 8, value & 0xFF])


# config words: MUX AIN0-AIN1, PGA +-4.096 (001), DR 128 (100), COMP_QUE 00
CONT_128 = (0b001 << 9) | (0b100 << 5)
SINGLE_128 = CONT_128 | 0x0100


def test_reset_values_and_big_endian_registers() -> None:
    chip = Ads1115Emulator(lambda t: 0.0, clock=FakeClock(50.0))
    assert reg(chip, 1) == CONFIG_RESET  # OS reads 1: not converting
    assert reg(chip, 2) == 0x8000 and reg(chip, 3) == 0x7FFF
    write(chip, 2, 0x1234)
    assert chip.read_i2c_block_data(ADDR, 2, 2) == [0x12, 0x34]


@pytest.mark.parametrize("osc_error", [-0.1, -0.03, 0.0, 0.05, 0.1])
def test_continuous_rate_follows_the_oscillator(osc_error: float) -> None:
    clk = FakeClock(50.0)
    chip = Ads1115Emulator(lambda t: 0.5, clock=clk, osc_error=osc_error)
    write(chip, 1, CONT_128)
    clk.t += 10.0
    reg(chip, 0)
    assert chip.stats.produced == int(10.0 * 128 * (1 + osc_error) + 1e-9)
    assert chip.true_rate_hz == pytest.approx(128 * (1 + osc_error))


def test_value_pga_and_saturation() -> None:
    clk = FakeClock(50.0)
    volts = {"v": 1.0}
    chip = Ads1115Emulator(lambda t: volts["v"], clock=clk)
    write(chip, 1, CONT_128)
    clk.t += 0.01
    assert reg(chip, 0) == round(1.0 / 4.096 * 32768)
    volts["v"] = -0.5
    clk.t += 0.01
    assert reg(chip, 0) == (-round(0.5 / 4.096 * 32768)) & 0xFFFF
    volts["v"] = 5.0  # above the +-4.096 V range
    clk.t += 0.01
    assert reg(chip, 0) == 0x7FFF
    write(chip, 1, CONT_128 & ~(0b111 << 9) | (0b101 << 9))  # +-0.256 V
    volts["v"] = -1.0
    clk.t += 0.01
    assert reg(chip, 0) == 0x8000


def test_only_the_wired_mux_sees_the_input() -> None:
    clk = FakeClock(50.0)
    chip = Ads1115Emulator(lambda t: 1.0, clock=clk, wired_mux="AIN2")
    write(chip, 1, CONT_128)  # AIN0-AIN1
    clk.t += 0.01
    assert reg(chip, 0) == 0
    write(chip, 1, CONT_128 | (0b110 << 12))  # AIN2 single-ended
    clk.t += 0.01
    assert reg(chip, 0) == 8000


def test_conversion_samples_the_middle_of_its_window() -> None:
    clk = FakeClock(0.0)
    chip = Ads1115Emulator(lambda t: t, clock=clk)  # a 1 V/s ramp
    write(chip, 1, CONT_128)
    clk.t = 1.0 / 128 + 1e-6  # the first conversion just finished
    code = reg(chip, 0)
    assert code * 4.096 / 32768 == pytest.approx(0.5 / 128, abs=4.096 / 32768)


def test_single_shot_os_bit() -> None:
    clk = FakeClock(50.0)
    chip = Ads1115Emulator(lambda t: 1.0, clock=clk, osc_error=0.05)
    write(chip, 1, SINGLE_128 | 0x8000)  # start one conversion
    assert not reg(chip, 1) & 0x8000  # converting
    clk.t += 0.95 / (128 * 1.05)
    assert not reg(chip, 1) & 0x8000
    clk.t += 0.1 / 128
    assert reg(chip, 1) & 0x8000  # done, powered down
    assert reg(chip, 0) == 8000
    clk.t += 1.0
    assert chip.stats.produced == 1  # no further conversions without a new start


def test_rdy_edges_only_when_programmed_as_conversion_ready() -> None:
    clk = FakeClock(50.0)
    chip = Ads1115Emulator(lambda t: 0.1, clock=clk)
    write(chip, 1, CONT_128)
    clk.t += 0.1
    assert chip.rdy.read_edges() == []  # thresholds at reset: comparator, not RDY
    write(chip, 2, 0x0000)
    write(chip, 3, 0x8000)
    write(chip, 1, CONT_128)  # restarts the run
    t0 = clk.t
    assert chip.rdy.next_edge_time() == pytest.approx(t0 + 1 / 128)
    clk.t += 0.1
    edges = chip.rdy.read_edges()
    assert len(edges) == 12 and edges[0] == pytest.approx(t0 + 1 / 128)
    write(chip, 1, CONT_128 | 0b11)  # COMP_QUE 11 disables the pin
    clk.t += 0.1
    assert chip.rdy.read_edges() == []


def test_i2c_rdwr_and_general_call_reset() -> None:
    clk = FakeClock(50.0)
    chip = Ads1115Emulator(lambda t: 1.0, clock=clk)
    chip.i2c_rdwr(i2c_msg.write(ADDR, [1, CONT_128 >> 8, CONT_128 & 0xFF]))
    clk.t += 0.01
    chip.i2c_rdwr(i2c_msg.write(ADDR, [0]))
    rd = i2c_msg.read(ADDR, 2)
    chip.i2c_rdwr(rd)
    assert list(rd) == [8000 >> 8, 8000 & 0xFF]
    chip.i2c_rdwr(i2c_msg.write(0x00, [0x05]))  # another general call: ignored
    assert reg(chip, 1) == CONT_128 & 0x7FFF
    chip.i2c_rdwr(i2c_msg.write(0x00, [0x06]))  # general call reset
    assert reg(chip, 1) == CONFIG_RESET
    assert (reg(chip, 2), reg(chip, 3)) == (0x8000, 0x7FFF)


@pytest.mark.parametrize(
    "call",
    ["write_byte", "read_byte", "write_byte_data", "read_byte_data", "write_word_data",
     "read_word_data", "write_quick", "process_call"],
)  # fmt: skip
def test_only_block_calls_exist(call: str) -> None:
    """A source that talked to the chip through SMBus byte or word calls fails here."""
    chip = Ads1115Emulator(lambda t: 1.0, clock=FakeClock(50.0))
    with pytest.raises(AttributeError):
        getattr(chip, call)(0x00, 0x06)


def test_nack_fault_raises_oserror_and_conversions_go_on() -> None:
    clk = FakeClock(50.0)
    chip = Ads1115Emulator(lambda t: 1.0, clock=clk)
    write(chip, 1, CONT_128)
    chip.inject("nack", at=clk.t + 0.1, duration=0.2)
    clk.t += 0.15
    with pytest.raises(OSError) as exc:
        reg(chip, 0)
    assert exc.value.errno == errno.EREMOTEIO
    with pytest.raises(OSError):
        chip.read_i2c_block_data(0x49, 0, 2)  # another address NACKs too
    clk.t += 0.2
    reg(chip, 0)
    assert chip.stats.produced == int(0.35 * 128)


def test_stuck_lockup_and_reset_faults() -> None:
    clk = FakeClock(50.0)
    volts = {"v": 1.0}
    chip = Ads1115Emulator(lambda t: volts["v"], clock=clk)
    write(chip, 1, CONT_128)
    clk.t += 0.05
    chip.inject("stuck", duration=0.1)
    volts["v"] = 2.0
    clk.t += 0.05
    n = chip.stats.produced
    assert reg(chip, 0) == 8000  # stale
    clk.t += 0.1
    assert reg(chip, 0) == 16000 and chip.stats.produced > n
    chip.inject("lockup")
    n = chip.stats.produced
    clk.t += 0.5
    write(chip, 1, CONT_128)  # the registers take writes, the engine stays hung
    clk.t += 0.5
    reg(chip, 0)
    assert chip.stats.produced == n
    chip.i2c_rdwr(i2c_msg.write(0x00, [0x06]))  # general call reset: the engine runs again
    write(chip, 1, CONT_128)
    clk.t += 0.1
    reg(chip, 0)
    assert chip.stats.produced == n + 12
    chip.inject("reset")
    assert reg(chip, 1) == CONFIG_RESET
    clk.t += 0.5
    assert chip.stats.produced == n + 12


def test_stats_tell_missed_from_duplicated() -> None:
    clk = FakeClock(50.0)
    chip = Ads1115Emulator(lambda t: 1.0, clock=clk)
    write(chip, 1, CONT_128)
    for dt in (0.008, 0.008, 0.02, 0.001, 0.008):
        clk.t += dt
        reg(chip, 0)
    st = chip.stats
    assert st.reads == 5 and st.duplicate_reads == 1 and st.missed == 1  # conversion 2


def test_loadcell_model() -> None:
    cell = LoadCell(lambda t: 0.4, sensitivity_v_per_n=0.5, offset_v=0.2)
    assert cell.volts(0.0) == pytest.approx(0.4)
    noisy = [LoadCell(noise_v_rms=1e-3, drift_v_per_s=1e-3, seed=7).volts(t) for t in (0.0, 10.0)]
    again = [LoadCell(noise_v_rms=1e-3, drift_v_per_s=1e-3, seed=7).volts(t) for t in (0.0, 10.0)]
    assert noisy == again  # seeded
    cell = LoadCell(noise_v_rms=1e-3, seed=1)
    values = [cell.volts(i * 0.01) - 0.2 for i in range(2000)]
    rms = (sum(v * v for v in values) / len(values)) ** 0.5
    assert 0.9e-3 < rms < 1.1e-3
    walk = LoadCell(drift_walk_v_per_sqrt_s=1e-3, seed=2)
    assert walk.drift_v(0.0) == 0.0 and walk.drift_v(100.0) != 0.0
    with pytest.raises(ValueError):
        LoadCell(sensitivity_v_per_n=0.0)
