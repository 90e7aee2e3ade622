"""Trial functions for the campaign engine's tests: instant, with the failures the engine must
handle (a trial that raises, a worker that dies). Module-level, so worker processes import them
by name; the real trial is ``ards.campaign.worker.run_job``."""

from __future__ import annotations

import os
import signal
from pathlib import Path
from typing import Any

from ards.campaign.plan import TrialJob


def instant(job: TrialJob) -> dict[str, Any]:
    ok = job.seed % 2 == 0
    result = {
        "scenario": job.scenario,
        "seed": job.seed,
        "index": job.index,
        "outcome": "done",
        "successful": ok,
        "detachable": True,
        "total_time_s": 1000.0 + job.index,
        "palpation_time_s": 250.0,
        "palpation_share": 250.0 / (1000.0 + job.index),
    }
    return {"result": result, "code_version": "test", "worker": f"test:{os.getpid()}"}


def second_fails(job: TrialJob) -> dict[str, Any]:
    """The second trial of every cell raises, every time it runs."""
    if job.index == 2:
        raise RuntimeError(f"no egg for seed {job.seed}")
    return instant(job)


def dies_once(job: TrialJob) -> dict[str, Any]:
    """The worker running the first trial dies (SIGKILL) the first time; the retry succeeds."""
    marker = Path(job.out) / "attempted"
    if job.index == 1 and not marker.exists():
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return instant(job)


def always_dies(job: TrialJob) -> dict[str, Any]:
    os.kill(os.getpid(), signal.SIGKILL)
    return instant(job)  # not reached
