"""Whole simulated trials with ``palpation.strategy = "stiffness"`` (the online stiffness
estimator decides the press; every safety check of the press kept): the outcomes the eggs must
reach. The default strategy's outcomes are test_trial_scenarios.py's, unchanged."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from ards.runtime.lockstep import LockstepConfig
from ards.runtime.trial import run_trial
from ards.workflow import load_config

pytestmark = pytest.mark.slow

# The goal for eggs: an attached flap recognised long before the 0.40 N limit.
ATTACHED_PEAK_N = 0.20


def trial(scenario: str, seed: int, tmp: Path) -> tuple[dict, list[dict]]:
    cfg = load_config(None)
    cfg.touch_off.ring_points = 4  # a shorter baseline, as test_trial_scenarios.py
    cfg.palpation.strategy = "stiffness"
    obj = run_trial(
        scenario,
        seed,
        tmp / scenario,
        config=cfg,
        runtime=LockstepConfig(max_sim_time_s=3000.0),
        plots=False,
    )
    assert obj["strategy"] == "stiffness"
    presses = json.loads((tmp / scenario / "presses.json").read_text())
    assert len(presses) == len(obj["presses"]) >= 4
    # Whatever decided, the press's safety held: the force limit is never passed.
    assert all(p["peak_force_n"] <= 0.40 + 0.06 for p in presses)
    return obj, presses


def test_near_complete_attached_is_decided_attached_below_the_goal_force(tmp_path: Path) -> None:
    r, presses = trial("near-complete-attached", 1, tmp_path)
    first = [p for p in presses if p["round"] == 1]
    assert all(p["result"] == "non_detachable" for p in first)
    assert all(p["rule"] == "stiffness" and p["stiffness_state"] == "attached" for p in first)
    assert all(p["peak_force_n"] <= ATTACHED_PEAK_N for p in first)
    assert all(p["k_tip_n_mm"] > 8.0 and p["confidence"] >= 0.99 for p in first)
    # The decision point lies on the press's samples, before its peak.
    assert all(p["decision"]["force_n"] <= p["peak_force_n"] for p in first)
    assert r["repeat_drilling_rounds"] >= 1
    assert r["outcome"] == "done" and r["successful"] is True
    assert not r["membrane_damaged"]


def test_detachable_is_decided_detachable(tmp_path: Path) -> None:
    r, presses = trial("detachable", 2, tmp_path)
    assert r["outcome"] == "done" and r["palpation_rounds"] == 1
    assert r["detachable"] is True and r["successful"] is True
    assert sum(p["result"] == "detachable" for p in presses) >= 3
    # Free before the paper's 0.12 mm rule fired, by the stiffness.
    assert sum(p["rule"] == "stiffness" for p in presses) >= 3


def test_single_bridge_ends_safe_without_membrane_damage(tmp_path: Path) -> None:
    """One bridge holds the flap: presses away from it hinge (free), the one at it is stiff.
    Whatever the physics makes of it, the trial must end done, without damage."""
    r, presses = trial("single-bridge", 1, tmp_path)
    assert r["outcome"] == "done" and r["successful"] is True
    assert not r["membrane_damaged"]
    attached = [p for p in presses if p["result"] == "non_detachable"]
    assert all(p["peak_force_n"] <= ATTACHED_PEAK_N for p in attached if p["rule"] == "stiffness")
