"""Where a campaign's trials run: the executor interface and its two implementations.

* ``LocalPool`` (the default): worker processes on this machine, a ``pebble.ProcessPool``. The
  standard library's pool breaks whole when one worker dies (every in-flight trial fails with
  ``BrokenProcessPool``, so the one that died cannot be told apart); pebble fails only the
  trial whose worker died (``ProcessExpired``) and starts a new worker.
* ``DaskExecutor``: Dask distributed, on a scheduler (``tcp://HOST:8786``) or on a LocalCluster
  of ``jobs`` single-threaded worker processes. Its scheduler's own retries are turned off on
  the LocalCluster (``allowed_failures=0``) so that a killed worker comes back as
  ``KilledWorker`` at once and the engine's one retry is the only one.

The engine (``ards.campaign.engine``) keeps at most ``slots()`` trials in flight and retries a
failed trial once; executors only run functions and say how each call ended.
"""

from __future__ import annotations

import logging
import multiprocessing
import uuid
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED
from concurrent.futures import wait as futures_wait
from dataclasses import dataclass
from typing import Any, Protocol

from ards.campaign.plan import TrialJob

TrialFn = Callable[[TrialJob], dict[str, Any]]


@dataclass
class Done:
    """How one submitted call ended: a value, or a reason (``worker_died``: not the trial's
    own exception but the process running it vanished)."""

    handle: Any
    value: dict[str, Any] | None = None
    error: str | None = None
    worker_died: bool = False


class ExecutorLost(RuntimeError):
    """The engine itself is gone (scheduler lost): stop the campaign, resume it later."""


class Executor(Protocol):
    name: str

    def slots(self) -> int:
        """How many trials can run at once now."""
        ...

    def submit(self, fn: TrialFn, job: TrialJob) -> Any: ...

    def wait(self, handles: list[Any], timeout: float) -> list[Done]:
        """The calls among ``handles`` that have ended (may be none after ``timeout``)."""
        ...

    def close(self) -> None: ...


def _reason(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


class LocalPool:
    name = "pool"

    def __init__(self, jobs: int) -> None:
        from pebble import ProcessPool

        self.jobs = jobs
        # spawn: a clean interpreter per worker (no client threads, no inherited SQLite handle)
        self._pool = ProcessPool(max_workers=jobs, context=multiprocessing.get_context("spawn"))

    def slots(self) -> int:
        return self.jobs

    def submit(self, fn: TrialFn, job: TrialJob) -> Any:
        return self._pool.schedule(fn, args=[job])

    def wait(self, handles: list[Any], timeout: float) -> list[Done]:
        from pebble import ProcessExpired

        done, _ = futures_wait(handles, timeout=timeout, return_when=FIRST_COMPLETED)
        out = []
        for f in done:
            exc = f.exception()
            if exc is None:
                out.append(Done(f, value=f.result()))
            elif isinstance(exc, ProcessExpired):
                out.append(
                    Done(f, error=f"worker died (exit code {exc.exitcode})", worker_died=True)
                )
            else:
                out.append(Done(f, error=_reason(exc)))
        return out

    def close(self) -> None:
        self._pool.stop()  # in-flight trials are abandoned (a resume runs them again)
        self._pool.join()


class DaskExecutor:
    name = "dask"

    def __init__(self, scheduler: str | None = None, jobs: int | None = None) -> None:
        """On ``scheduler``, ``jobs`` caps the trials in flight (None: the cluster's threads);
        without one, a LocalCluster of ``jobs`` (default 2) workers."""
        import dask
        from distributed import Client, LocalCluster

        # The trial's vision stage is a child process: a daemonic worker could not start it.
        # The nanny reads this each time it (re)starts a worker, so it is set for good here.
        # A LocalCluster closes a dead worker's nanny for good if its restart has not registered
        # within lost-worker-timeout (15 s): a loaded 2-core host takes longer to import a
        # worker, and the retried trial would die with it. So the nanny gets its time.
        dask.config.set(
            {"distributed.worker.daemon": False, "distributed.deploy.lost-worker-timeout": "10m"}
        )
        logging.getLogger("distributed").setLevel(logging.WARNING)  # not every connection
        self._cluster = None
        self.max_inflight = jobs if scheduler else None
        if scheduler:
            self.client = Client(scheduler, timeout="30s")
            self.where = scheduler
        else:
            jobs = jobs or 2
            self._cluster = LocalCluster(
                n_workers=jobs,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.WARNING,
                scheduler_kwargs={"allowed_failures": 0, "dashboard": False},
            )
            self.client = Client(self._cluster)
            self.where = f"LocalCluster of {jobs} workers"

    def slots(self) -> int:
        threads = max(1, sum(self.client.nthreads().values()))  # workers may come and go
        return min(threads, self.max_inflight) if self.max_inflight else threads

    def submit(self, fn: TrialFn, job: TrialJob) -> Any:
        key = f"ards-trial-{job.key}-{uuid.uuid4().hex[:8]}"
        return self.client.submit(fn, job, key=key, pure=False, retries=0)

    def wait(self, handles: list[Any], timeout: float) -> list[Done]:
        from distributed import KilledWorker
        from distributed import wait as dask_wait

        try:
            done, _ = dask_wait(handles, timeout=timeout, return_when="FIRST_COMPLETED")
        except TimeoutError:
            return []
        out = []
        for f in done:
            if f.status == "finished":
                out.append(Done(f, value=f.result()))
            elif f.status == "lost":  # finished, but the worker holding the result died
                out.append(Done(f, error="worker died (result lost)", worker_died=True))
            elif f.status == "cancelled":
                raise ExecutorLost(f"Dask cancelled {f.key} (scheduler lost?)")
            else:
                exc = f.exception()
                died = isinstance(exc, KilledWorker)
                out.append(Done(f, error="worker died" if died else _reason(exc), worker_died=died))
        return out

    def close(self) -> None:
        self.client.close(timeout=30)
        if self._cluster is not None:
            self._cluster.close(timeout=30)


def make_executor(name: str, *, jobs: int | None, scheduler: str | None = None) -> Executor:
    if name == "dask" or scheduler:
        return DaskExecutor(scheduler, jobs)
    return LocalPool(jobs or 2)
