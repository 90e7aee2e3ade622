"""World: its clock and stepping, TOML configuration, and what it exposes."""

from __future__ import annotations

from pathlib import Path

import pytest
from ards.config import ConfigError, load_toml

from sim_devices.params import WorldConfig
from sim_devices.world import World


def test_step_takes_whole_physics_steps_and_carries_the_remainder() -> None:
    w = World("fresh", 1)
    for _ in range(7):
        w.step(0.003)
    assert w.t == pytest.approx(0.02)  # 21 ms asked, two 10 ms steps taken
    w.step(0.009)
    assert w.t == pytest.approx(0.03)


def test_run_until_survives_a_callers_drifting_clock() -> None:
    w = World("fresh", 1)
    t = 0.0
    for _ in range(20_000):
        t += 0.01  # summed: drifts from k * 0.01 by rounding
        w.run_until(t)
    assert w._steps == 20_000 and w.t == pytest.approx(200.0, abs=1e-9)


def test_start_time_and_clock() -> None:
    w = World("fresh", 1, start_time=1000.0)
    assert w.clock() == 1000.0
    w.step(0.05)
    assert w.clock() == pytest.approx(1000.05)
    assert w.arm.state_message().utime == round(w.clock() * 1e6)


def test_toml_overrides_and_bad_values(tmp_path: Path) -> None:
    good = tmp_path / "world.toml"
    good.write_text("physics_hz = 200.0\n[arm]\nlatency_s = 0.05\n[eggs]\nflaw_probability = 0.5\n")
    cfg = load_toml(WorldConfig, good)
    assert (
        cfg.physics_hz == 200.0 and cfg.arm.latency_s == 0.05 and cfg.eggs.flaw_probability == 0.5
    )
    w = World("fresh", 1, config=cfg)
    w.step(0.01)
    assert w.t == pytest.approx(0.01) and w._steps == 2
    bad = tmp_path / "bad.toml"
    bad.write_text("[eggs]\nflaw_probability = 1.5\n")
    with pytest.raises(ConfigError, match=r"eggs\.flaw_probability"):
        load_toml(WorldConfig, bad)


def test_unknown_scenario_names_the_known_ones() -> None:
    with pytest.raises(ValueError, match="known: fresh, near-complete-attached"):
        World("soft-boiled", 1)
