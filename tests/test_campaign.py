"""``ards campaign``'s parts without whole trials: the sweep file, the plan, the SQLite store, and
the engine's retry and error recording on the process pool (with instant trial functions from
``campaign_fakes``). Whole trials on both executors: ``test_campaign_run.py``."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import campaign_fakes
import pytest
from ards.campaign.engine import run_campaign
from ards.campaign.executors import LocalPool
from ards.campaign.plan import Plan, plan_from_sweep, single_plan
from ards.campaign.report import campaign_markdown
from ards.campaign.results import StoreReader
from ards.campaign.store import STORE_NAME, StoreExists, StoreWriter
from ards.cli import run
from ards.config import ConfigError

SWEEP = """
[campaign]
title = "press force x shell"
max_sim_time_s = 60.0

[params.paper]
[params.soft]
palpation.force_limit_n = 0.30

[populations.eggs]
seed = 3
trials = 2

[populations.thick]
seeds = [11, 12, 13]
world.eggs.thickness_mean_mm = [0.38, 0.39]
world.eggs.thickness_max_mm = 0.42
"""


def write(tmp: Path, text: str) -> Path:
    p = tmp / "sweep.toml"
    p.write_text(text)
    return p


def test_a_sweep_is_every_parameter_set_on_every_population(tmp_path: Path) -> None:
    plan = plan_from_sweep(write(tmp_path, SWEEP), config=None, out=tmp_path / "c")
    names = [c.name for c in plan.cells]
    assert names == ["paper / eggs", "soft / eggs", "paper / thick", "soft / thick"]
    assert plan.title == "press force x shell" and plan.max_sim_time_s == 60.0
    cells = {(c.param_set, c.population): c for c in plan.cells}
    assert cells["soft", "thick"].workflow["palpation"]["force_limit_n"] == 0.30
    assert cells["paper", "thick"].workflow["palpation"]["force_limit_n"] == 0.40
    assert cells["paper", "thick"].world["eggs"]["thickness_mean_mm"] == (0.38, 0.39)
    assert cells["paper", "thick"].seeds == [11, 12, 13]
    # seed + trials draw the eggs exactly as `ards campaign --seed 3 --trials 2` does
    assert (
        cells["paper", "eggs"].seeds
        == single_plan(seed=3, trials=2, config=None, out="x").cells[0].seeds
    )
    jobs = plan.jobs()
    assert len(jobs) == 2 * 2 + 2 * 3 and len({j.key for j in jobs}) == len(jobs)
    assert len({j.config_hash for j in jobs}) == 4  # one config per cell
    assert all(j.specimen == "egg" and j.strategy == "deflection" for j in jobs)
    # the plan survives the store: same jobs, same hashes
    again = Plan.from_json(plan.to_json())
    assert [(j.key, j.config_hash, j.out) for j in again.jobs()] == [
        (j.key, j.config_hash, j.out) for j in jobs
    ]


def test_a_sweep_on_a_specimen_overrides_its_two_profiles(tmp_path: Path) -> None:
    sweep = write(
        tmp_path,
        '[params.deflection]\n[params.stiffness]\npalpation.strategy = "stiffness"\n'
        "[populations.skulls]\nseed = 0\ntrials = 2\n"
        "[populations.thin]\nseeds = [4]\nworld.eggs.thickness_min_mm = 0.12\n",
    )
    plan = plan_from_sweep(sweep, config=None, out=tmp_path / "c", specimen="mouse-skull")
    assert {c.specimen for c in plan.cells} == {"mouse-skull"}
    cells = {(c.param_set, c.population): c for c in plan.cells}
    skull = cells["stiffness", "skulls"]
    assert skull.strategy == "stiffness"
    assert skull.workflow["planner"]["radius_mm"] == 2.0  # the skull's workflow profile
    assert skull.workflow["palpation"]["rim_width_mm"] > 0
    assert skull.world["specimen"]["look"] == "bone"  # the skull's world profile
    assert cells["deflection", "thin"].world["eggs"]["thickness_min_mm"] == 0.12
    assert all(j.specimen == "mouse-skull" for j in plan.jobs())


def test_strategy_overrides_every_cell_and_names_it_in_the_store(tmp_path: Path) -> None:
    sweep = write(tmp_path, SWEEP + '\n[params.stiff]\npalpation.strategy = "stiffness"\n')
    plan = plan_from_sweep(sweep, config=None, out=tmp_path / "c")
    strategies = {c.param_set: c.strategy for c in plan.cells}
    assert strategies == {"paper": "deflection", "soft": "deflection", "stiff": "stiffness"}
    assert all(c.workflow["palpation"]["strategy"] == c.strategy for c in plan.cells)
    forced = plan_from_sweep(sweep, config=None, out=tmp_path / "d", strategy="stiffness")
    assert {c.strategy for c in forced.cells} == {"stiffness"}
    assert {c.workflow["palpation"]["strategy"] for c in forced.cells} == {"stiffness"}
    one = single_plan(seed=0, trials=1, config=None, out="x", strategy="stiffness")
    assert one.cells[0].strategy == "stiffness" and one.jobs()[0].strategy == "stiffness"
    assert one.cells[0].workflow["palpation"]["strategy"] == "stiffness"
    # a different rule is a different config: its own hash
    base = single_plan(seed=0, trials=1, config=None, out="x")
    assert base.jobs()[0].config_hash != one.jobs()[0].config_hash


@pytest.mark.parametrize(
    "text, message",
    [
        (
            "[params.soft]\npalpation.force_limit_n = -1\n",
            "params.soft.palpation.force_limit_n = -1",
        ),
        ("[params.soft]\npalpation.nope = 1\n", "params.soft.palpation.nope = 1: unknown setting"),
        (
            "[populations.thin]\nworld.eggs.thickness_min_mm = 'x'\n",
            "populations.thin.world.eggs.thickness_min_mm = 'x': expected float",
        ),
        ("[populations.p]\ntrials = 0\n", "populations.p.trials = 0: must be >= 1"),
        ("[populations.p]\nseeds = [1]\ntrials = 3\n", "populations.p.seeds = [1]: give seeds"),
        ("[populations.p]\nscenario = 'moon'\n", "populations.p.scenario = 'moon': one of fresh"),
        ("[populations.p]\ncolour = 'red'\n", "populations.p.colour = 'red': unknown setting"),
        ("[populations.'a b']\n", "populations.'a b': a name is letters"),
        ("[campaign]\nmax_sim_time_s = 0\n", "campaign.max_sim_time_s = 0.0: must be > 0"),
        ("[sweeps]\n", "sweeps = {}: unknown section"),
        ("[params\n", "not valid TOML"),
    ],
)
def test_bad_sweep_fields_are_named_with_their_value(
    tmp_path: Path, text: str, message: str
) -> None:
    with pytest.raises(ConfigError) as exc:
        plan_from_sweep(write(tmp_path, text), config=None, out=tmp_path / "c")
    assert message in str(exc.value)
    assert str(write(tmp_path, text)) in str(exc.value)  # and the file


def test_the_cli_refuses_bad_input_in_one_line(tmp_path: Path, capsys) -> None:
    bad = write(tmp_path, "[params.soft]\npalpation.force_limit_n = -1\n")
    store_dir = tmp_path / "c"
    StoreWriter.create(single_plan(seed=0, trials=1, config=None, out=store_dir)).close()
    cases = [
        (["--sweep", str(bad)], "params.soft.palpation.force_limit_n = -1"),
        (["--sweep", str(bad), "--trials", "3"], "drop --trials"),
        (["--resume", str(store_dir), "--trials", "3"], "--trials: --resume"),
        (["--resume", str(tmp_path / "none")], "no campaign store"),
        (["--out", str(store_dir)], "already holds a campaign: --resume"),
        (["--scheduler", "tcp://h:8786", "--executor", "pool"], "needs --executor dask"),
        (["--max-sim-time", "0"], "--max-sim-time 0.0: must be >= 1"),
    ]
    for argv, message in cases:
        assert run(["campaign", *argv]) == 2, argv
        err = capsys.readouterr().err.strip()
        assert message in err and "\n" not in err, (argv, err)


def test_the_store_keeps_each_row_and_the_plan(tmp_path: Path) -> None:
    plan = single_plan(seed=0, trials=3, config=None, out=tmp_path / "c")
    store = StoreWriter.create(plan)
    jobs = plan.jobs()
    store.record(jobs[1], {"outcome": "done", "seed": jobs[1].seed}, attempts=1, code_version="v")
    store.record(jobs[0], {"outcome": "error"}, attempts=2, error="RuntimeError: x")
    with pytest.raises(StoreExists):
        StoreWriter.create(plan)
    # a second connection (another process would do the same) sees both rows at once: each
    # row is committed when recorded, in WAL mode
    conn = sqlite3.connect(tmp_path / "c" / STORE_NAME)
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    conn.close()
    with StoreReader(tmp_path / "c") as reader:
        assert reader.plan().to_json() == plan.to_json()
        assert reader.finished_keys() == {jobs[0].key, jobs[1].key}
        (cell,) = reader.by_cell()
    assert [r.index for r in cell.rows] == [1, 2]
    err, ok = cell.rows
    assert (err.status, err.error, err.attempts) == ("error", "RuntimeError: x", 2)
    assert (ok.status, ok.outcome, ok.code_version, ok.specimen, ok.strategy) == (
        "ok", "done", "v", "egg", "deflection",
    )  # fmt: skip
    assert ok.config_hash == plan.config_hash(plan.cells[0])
    store.close()


@pytest.fixture(scope="module")
def pool():
    p = LocalPool(2)
    yield p
    p.close()


def engine_run(tmp: Path, pool: LocalPool, fn, trials: int = 3, done_keys=None) -> list:
    plan = single_plan(seed=0, trials=trials, config=None, out=tmp / "c")
    try:
        store = StoreWriter.create(plan)
    except StoreExists:
        store = StoreWriter.open(tmp / "c")
    tally = run_campaign(plan, store, pool, done_keys=done_keys, trial_fn=fn, poll_s=0.05)
    store.close()
    with StoreReader(tmp / "c") as reader:
        (cell,) = reader.by_cell()
    return tally, cell


def test_a_trial_that_fails_twice_is_recorded_with_its_error(tmp_path: Path, pool) -> None:
    tally, cell = engine_run(tmp_path, pool, campaign_fakes.second_fails)
    assert (tally.done, tally.failed, tally.retried) == (3, 1, 1)
    assert [r.status for r in cell.rows] == ["ok", "error", "ok"]
    bad = cell.rows[1]
    assert bad.attempts == 2
    assert bad.error == f"RuntimeError: no egg for seed {bad.seed}"
    md = campaign_markdown(single_plan(seed=0, trials=3, config=None, out="x"), [cell])
    assert f"- trial 2 (seed {bad.seed}): error after 2 attempts: RuntimeError" in md
    assert "| this campaign (2 trials) |" in md  # the ratios are over the trials that ran


def test_a_worker_that_dies_is_retried_once(tmp_path: Path, pool) -> None:
    tally, cell = engine_run(tmp_path, pool, campaign_fakes.dies_once)
    assert (tally.done, tally.failed, tally.retried) == (3, 0, 1)
    assert [(r.status, r.attempts) for r in cell.rows] == [("ok", 2), ("ok", 1), ("ok", 1)]
    # a worker that dies on every attempt: recorded as an error, the others still run
    tally, cell = engine_run(tmp_path / "b", pool, campaign_fakes.always_dies, trials=1)
    (row,) = cell.rows
    assert (row.status, row.attempts) == ("error", 2)
    assert row.error == "worker died (exit code -9)"


def test_a_resume_runs_only_what_is_missing(tmp_path: Path, pool) -> None:
    plan = single_plan(seed=0, trials=3, config=None, out=tmp_path / "c")
    store = StoreWriter.create(plan)
    first = plan.jobs()[0]
    store.record(first, {"outcome": "done", "seed": first.seed, "total_time_s": 7.0}, attempts=1)
    store.close()
    tally, cell = engine_run(tmp_path, pool, campaign_fakes.instant, done_keys={first.key})
    assert tally.done == 3 and tally.total == 3
    assert cell.rows[0].result["total_time_s"] == 7.0  # kept, not run again
    assert [r.result["total_time_s"] for r in cell.rows[1:]] == [1002.0, 1003.0]


def test_compare_puts_finished_campaigns_side_by_side(tmp_path: Path, pool, capsys) -> None:
    engine_run(tmp_path / "a", pool, campaign_fakes.instant, trials=2)
    sweep = write(tmp_path, SWEEP)
    plan = plan_from_sweep(sweep, config=None, out=tmp_path / "b")
    store = StoreWriter.create(plan)
    for job in plan.jobs()[:2]:  # the first cell's trials only
        store.record(job, {"outcome": "done", "seed": job.seed, "total_time_s": 5.0}, attempts=1)
    store.close()
    a, b = str(tmp_path / "a" / "c"), str(tmp_path / "b")
    assert run(["campaign", "--compare", a, f"{b}:paper / eggs", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert list(doc["cells"]) == ["c", "b: paper / eggs"]
    assert doc["cells"]["c"]["trials"] == 2 and doc["cells"]["b: paper / eggs"]["trials"] == 2
    assert run(["campaign", "--compare", a]) == 0
    assert "| c (2 trials) |" in capsys.readouterr().out
    assert run(["campaign", "--compare", f"{b}:nope"]) == 2
    err = capsys.readouterr().err
    assert "--compare" in err and "'nope'" in err and "paper / eggs" in err
    assert run(["campaign", "--compare", a, "--trials", "3"]) == 2
    assert "--trials" in capsys.readouterr().err


def test_the_example_sweep_is_valid() -> None:
    example = Path(__file__).resolve().parent.parent / "docs" / "examples" / "sweep.toml"
    plan = plan_from_sweep(example, config=None, out="out/x")
    assert len(plan.cells) == 6 and len(plan.jobs()) == 72
    thin = next(c for c in plan.cells if c.population == "thin")
    assert thin.world["eggs"]["thickness_max_mm"] == 0.33


def test_a_worker_that_cannot_write_the_asked_directory_writes_its_own(
    tmp_path: Path, monkeypatch
) -> None:
    from ards.campaign.worker import report_dir

    job = single_plan(seed=0, trials=1, config=None, out=tmp_path / "c").jobs()[0]
    assert report_dir(job) == Path(job.out)
    monkeypatch.setenv("ARDS_CAMPAIGN_WORKDIR", str(tmp_path / "w"))
    away = single_plan(seed=0, trials=1, config=None, out="/proc/ards-no-such-dir").jobs()[0]
    got = report_dir(away)
    assert got.parent == tmp_path / "w" / "ards-campaign" / away.plan_id
    assert got.name == "default--eggs--001" and got.parent.is_dir()
