"""Skull scenarios end to end in the lockstep runtime, with the outcomes they must reach (the
egg's are tests/test_trial_scenarios.py). The skull profile, 4 touch-off points a ring (a shorter
baseline), both decision rules where they differ:

* detachable and stiff-free (a free flap held by the dura): the stiffness rule calls it free in
  the first round, long before 0.40 N; the paper's rule never sees 0.12 mm on the stiff dura.
* single-bridge: the flap moves with its rim while the bridge holds (attached), and comes free
  after repeat drilling, with the dura intact.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from ards.runtime.lockstep import LockstepConfig
from ards.runtime.trial import run_trial
from ards.workflow import load_profile

from sim_devices import profiles

pytestmark = pytest.mark.slow


def _run(tmp_path: Path, scenario: str, seed: int, strategy: str, cap_s: float = 3000.0):
    cfg = load_profile("mouse-skull")
    cfg.touch_off.ring_points = 4
    cfg.palpation.strategy = strategy
    return run_trial(
        scenario,
        seed,
        tmp_path / f"{scenario}-{strategy}",
        config=cfg,
        runtime=LockstepConfig(max_sim_time_s=cap_s),
        plots=False,
        world_config=profiles.load("mouse-skull"),
    )


@pytest.mark.parametrize("scenario", ["detachable", "stiff-free"])
def test_a_free_flap_on_the_dura_is_called_free_in_the_first_round(
    tmp_path: Path, scenario: str
) -> None:
    r = _run(tmp_path, scenario, 1, "stiffness")
    assert (r["outcome"], r["successful"], r["detachable"]) == ("done", True, True)
    assert r["palpation_rounds"] == 1 and r["dura_damaged"] is False
    assert r["max_palpation_force_n"] < 0.15  # decided long before the 0.40 N limit
    assert all(p["rule"] == "stiffness" and p["result"] == "detachable" for p in r["presses"])


def test_the_papers_rule_does_not_see_a_free_flap_on_stiff_dura(tmp_path: Path) -> None:
    r = _run(tmp_path, "stiff-free", 1, "deflection", cap_s=300.0)
    first = [p for p in r["presses"] if p["round"] == 1]
    assert len(first) == 4
    assert all(p["result"] == "non_detachable" for p in first)
    assert max(p["peak_force_n"] for p in first) > 0.35  # each went to the force limit


def test_a_single_bridge_holds_with_its_rim_then_comes_free_after_repeat_drilling(
    tmp_path: Path,
) -> None:
    r = _run(tmp_path, "single-bridge", 1, "stiffness")
    first = [p for p in r["presses"] if p["round"] == 1]
    assert sum(p["result"] == "non_detachable" for p in first) >= 2  # attached while held
    assert any(p["decided_by"] == "flap" for p in first)  # by the flap against its rim
    assert r["palpation_rounds"] >= 2
    assert (r["outcome"], r["successful"]) == ("done", True)
    assert r["dura_damaged"] is False


@pytest.mark.parametrize("scenario", ["near-complete-attached", "deflecting-attached"])
def test_an_attached_flap_is_judged_attached_by_its_rim_in_the_first_round(
    tmp_path: Path, scenario: str
) -> None:
    """Pre-drilled to ~85 %, the flap held by 3-5 bridges (deflecting-attached: in the softest
    bone around it and on the softest dura, where the tip feels it as soft as a free flap). The
    first round must find it attached, from the flap against its rim, before 0.40 N. (What comes
    after is not asserted: on a pre-drilled skull the repeat drilling does not reach the bridges,
    docs/specimens.md.)"""
    r = _run(tmp_path, scenario, 1, "stiffness", cap_s=600.0)
    first = [p for p in r["presses"] if p["round"] == 1]
    assert len(first) == 4
    attached = [p for p in first if p["result"] == "non_detachable"]
    assert len(attached) >= 3  # the flap is not called free
    assert any(p["decided_by"] == "flap" for p in attached)
    assert all(p["peak_force_n"] < 0.40 for p in attached if p["decided_by"] == "flap")
