"""Whole simulated trials in the lockstep runtime: the scenario outcomes the issue asks for.

Each test runs the real chain: world physics and sim arm, emulated ADS1115 read by the sampler,
the simulated MSCS through the Deflection Detector, the 4K overview through the completion CNN,
the supervisor, the event log, the scorer and the report. They take tens of seconds each.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from ards.runtime.lockstep import LockstepConfig
from ards.runtime.trial import JSON_KEYS, run_trial
from ards.workflow import load_config

pytestmark = pytest.mark.slow

# The press descends at 0.05 mm/s into at most ~35 N/mm (clamp and load cell in series with an
# attached flap): one force sample period plus the arm's 10-14 ms latency and one 10 ms physics
# step let the force rise by 0.05 * 0.032 * 35 = 0.06 N at most after the sample at the limit.
ONE_CONTROL_PERIOD_OVERSHOOT_N = 0.06


def lean_config():
    """The defaults with fewer touch-off points (8 instead of 12): a shorter baseline."""
    cfg = load_config(None)
    cfg.touch_off.ring_points = 4
    return cfg


def trial(scenario: str, seed: int, tmp: Path) -> dict:
    obj = run_trial(
        scenario,
        seed,
        tmp / scenario,
        config=lean_config(),
        runtime=LockstepConfig(max_sim_time_s=3000.0),
        plots=False,
    )
    assert obj["max_palpation_force_n"] <= 0.40 + ONE_CONTROL_PERIOD_OVERSHOOT_N
    return obj


def test_detachable_ends_done_after_one_palpation(tmp_path: Path) -> None:
    r = trial("detachable", 2, tmp_path)
    assert r["outcome"] == "done"
    assert r["palpation_rounds"] == 1 and r["repeat_drilling_rounds"] == 0
    assert r["detachable"] is True and r["successful"] is True
    summary = json.loads((tmp_path / "detachable" / "summary.json").read_text())
    assert summary["palpation"][0]["detachable"] >= 3


def test_near_complete_attached_is_judged_attached_repeat_drills_and_ends_done(
    tmp_path: Path,
) -> None:
    r = trial("near-complete-attached", 1, tmp_path)
    summary = json.loads((tmp_path / "near-complete-attached" / "summary.json").read_text())
    first = summary["palpation"][0]
    assert first["detachable"] < 3  # judged not detachable
    assert r["repeat_drilling_rounds"] >= 1
    assert r["outcome"] == "done"
    assert summary["palpation"][-1]["detachable"] >= 3
    # The default strategy is the paper's rule: the stiffness estimator only records.
    assert r["strategy"] == "deflection"
    assert {p["rule"] for p in r["presses"]} <= {"deflection", "force_limit", "floor"}


def test_over_drilled_is_reported_as_failed(tmp_path: Path) -> None:
    r = trial("over-drilled", 1, tmp_path)
    assert r["successful"] is False and r["membrane_damaged"] is True
    assert "| × |" in (tmp_path / "over-drilled" / "report.md").read_text()


def test_crack_ends_stopped_for_a_manual_check_through_the_cli(tmp_path: Path) -> None:
    cfg = tmp_path / "lean.toml"
    cfg.write_text("[touch_off]\nring_points = 4\n")
    out = subprocess.run(
        [sys.executable, "-m", "ards", "trial", "--scenario", "crack", "--seed", "1",
         "--config", str(cfg), "--out", str(tmp_path / "crack"), "--json", "--quiet",
         "--no-plots"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout)
    assert set(JSON_KEYS) <= set(r)
    assert r["outcome"] == "stopped_for_manual_check"
    assert any("crack" in e for e in r["world_events"])
    assert r["palpation_rounds"] == 0
    # the log replays: it is an LCM event log holding every channel
    import lcm

    names = {ev.channel for ev in lcm.EventLog(r["log"], "r")}
    assert {"FORCE", "ARM_STATE", "ARM_COMMAND", "DEFLECTION", "WORKFLOW"} <= names
