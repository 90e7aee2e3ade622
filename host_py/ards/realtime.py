"""Real-time scheduling for the processes whose timing the safety depends on."""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import os
import time
from typing import Any

log = logging.getLogger(__name__)


def set_realtime(priority: int, who: str) -> bool:
    """SCHED_FIFO at ``priority`` for the calling thread (Linux applies it per thread, so a
    rendering thread started later in the same process keeps normal scheduling only if it
    lowers itself). Says so in one line and carries on when the system refuses."""
    if priority <= 0:
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        log.warning("%s: no real-time priority (%s); running normally", who, exc)
        return False
    return True


def set_normal() -> None:
    """Back to normal scheduling for the calling thread (for worker threads of a FIFO process)."""
    with contextlib.suppress(OSError, AttributeError):
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def _sleep_loop(period_s: float, seconds: float, priority: int, out: Any) -> None:
    if priority > 0:
        with contextlib.suppress(PermissionError):  # not root: as the rig's processes then run
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    late_s = []
    t_end = time.monotonic() + seconds
    while (t0 := time.monotonic()) < t_end:
        time.sleep(period_s)
        late_s.append(time.monotonic() - t0 - period_s)
    out.put(late_s)


def wake_latency(
    procs: int = 3, seconds: float = 3.0, period_s: float = 0.002, priority: int = 0
) -> list[list[float]]:
    """How late this host wakes processes: ``procs`` processes (SCHED_FIFO ``priority`` if
    allowed) each sleep ``period_s`` in a loop for ``seconds``, as the rig's loops do; returns
    each one's lateness per wake-up, s."""
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    workers = [
        ctx.Process(target=_sleep_loop, args=(period_s, seconds, priority, out))
        for _ in range(procs)
    ]
    for w in workers:
        w.start()
    late = [out.get(timeout=seconds + 30) for _ in workers]
    for w in workers:
        w.join()
    return late
