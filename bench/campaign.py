"""Benchmark of ``ards campaign``'s engine: trials per hour with each executor, and the engine's
overhead per trial.

For each executor (the local process pool, a Dask LocalCluster) it prints:

* ``trials_per_hour``: real simulated trials (population eggs, capped at ``--max-sim-time``
  simulated seconds, no plots) through the whole engine: executor, retries, the SQLite store;
* ``overhead_ms_per_trial``: the same engine, store and executor running an instant trial
  function (``--overhead-trials`` of them): submit, pickle, run in a worker, return, one row
  committed; what a campaign costs on top of its trials;
* ``startup_s``: starting the executor (the pool's workers, or the cluster).

    .venv/bin/python bench/campaign.py                         # 4 trials of 20 s, 2 workers
    .venv/bin/python bench/campaign.py --max-sim-time 8000 --trials 12 --json   # whole trials

The trials' length sets the rate: a capped trial is mostly start-up (vision process, models),
a whole one (~2000 s simulated) mostly simulation. It prints figures; it asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ards.campaign.engine import run_campaign
from ards.campaign.executors import make_executor
from ards.campaign.plan import TrialJob, single_plan
from ards.campaign.store import StoreWriter
from ards.campaign.worker import run_job


def instant_trial(job: TrialJob) -> dict[str, Any]:
    """A trial that does nothing: what is left is the engine's own cost."""
    result = {"scenario": job.scenario, "seed": job.seed, "index": job.index, "outcome": "done"}
    return {"result": result, "code_version": "bench", "worker": str(os.getpid())}


def one_run(executor: str, jobs: int, trials: int, max_sim_time: float, fn: Any) -> dict:
    with tempfile.TemporaryDirectory(prefix="ards-bench-campaign-") as tmp:
        plan = single_plan(
            seed=0, trials=trials, config=None, out=tmp, max_sim_time_s=max_sim_time, plots=False
        )
        t0 = time.perf_counter()
        ex = make_executor(executor, jobs=jobs)
        startup = time.perf_counter() - t0
        store = StoreWriter.create(plan)
        try:
            t1 = time.perf_counter()
            tally = run_campaign(plan, store, ex, trial_fn=fn, poll_s=0.05)
            wall = time.perf_counter() - t1
        finally:
            store.close()
            ex.close()
    return {"startup_s": round(startup, 2), "wall_s": round(wall, 2), "failed": tally.failed}


def bench(executor: str, args: argparse.Namespace) -> dict[str, Any]:
    real = one_run(executor, args.jobs, args.trials, args.max_sim_time, run_job)
    instant = one_run(executor, args.jobs, args.overhead_trials, 1.0, instant_trial)
    return {
        "executor": executor,
        "jobs": args.jobs,
        "trials": args.trials,
        "max_sim_time_s": args.max_sim_time,
        "startup_s": real["startup_s"],
        "wall_s": real["wall_s"],
        "failed": real["failed"],
        "trials_per_hour": round(3600 * args.trials / real["wall_s"], 1),
        "wall_s_per_trial_per_worker": round(real["wall_s"] * args.jobs / args.trials, 2),
        "overhead_trials": args.overhead_trials,
        "overhead_ms_per_trial": round(1e3 * instant["wall_s"] / args.overhead_trials, 1),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--executor", action="append", choices=("pool", "dask"), help="(both)")
    ap.add_argument("--jobs", type=int, default=2, help="workers (default 2)")
    ap.add_argument("--trials", type=int, default=4, help="real trials per executor (4)")
    ap.add_argument("--max-sim-time", type=float, default=20.0, help="simulated s a trial (20)")
    ap.add_argument("--overhead-trials", type=int, default=40, help="instant trials (40)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()
    if min(args.jobs, args.trials, args.overhead_trials) < 1 or args.max_sim_time < 1:
        print("bench/campaign.py: --jobs, --trials, --overhead-trials >= 1 and --max-sim-time >= 1",
              file=sys.stderr)  # fmt: skip
        return 2
    results = [bench(e, args) for e in (args.executor or ["pool", "dask"])]
    load = os.getloadavg()
    doc = {"results": results, "loadavg_1_5_15": [round(x, 1) for x in load]}
    if args.json:
        print(json.dumps(doc))
        return 0
    print(f"load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} on {os.cpu_count()} cores")
    for r in results:
        print(
            f"{r['executor']:>5} x{r['jobs']}: {r['trials_per_hour']:.0f} trials/h "
            f"({r['trials']} trials of {r['max_sim_time_s']:.0f} s simulated in {r['wall_s']:.0f} s"
            f", {r['wall_s_per_trial_per_worker']:.1f} s per trial per worker; start-up "
            f"{r['startup_s']:.1f} s); engine overhead {r['overhead_ms_per_trial']:.1f} ms/trial "
            f"({r['overhead_trials']} instant trials)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
