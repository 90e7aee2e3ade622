"""Whole ``ards campaign`` runs of real (short) trials: a Dask LocalCluster gives the process
pool's per-trial results, also when a worker is killed mid-trial and its trial retried; a client
killed with SIGKILL mid-campaign resumes to the table an uninterrupted run gives.

Trials stop at a few simulated seconds (the baseline, touch-off begun): the whole chain runs
(world, sampler, vision process, supervisor, scorer, report) and the results still differ from
egg to egg, at a few seconds of wall time each. One LocalCluster serves the module (its start
costs more than a trial on this machine); the CLI reaches it with ``--scheduler``.

They take 1-2 minutes on a quiet 2-core host and about 5 under the load of several engineers, so
they run when ``ARDS_CAMPAIGN_RUN=1`` is set (`make test-campaign`); the engine's retries, error
rows and resume are also tested in the default suite, with instant trials (test_campaign.py).
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import ards
import pytest
from ards.campaign.executors import DaskExecutor
from ards.campaign.results import StoreReader
from ards.campaign.store import STORE_NAME
from ards.cli import run

pytestmark = [
    pytest.mark.slow,
    pytest.mark.campaign,
    pytest.mark.skipif(
        os.environ.get("ARDS_CAMPAIGN_RUN") != "1",
        reason="whole campaigns on both executors take minutes: ARDS_CAMPAIGN_RUN=1 runs them",
    ),
]

PLAN_ARGS = ["--trials", "2", "--seed", "5", "--max-sim-time", "6", "--no-plots"]
# What differs between two runs of the same trial: wall time, paths, which worker, attempts,
# and the code's version (`git describe --dirty` flips if the checkout is edited meanwhile).
VOLATILE = {"wall_time_s", "phase_wall_s", "report", "log", "worker", "report_dir", "attempts"}
VOLATILE |= {"code_version"}


def stable(trial: dict) -> dict:
    return {k: v for k, v in trial.items() if k not in VOLATILE}


def campaign(out: Path, *extra: str) -> dict:
    assert run(["campaign", *PLAN_ARGS, "--out", str(out), "--quiet", *extra]) == 0
    return json.loads((out / "campaign.json").read_text())


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[Path, dict]:
    """The uninterrupted campaign on the process pool (the default executor)."""
    out = tmp_path_factory.mktemp("ref") / "c"
    return out, campaign(out, "--jobs", "2")


@pytest.fixture(scope="module")
def cluster():
    executor = DaskExecutor(jobs=2)  # a LocalCluster of 2 workers, retries left to the engine
    yield executor
    executor.close()


def test_dask_gives_the_pools_results_also_when_a_worker_dies_mid_trial(
    tmp_path: Path, reference, cluster
) -> None:
    ref_dir, ref = reference
    client = cluster.client
    killed: list[int] = []

    def kill_the_worker_running_trial_1() -> None:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            busy = [a for a, keys in client.processing().items() if any("/001-" in k for k in keys)]
            if busy and list((tmp_path / "c").glob("trial-01-*.partial-*")):  # it has started
                time.sleep(1.0)
                pid = client.run(os.getpid, workers=busy)[busy[0]]
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
                return
            time.sleep(0.1)

    killer = threading.Thread(target=kill_the_worker_running_trial_1, daemon=True)
    killer.start()
    got = campaign(tmp_path / "c", "--scheduler", cluster.client.scheduler.address)
    killer.join(5)
    assert killed, "no worker was killed"
    assert got["executor"] == "dask" and ref["executor"] == "pool"
    assert [t["attempts"] for t in got["trials"]] == [2, 1]  # trial 1 ran again, once
    assert str(killed[0]) not in got["trials"][0]["worker"]
    assert [stable(t) for t in got["trials"]] == [stable(t) for t in ref["trials"]]
    assert all(t["code_version"].startswith(ards.__version__) for t in got["trials"])
    # the trials did run and differ from egg to egg
    assert ref["trials"][0]["seed"] != ref["trials"][1]["seed"]
    assert all(t["sim_time_s"] >= 6.0 and t["vision_frames"]["other"] > 0 for t in ref["trials"])
    assert ref["trials"][0]["max_force_n"] != ref["trials"][1]["max_force_n"]
    assert (tmp_path / "c" / "campaign.md").read_text() == (ref_dir / "campaign.md").read_text()
    assert not list((tmp_path / "c").glob("*.partial-*"))  # the killed attempt's are gone


def finished(out: Path) -> int:
    if not (out / STORE_NAME).exists():
        return 0
    try:
        with StoreReader(out) as reader:
            return len(reader.finished_keys())
    except sqlite3.OperationalError:  # the client is creating it
        return 0


def test_a_client_killed_mid_campaign_resumes_to_the_same_table(
    tmp_path: Path, reference, cluster
) -> None:
    ref_dir, _ = reference
    out = tmp_path / "c"
    address = cluster.client.scheduler.address
    cmd = [sys.executable, "-m", "ards", "campaign", *PLAN_ARGS, "--scheduler", address]
    proc = subprocess.Popen(
        [*cmd, "--jobs", "1", "--quiet", "--out", str(out)],  # one trial in flight at a time
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 300
        while finished(out) < 1 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        os.kill(proc.pid, signal.SIGKILL)  # trial 1 recorded, trial 2 in flight
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    assert finished(out) == 1  # trial 1 was kept, trial 2 was lost with the client
    assert run(["campaign", "--resume", str(out), "--scheduler", address, "--quiet"]) == 0
    assert finished(out) == 2
    assert (out / "campaign.md").read_text() == (ref_dir / "campaign.md").read_text()
