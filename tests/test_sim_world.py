"""World: its clock and stepping, TOML configuration, and what it exposes."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from ards.config import ConfigError, load_toml

from sim_devices.params import WorldConfig
from sim_devices.scoring import scorer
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
    assert w.steps == 20_000 and w.t == pytest.approx(200.0, abs=1e-9)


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
    assert w.t == pytest.approx(0.01) and w.steps == 2
    bad = tmp_path / "bad.toml"
    bad.write_text("[eggs]\nflaw_probability = 1.5\n")
    with pytest.raises(ConfigError, match=r"eggs\.flaw_probability"):
        load_toml(WorldConfig, bad)


def test_unknown_scenario_names_the_known_ones() -> None:
    with pytest.raises(ValueError, match="known: fresh, near-complete-attached"):
        World("soft-boiled", 1)


def test_the_state_is_frozen_data_and_a_shown_state_lasts_until_the_next_step() -> None:
    """World.state() is the simulator's one seam: readers get read-only copies, and a mirror's
    shown state is what its cameras see until the world steps again."""
    w = World("single-bridge", 2)
    s = w.state()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.pose.t = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        s.groove.depth[0, 0] = 1.0  # read-only
    with pytest.raises(ValueError):
        s.pose.flap_q[0] = 1.0
    assert w.state().groove is s.groove  # the groove is copied only when it changed
    moved = dataclasses.replace(s.pose, t=5.0, tip_mm=(1.0, 2.0, 3.0))
    w.show(dataclasses.replace(s, pose=moved))
    assert w.state().pose.tip_mm == (1.0, 2.0, 3.0) and w.t == 5.0
    w.step(0.01)
    assert w.state().pose.tip_mm == w.arm.tip()


def test_scoring_leaves_the_world_as_it_was() -> None:
    """The tweezer test runs on a flap model of its own: scoring twice gives the same verdict and
    the world's groove versions do not move."""
    w = World("single-bridge", 2)
    before = w.state().groove
    first, second = scorer.score(w), scorer.score(w)
    assert first == second and not first.detachable
    after = w.state().groove
    assert (after.version, after.structure_version) == (before.version, before.structure_version)
    assert np.array_equal(after.fractured, before.fractured)
