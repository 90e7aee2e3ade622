"""Real-time scheduling for the processes whose timing the safety depends on."""

from __future__ import annotations

import contextlib
import os
import sys


def set_realtime(priority: int, who: str) -> bool:
    """SCHED_FIFO at ``priority`` for the calling thread (Linux applies it per thread, so a
    rendering thread started later in the same process keeps normal scheduling only if it
    lowers itself). Says so in one line and carries on when the system refuses."""
    if priority <= 0:
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        print(f"{who}: no real-time priority ({exc}); running normally", file=sys.stderr)
        return False
    return True


def set_normal() -> None:
    """Back to normal scheduling for the calling thread (for worker threads of a FIFO process)."""
    with contextlib.suppress(OSError, AttributeError):
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
