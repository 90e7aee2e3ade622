"""``ards trial``: one whole simulated trial in the lockstep runtime, with a report."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ards.cli import CliError
from ards.cli.output import JSON_PARENT, emit, progress_bar
from ards.cli.specimen import add_specimen_arguments
from ards.config import read_toml


def run(args: argparse.Namespace) -> int:
    from ards.runtime.lockstep import LockstepConfig, progress_line
    from ards.runtime.trial import known_scenarios, run_trial
    from ards.workflow import load_config, load_profile
    from sim_devices import profiles
    from sim_devices.rendering.coverage import check_renderable

    if args.scenario not in known_scenarios():
        raise CliError(f"--scenario {args.scenario!r}: one of {', '.join(known_scenarios())}")
    if args.seed < 0:
        raise CliError(f"--seed {args.seed}: must be >= 0")
    # The specimen picks both profiles: the world's for the simulator, the workflow's for the
    # supervisor (--config replaces the latter). ConfigError: one line naming the field.
    cfg = load_config(args.config) if args.config else load_profile(args.specimen)
    if args.strategy:
        cfg.palpation.strategy = args.strategy
    over = read_toml(args.world_config) if args.world_config else None
    world_config = profiles.load(args.specimen, over, args.world_config or "")
    check_renderable(world_config)  # refused before the trial starts, in one line
    rt = LockstepConfig(
        vision_monitor_hz=args.monitor_hz,
        max_sim_time_s=args.max_sim_time,
        progress_every_s=args.progress_every,
    )
    name = args.scenario if args.specimen == "egg" else f"{args.specimen}-{args.scenario}"
    out = Path(args.out or f"out/trial-{name}-{args.seed}")
    # Simulated seconds as the bar's count (a trial's length is not known ahead), the phase
    # and force as its postfix.
    bar = progress_bar(None, f"trial {args.scenario}", unit="sim s", disable=args.quiet)

    def show(trial: Any) -> None:
        bar.set_postfix_str(progress_line(trial), refresh=False)
        bar.update(trial.clock.t - bar.n)

    try:
        obj = run_trial(
            args.scenario,
            args.seed,
            out,
            config=cfg,
            runtime=rt,
            progress=None if args.quiet else show,
            plots=not args.no_plots,
            world_config=world_config,
        )
    finally:
        bar.close()
    ok = {True: "yes", False: "no", None: "?"}
    emit(
        args,
        obj,
        lambda: (
            f"{obj['scenario']} seed {obj['seed']}: {obj['outcome']} "
            f"(successful {ok[obj['successful']]}, detachable {ok[obj['detachable']]}), "
            f"{obj['total_time_s']:.0f} s simulated, palpation {obj['palpation_time_s']:.0f} s "
            f"({100 * obj['palpation_share']:.1f} %), max |Fz| {obj['max_force_n']:.3f} N, "
            + (
                f"dura damaged {ok[obj['dura_damaged']]}, "
                if obj.get("specimen") == "mouse-skull"
                else ""
            )
            + f"wall {obj['wall_time_s']:.1f} s\nreport: {obj['report']}"
        ),
    )
    return 0 if obj["outcome"] is not None and obj["outcome"] != "unfinished" else 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "trial",
        parents=[JSON_PARENT],
        help="one whole simulated drilling trial (lockstep runtime) with a report",
        description="Run the supervisor on a simulated rig (world physics, sim arm, emulated "
        "ADS1115 and sampler, simulated MSCS and the Deflection Detector, the overview camera "
        "and the completion CNN) on a simulated clock, and write a report: Table-1 layout, "
        "phase timeline, PNG plots, summary.json and an LCM log of every channel.",
    )
    p.add_argument("--scenario", default="fresh", help="scenario name (default fresh)")
    p.add_argument("--seed", type=int, default=0, help="scenario seed (default 0)")
    add_specimen_arguments(p, default="egg")
    p.add_argument("--out", help="report directory (default out/trial-SCENARIO-SEED)")
    p.add_argument(
        "--strategy",
        choices=("deflection", "stiffness"),
        help="the palpation decision rule (overrides the config's palpation.strategy)",
    )
    p.add_argument(
        "--monitor-hz",
        type=float,
        default=1.0,
        help="Deflection Detector rate outside palpation (the exception monitor; default 1)",
    )
    p.add_argument(
        "--max-sim-time", type=float, default=8000.0, help="simulated seconds before giving up"
    )
    p.add_argument(
        "--progress-every", type=float, default=10.0, help="progress update every N simulated s"
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run)
