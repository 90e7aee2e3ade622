"""Mouse skulls end to end: ``--specimen`` on ``ards trial`` and ``ards campaign`` (both
profiles chosen), the campaign table's skull rows beside the group's mouse results, and a skull
trial through the whole lockstep chain.

The lockstep trial uses docs/examples/skull-renders-today.toml over the skull profile: today's
stereo renderer refuses the profile's realistic dome (issue 16's render part removes that)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from ards.campaign.plan import Cell, single_plan
from ards.campaign.report import campaign_markdown, cell_figures
from ards.campaign.results import CellResults, TrialRow
from ards.config import read_toml
from ards.runtime.lockstep import LockstepConfig
from ards.runtime.trial import run_trial
from ards.workflow import load_profile

from sim_devices import profiles

ROOT = Path(__file__).resolve().parents[1]
RENDERS_TODAY = ROOT / "docs" / "examples" / "skull-renders-today.toml"


def test_a_skull_campaign_plans_both_profiles(tmp_path: Path) -> None:
    plan = single_plan(seed=0, trials=2, config=None, out=tmp_path, specimen="mouse-skull")
    (cell,) = plan.cells
    assert cell.specimen == "mouse-skull" and cell.population == "mouse-skull"
    assert cell.world["specimen"]["path_radius_mm"] == 2.0
    assert cell.workflow["planner"]["radius_mm"] == 2.0
    egg = single_plan(seed=0, trials=2, config=None, out=tmp_path).cells[0]
    assert egg.specimen == "egg"
    assert egg.workflow["planner"]["radius_mm"] == 4.0
    assert plan.config_hash(cell) != plan.config_hash(egg)


def _row(cell: Cell, i: int, **result) -> TrialRow:
    base = {
        "scenario": "population",
        "seed": i,
        "outcome": "done",
        "successful": True,
        "detachable": True,
        "total_time_s": 900.0,
        "palpation_time_s": 200.0,
        "palpation_share": 0.22,
        "max_palpation_force_n": 0.3,
        "dura_damaged": False,
    }
    base.update(result)
    return TrialRow(
        f"k{i}", cell.name, "default", cell.population, i, i, "population", cell.specimen,
        "deflection", "h", "ok", "done", None, 1, base, None, None, None, 0.0,
    )  # fmt: skip


def test_the_skull_table_has_dura_and_the_mouse_anchors(tmp_path: Path) -> None:
    plan = single_plan(seed=0, trials=3, config=None, out=tmp_path, specimen="mouse-skull")
    (cell,) = plan.cells
    rows = [_row(cell, 1), _row(cell, 2, dura_damaged=True, successful=False), _row(cell, 3)]
    res = CellResults(cell, rows)
    f = cell_figures(res)
    assert (f["dura_damaged_count"], f["dura_damaged_known"]) == (1, 3)
    md = campaign_markdown(plan, [res])
    assert "| dura damaged | 33.3 % [" in md
    assert "force-aware ARDS, mice (arXiv 2406.14135) (20 trials)" in md
    assert "70.0 % [" in md  # 14 of 20, with its interval
    assert "85.7 %" in md and "126 s" in md  # milling: 2.1 min
    assert "558 s" in md  # 9.3 min
    assert "the paper" not in md  # the egg's figures are not the skull's anchors
    egg = single_plan(seed=0, trials=1, config=None, out=tmp_path).cells[0]
    md = campaign_markdown(plan, [CellResults(egg, [_row(egg, 1)])])
    assert "dura damaged" not in md and "the paper" in md


def test_the_cli_refuses_a_bad_specimen_in_one_line(tmp_path: Path) -> None:
    for cmd in (
        ["trial", "--specimen", "rat"],
        ["campaign", "--specimen", "rat", "--out", str(tmp_path / "c")],
    ):
        p = subprocess.run(
            [sys.executable, "-m", "ards", *cmd], capture_output=True, text=True, timeout=60
        )
        assert p.returncode != 0 and "--specimen" in p.stderr and "rat" in p.stderr
    bad = tmp_path / "w.toml"
    bad.write_text("[flap]\nyoung_mpa = 'soft'\n")
    p = subprocess.run(
        [sys.executable, "-m", "ards", "trial", "--specimen", "mouse-skull", "--world-config",
         str(bad), "--out", str(tmp_path / "t")],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert p.returncode != 0
    assert "flap.young_mpa = 'soft'" in p.stderr and len(p.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_a_skull_trial_runs_end_to_end_in_the_lockstep_runtime(tmp_path: Path) -> None:
    """The whole chain on a skull (touch-off on the dome, the 2 mm path, presses on the dura,
    the scorer's dura and brain verdicts, the report), capped at 400 simulated seconds: one
    palpation round and the repeat drilling after it. (A whole trial of this free flap on soft
    dura, seed 16, aborted after 8 rounds on 2026-12-17: the detector's dD on the 2 mm window
    reads ~2/3 of the flap's deflection, docs/specimens.md; it takes ~7 min.)"""
    world = profiles.load("mouse-skull", read_toml(RENDERS_TODAY), str(RENDERS_TODAY))
    cfg = load_profile("mouse-skull")
    cfg.touch_off.ring_points = 4  # a shorter baseline, as the egg's scenario tests
    r = run_trial(
        "detachable",
        16,
        tmp_path / "t",
        config=cfg,
        runtime=LockstepConfig(max_sim_time_s=400.0),
        plots=False,
        world_config=world,
    )
    assert r["specimen"] == "mouse-skull" and r["detachable"] is True
    assert r["palpation_rounds"] >= 1 and r["palpation_time_s"] > 0
    assert r["dura_damaged"] in (True, False) and r["brain_compressed"] is False
    assert r["max_palpation_force_n"] <= 0.46  # the press limit, one control period late
    assert r["max_touch_force_n"] < 0.15  # the touch-off on the skull's dome
    assert "Specimen mouse-skull: dura damaged" in (tmp_path / "t" / "report.md").read_text()
