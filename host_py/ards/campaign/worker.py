"""What runs on a worker: one trial from its job, with only the installed package at hand.

The report directory is the one the client asked for when this worker can write it (a shared
file system, or the client's own machine); otherwise it goes under ``$ARDS_CAMPAIGN_WORKDIR``
(default: the system's temporary directory) on the worker, and the summary says which host and
path. The summary, the ``ards trial --json`` object, comes back to the client.
"""

from __future__ import annotations

import functools
import multiprocessing
import os
import shutil
import socket
import subprocess
import tempfile
import uuid
from pathlib import Path
from typing import Any

from ards.campaign.plan import TrialJob


@functools.cache
def code_version() -> str:
    """The package's version, and ``git describe`` of its source tree when it is a checkout."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        v = version("ards")
    except PackageNotFoundError:
        from ards import __version__ as v
    try:
        desc = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--tags"],
            cwd=Path(__file__).parent,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        desc = ""
    return f"{v}+{desc}" if desc else v


def report_dir(job: TrialJob) -> Path:
    """Where this trial's report goes: the directory the client asked for if this worker can
    write there, else one of its own."""
    wanted = Path(job.out)
    try:
        wanted.parent.mkdir(parents=True, exist_ok=True)
        if os.access(wanted.parent, os.W_OK):
            return wanted
    except OSError:
        pass
    base = Path(os.environ.get("ARDS_CAMPAIGN_WORKDIR") or tempfile.gettempdir())
    local = base / "ards-campaign" / job.plan_id / job.key.replace("/", "--")
    local.parent.mkdir(parents=True, exist_ok=True)
    return local


def _publish(work: Path, final: Path) -> None:
    """The finished report replaces any older one whole. A trial abandoned by a killed client
    may still be running on its worker and finish later: each attempt writes a directory of its
    own, so two never write into one (results are deterministic: either report is the trial's).
    """
    if final.exists():
        shutil.rmtree(final, ignore_errors=True)
    try:
        work.rename(final)
    except OSError:  # another attempt published in between: it is the same trial's report
        shutil.rmtree(work, ignore_errors=True)


def remove_partials(out: str | Path) -> int:
    """The directories of attempts that never finished (their worker died, or their client was
    killed), once the campaign has finished; returns how many."""
    found = [p for p in Path(out).rglob("*.partial-*") if p.is_dir()]
    for p in found:
        shutil.rmtree(p, ignore_errors=True)
    return len(found)


def run_job(job: TrialJob) -> dict[str, Any]:
    """Run the trial; exceptions propagate (the engine retries once, then records the error)."""
    from ards.config import from_mapping
    from ards.runtime.lockstep import LockstepConfig
    from ards.runtime.trial import run_trial
    from ards.workflow import WorkflowConfig
    from sim_devices.params import WorldConfig

    if multiprocessing.current_process().daemon:
        # Dask's nanny starts daemonic workers by default; the trial's vision stage is a process.
        raise RuntimeError(
            "this worker is a daemonic process and cannot start the trial's vision process: "
            "start Dask workers with DASK_DISTRIBUTED__WORKER__DAEMON=False (or --no-nanny)"
        )
    final = report_dir(job)
    work = final.with_name(f"{final.name}.partial-{uuid.uuid4().hex[:8]}")
    rt = LockstepConfig(
        vision_monitor_hz=job.monitor_hz,
        max_sim_time_s=job.max_sim_time_s,
        progress_every_s=1e9,  # the client's bar shows progress, not the trials
    )
    obj = run_trial(
        job.scenario,
        job.seed,
        work,
        config=from_mapping(WorkflowConfig, job.workflow, "workflow"),
        runtime=rt,
        plots=job.plots,
        world_config=from_mapping(WorldConfig, job.world, "world"),
    )
    _publish(work, final)
    for k in ("report", "log"):
        obj[k] = str(final / Path(obj[k]).name)
    obj["index"] = job.index
    return {
        "result": obj,
        "code_version": code_version(),
        "worker": f"{socket.gethostname()}:{os.getpid()}",
        "report_dir": str(final),
    }
