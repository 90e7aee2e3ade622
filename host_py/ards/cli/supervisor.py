"""``ards supervisor``: the workflow as its own real-time process on the rig (or the sim rig)."""

from __future__ import annotations

import argparse
import functools
import logging
import sys
import threading
import time

from ards.cli import CliError
from ards.lcm_bus import Bus, add_lcm_arguments
from ards.realtime import set_realtime

log = logging.getLogger(__name__)


def run(args: argparse.Namespace) -> int:
    from ards.cameras import open_overview
    from ards.completion import CompletionRater, OverviewCalibration
    from ards.completion.live import LiveRater
    from ards.rig.supervisor_process import (
        LatestImage,
        run_supervisor,
        terminal_commands,
        write_summary,
    )
    from ards.workflow import Supervisor
    from ards.workflow.config import load_config

    cfg = load_config(args.config)
    clock = time.monotonic
    set_realtime(args.realtime_priority, "supervisor")  # before LCM's receive thread starts
    bus = Bus.from_args(args, clock=clock)
    try:
        overview = open_overview(
            args.overview, **({"wait_s": 30.0} if args.overview.startswith("shm:") else {})
        )
    except (ValueError, FileNotFoundError) as exc:
        raise CliError(f"--overview {args.overview!r}: {exc}") from None
    calib = OverviewCalibration.load(args.overview_calib)
    supervisor: Supervisor | None = None

    def tip() -> object:
        return supervisor.arm.tip if supervisor is not None else (0.0, 0.0, 0.0)

    rate = LiveRater(LatestImage(overview), calib, tip, CompletionRater(args.model))
    supervisor = Supervisor(bus, cfg, rate, clock)
    stop = threading.Event()
    if args.keys or sys.stdin.isatty():
        terminal_commands(functools.partial(Bus.from_args, args, clock=clock), stop)

    def status(sup: Supervisor) -> None:
        s = sup.state
        log.info(
            "%-15s cycle %3d avg %5.1f %% palp %d rep %d F %+.3f N  %s | %s",
            s.phase.name.lower(),
            s.cycle,
            100 * s.average,
            s.palpation_round,
            s.repeat_round,
            sup.force_n,
            sup.detail or s.message,
            bus.auth_note(),
        )

    result = run_supervisor(
        bus,
        supervisor,
        clock=clock,
        auto_start=not args.wait_for_start,
        max_wall_s=args.max_wall_s,
        status=status if not args.quiet else None,
    )
    stop.set()
    if args.summary:
        write_summary(args.summary, result, supervisor)
    log.info("ended: %s %s", result.outcome or result.phase, result.trip_reason)
    return 0 if result.outcome in ("done", "stopped_for_manual_check") else 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("supervisor", help="run the workflow supervisor as a real-time LCM process")
    add_lcm_arguments(p)
    p.add_argument("--config", help="workflow TOML (default: the paper's values)")
    p.add_argument("--overview", required=True, help="overview camera: shm:NAME or cv:DEV")
    p.add_argument("--overview-calib", required=True, help="overview camera model (JSON)")
    p.add_argument("--model", help="completion CNN (ONNX; default: the shipped model)")
    p.add_argument(
        "--wait-for-start",
        action="store_true",
        help="wait for a start command instead of starting at once",
    )
    p.add_argument("--keys", action="store_true", help="read operator keys from stdin")
    p.add_argument("--summary", help="write the outcome as JSON to this file at the end")
    p.add_argument("--max-wall-s", type=float, help="stop the trial after this many seconds")
    p.add_argument("--quiet", action="store_true", help="no 1 Hz status line")
    p.add_argument(
        "--realtime-priority",
        type=int,
        default=0,
        help="SCHED_FIFO priority (0 = normal); the force watchdog is only 3 samples long",
    )
    p.set_defaults(func=run)
