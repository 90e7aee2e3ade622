"""Can this host run the rig's real-time chain? How late do processes wake up here?

The rig's safety rests on short watchdogs: the supervisor stops the arm when no FORCE sample came
for 3 sample periods (23 ms at 128 Hz) or no ARM_STATE for 0.25 s. Each process in the chain
(CAN node or ADC, sampler, supervisor) is a loop that sleeps until its next event; if the host
wakes a process 50 ms late, the chain shows a 50 ms gap whatever the code does.

This starts ``--procs`` processes that each sleep ``--period-ms`` in a loop for ``--seconds``
(like the rig's loops: several processes at once, optionally SCHED_FIFO) and reports how late
they woke: percentiles, the worst, and how many wake-ups were later than the FORCE watchdog and
the ARM_STATE watchdog. ``cyclictest`` (Debian's rt-tests) gives the same for C threads; this
measures what a Python process sees, which is what ours are.

    .venv/bin/python bench/host_latency.py                   # 3 processes, 15 s, a table
    .venv/bin/python bench/host_latency.py --priority 20     # SCHED_FIFO 20 (needs root)
    .venv/bin/python bench/host_latency.py --json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ards.realtime import wake_latency

FORCE_WATCHDOG_MS = 3 / 128 * 1e3  # the supervisor's default force_timeout_periods at 128 Hz
ARM_WATCHDOG_MS = 250.0  # safety.arm_state_timeout_s


def summarise(late_s: list[float]) -> dict[str, float]:
    ms = np.asarray(late_s) * 1e3
    p50, p99, p999 = np.percentile(ms, [50, 99, 99.9])
    return {
        "wakeups": len(ms),
        "p50_ms": float(p50),
        "p99_ms": float(p99),
        "p99_9_ms": float(p999),
        "max_ms": float(ms.max()),
        "over_force_watchdog": int((ms > FORCE_WATCHDOG_MS).sum()),
        "over_arm_watchdog": int((ms > ARM_WATCHDOG_MS).sum()),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--procs", type=int, default=3, help="processes sleeping at once (default 3)")
    p.add_argument("--seconds", type=float, default=15.0, help="how long (default 15)")
    p.add_argument("--period-ms", type=float, default=2.0, help="sleep per loop (default 2)")
    p.add_argument("--priority", type=int, default=0, help="SCHED_FIFO priority (0: normal)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = p.parse_args(argv)
    for name in ("procs", "seconds", "period_ms"):
        if getattr(args, name) <= 0:
            p.error(f"--{name.replace('_', '-')} must be positive, got {getattr(args, name)}")
    if args.priority > 0 and os.geteuid() != 0:
        p.error("--priority needs root (SCHED_FIFO)")
    if not args.json:
        print(f"{args.procs} processes sleeping {args.period_ms:g} ms for {args.seconds:g} s ...",
              file=sys.stderr)  # fmt: skip
    late = wake_latency(args.procs, args.seconds, args.period_ms / 1e3, args.priority)
    per_proc = [summarise(v) for v in late]
    allv = {
        "max_ms": max(r["max_ms"] for r in per_proc),
        "p99_9_ms": max(r["p99_9_ms"] for r in per_proc),
        "over_force_watchdog": sum(r["over_force_watchdog"] for r in per_proc),
        "over_arm_watchdog": sum(r["over_arm_watchdog"] for r in per_proc),
    }
    result = {
        "procs": args.procs,
        "seconds": args.seconds,
        "period_ms": args.period_ms,
        "priority": args.priority,
        "force_watchdog_ms": FORCE_WATCHDOG_MS,
        "arm_watchdog_ms": ARM_WATCHDOG_MS,
        "per_process": per_proc,
        "worst": allv,
        "real_time_capable": allv["over_force_watchdog"] == 0,
    }
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{'process':>8} {'wakeups':>8} {'p50':>7} {'p99':>7} {'p99.9':>7} {'max':>7}  "
          f"> {FORCE_WATCHDOG_MS:.1f} ms  > {ARM_WATCHDOG_MS:.0f} ms")  # fmt: skip
    for i, r in enumerate(per_proc):
        print(
            f"{i:>8} {r['wakeups']:>8} {r['p50_ms']:>7.2f} {r['p99_ms']:>7.2f} "
            f"{r['p99_9_ms']:>7.2f} {r['max_ms']:>7.1f}  {r['over_force_watchdog']:>9} "
            f"{r['over_arm_watchdog']:>9}"
        )
    verdict = (
        "holds the rig's watchdogs"
        if result["real_time_capable"]
        else "wakes processes later than the FORCE watchdog: the real-time chain will trip here"
    )
    print(f"worst wake-up {allv['max_ms']:.1f} ms late: this host {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
