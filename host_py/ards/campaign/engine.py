"""Runs a plan's missing trials on an executor and records each in the store as it finishes.

A failed call (the trial raised, or its worker died) is submitted again once; a trial that fails
twice is recorded as an error with the last reason, never dropped. At most ``slots()`` trials are
in flight, so killing the client loses those and nothing else.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from ards.campaign.executors import Executor, TrialFn
from ards.campaign.plan import Plan, TrialJob
from ards.campaign.store import StoreWriter
from ards.campaign.worker import run_job

MAX_ATTEMPTS = 2  # the first run and one retry


@dataclass
class Tally:
    total: int  # trials in the plan
    done: int = 0  # recorded (ok or error), including those found in the store at the start
    running: int = 0
    failed: int = 0  # recorded as errors
    retried: int = 0
    started_at: float = field(default_factory=time.monotonic)


@dataclass
class Finished:
    job: TrialJob
    result: dict[str, Any]
    error: str | None
    attempts: int


def run_campaign(
    plan: Plan,
    store: StoreWriter,
    executor: Executor,
    *,
    done_keys: set[str] | None = None,
    trial_fn: TrialFn = run_job,
    on_update: Callable[[Tally, Finished | None], None] | None = None,
    poll_s: float = 0.5,
) -> Tally:
    """Run every job of ``plan`` whose key is not in ``done_keys``; returns the final tally."""
    done_keys = done_keys or set()
    jobs = plan.jobs()
    todo = deque(j for j in jobs if j.key not in done_keys)
    tally = Tally(total=len(jobs), done=len(jobs) - len(todo))
    attempts: dict[str, int] = {}
    inflight: dict[Any, TrialJob] = {}
    notify = on_update or (lambda t, f: None)
    notify(tally, None)
    while todo or inflight:
        while todo and len(inflight) < executor.slots():
            job = todo.popleft()
            attempts[job.key] = attempts.get(job.key, 0) + 1
            inflight[executor.submit(trial_fn, job)] = job
        tally.running = len(inflight)
        finished = executor.wait(list(inflight), timeout=poll_s)
        for d in finished:
            job = inflight.pop(d.handle)
            n = attempts[job.key]
            if d.error is None:
                assert d.value is not None
                result = d.value["result"]
                store.record(
                    job,
                    result,
                    attempts=n,
                    code_version=d.value.get("code_version"),
                    worker=d.value.get("worker"),
                    report_dir=d.value.get("report_dir"),
                )
                fin = Finished(job, result, None, n)
            elif n < MAX_ATTEMPTS:
                todo.appendleft(job)  # again, first in line
                tally.retried += 1
                notify(tally, None)
                continue
            else:
                result = {
                    "scenario": job.scenario,
                    "seed": job.seed,
                    "index": job.index,
                    "outcome": "error",
                    "error": d.error,
                }
                store.record(job, result, attempts=n, error=d.error)
                tally.failed += 1
                fin = Finished(job, result, d.error, n)
            tally.done += 1
            tally.running = len(inflight)
            notify(tally, fin)
        if not finished:
            notify(tally, None)
    tally.running = 0
    return tally
