"""``ards campaign``: simulated trials on a random egg population (or a sweep of parameter sets
over populations), on a local process pool or Dask, recorded in a SQLite store as each finishes,
summarised as the paper's Table 1 side by side with the paper's figures. ``--resume DIR`` runs
what a killed campaign had not finished. Design: docs/campaigns.md."""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

from ards.cli import CliError
from ards.cli.output import JSON_PARENT, emit
from ards.cli.specimen import add_specimen_arguments

# Arguments that define the plan; a resumed campaign takes its plan from the store instead.
PLAN_ARGS = (
    "trials",
    "seed",
    "config",
    "sweep",
    "monitor_hz",
    "max_sim_time",
    "no_plots",
    "out",
    "strategy",
    "specimen",
    "world_config",
)

log = logging.getLogger(__name__)


def _plan(args: argparse.Namespace):  # -> Plan
    from ards.campaign.plan import (
        DEFAULT_MAX_SIM_TIME_S,
        DEFAULT_MONITOR_HZ,
        SPECIMEN,
        plan_from_sweep,
        single_plan,
    )

    if args.sweep:
        if args.world_config:
            raise CliError("--sweep: a sweep's populations set the world; drop --world-config")
        if args.trials is not None or args.seed is not None:
            raise CliError("--sweep: the populations give the seeds; drop --trials / --seed")
        out = args.out or f"out/campaign-{Path(args.sweep).stem}"
        return plan_from_sweep(
            args.sweep,
            config=args.config,
            out=out,
            monitor_hz=args.monitor_hz,
            max_sim_time_s=args.max_sim_time,
            plots=not args.no_plots,
            strategy=args.strategy,
            specimen=args.specimen or SPECIMEN,
        )
    trials = 12 if args.trials is None else args.trials
    seed = 0 if args.seed is None else args.seed
    if trials < 1:
        raise CliError(f"--trials {trials}: must be >= 1")
    if seed < 0:
        raise CliError(f"--seed {seed}: must be >= 0")
    return single_plan(
        seed=seed,
        trials=trials,
        config=args.config,
        out=args.out
        or (
            f"out/campaign-{seed}" if not args.specimen else f"out/campaign-{args.specimen}-{seed}"
        ),
        monitor_hz=DEFAULT_MONITOR_HZ if args.monitor_hz is None else args.monitor_hz,
        max_sim_time_s=DEFAULT_MAX_SIM_TIME_S if args.max_sim_time is None else args.max_sim_time,
        plots=not args.no_plots,
        strategy=args.strategy,
        specimen=args.specimen or "egg",
        world_config=args.world_config,
    )


def _executor(args: argparse.Namespace):  # -> Executor
    from ards.campaign.executors import make_executor

    try:
        return make_executor(args.executor or "pool", jobs=args.jobs, scheduler=args.scheduler)
    except ImportError as exc:
        raise CliError(f"--executor {args.executor}: {exc} (pip install 'ards[host]')") from None
    except OSError as exc:  # no scheduler at that address
        raise CliError(f"--scheduler {args.scheduler}: {exc}") from None


def run(args: argparse.Namespace) -> int:
    from ards.campaign.engine import run_campaign
    from ards.campaign.executors import ExecutorLost
    from ards.campaign.progress import CampaignProgress
    from ards.campaign.report import campaign_document, campaign_markdown
    from ards.campaign.results import StoreReader
    from ards.campaign.store import STORE_NAME, StoreWriter
    from ards.campaign.worker import remove_partials

    if args.compare:
        return _compare(args)
    if args.jobs is not None and args.jobs < 1:
        raise CliError(f"--jobs {args.jobs}: must be >= 1")
    if args.scheduler and args.executor == "pool":
        raise CliError(f"--scheduler {args.scheduler}: needs --executor dask (or no --executor)")
    if args.monitor_hz is not None and args.monitor_hz < 0:
        raise CliError(f"--monitor-hz {args.monitor_hz}: must be >= 0")
    if args.max_sim_time is not None and args.max_sim_time < 1:
        raise CliError(f"--max-sim-time {args.max_sim_time}: must be >= 1")
    if args.resume:
        given = [a for a in PLAN_ARGS if getattr(args, a) not in (None, False)]
        if given:
            flag = "--" + given[0].replace("_", "-")
            raise CliError(f"{flag}: --resume {args.resume} runs the plan stored there")
        with StoreReader(args.resume) as reader:
            plan = reader.plan()
            done_keys = reader.finished_keys()
        plan.out = str(Path(args.resume).resolve())  # the directory may have moved since
    else:
        plan = _plan(args)  # ConfigError names the field before any worker starts
        done_keys = set()
        if (Path(plan.out) / STORE_NAME).exists():
            raise CliError(
                f"{plan.out} already holds a campaign: --resume {plan.out}, or another --out"
            )
    executor = _executor(args)
    store = StoreWriter.open(plan.out) if args.resume else StoreWriter.create(plan)
    total = sum(len(c.seeds) for c in plan.cells)
    progress = CampaignProgress(total, len(done_keys), quiet=args.quiet)
    t0 = time.perf_counter()
    try:
        tally = run_campaign(plan, store, executor, done_keys=done_keys, on_update=progress)
    except KeyboardInterrupt:
        progress.close()
        log.warning("interrupted; resume with --resume %s", plan.out)
        raise
    except ExecutorLost as exc:
        raise CliError(f"{exc}; resume with --resume {plan.out}") from None
    finally:
        progress.close()
        executor.close()
        store.close()
    wall = round(time.perf_counter() - t0, 1)
    if tally.done == tally.total:
        remove_partials(plan.out)

    with StoreReader(plan.out) as reader:
        cells = reader.by_cell()
    out = Path(plan.out)
    md = campaign_markdown(plan, cells)
    (out / "campaign.md").write_text(md)
    doc = campaign_document(plan, cells)
    doc["wall_time_s"] = wall
    doc["executor"] = executor.name
    (out / "campaign.json").write_text(json.dumps(doc, indent=2, default=str) + "\n")
    emit(
        args,
        doc,
        f"{md}\nreport: {out / 'campaign.md'}, store: {out / STORE_NAME} ({wall:.0f} s wall)",
        default=str,
    )
    return 0 if not tally.failed and not any(c.errors for c in cells) else 1


def _compare(args: argparse.Namespace) -> int:
    """``--compare``: finished campaigns' cells in one table; no trial is run."""
    from ards.campaign.report import cell_figures, cells_markdown, compared_cells

    given = [a for a in (*PLAN_ARGS, "resume") if getattr(args, a) not in (None, False)]
    if given:
        flag = "--" + given[0].replace("_", "-")
        raise CliError(f"{flag}: --compare reports finished campaigns, it runs none")
    cells = compared_cells(args.compare)  # a ConfigError names the directory or the cell
    title = "compared: " + ", ".join(c.cell.name for c in cells)
    md = cells_markdown(title, cells)
    doc = {"cells": {c.cell.name: cell_figures(c) for c in cells}}
    emit(args, doc, md, default=str)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "campaign",
        parents=[JSON_PARENT],
        help="simulated trials on a random egg population, summarised as the paper's Table 1",
        description="Run simulated trials on a local process pool or on Dask, record each in "
        "DIR/campaign.sqlite as it finishes, and report them in the paper's Table-1 layout "
        "side by side with the paper's figures (95 % Wilson intervals on the ratios). "
        "A killed campaign goes on with --resume DIR.",
    )
    p.add_argument("--trials", type=int, help="number of trials (default 12)")
    p.add_argument("--seed", type=int, help="population seed (default 0)")
    p.add_argument(
        "--sweep",
        metavar="TOML",
        help="named parameter sets x populations (docs/examples/sweep.toml)",
    )
    p.add_argument("--resume", metavar="DIR", help="run what the campaign in DIR has not finished")
    p.add_argument(
        "--compare",
        nargs="+",
        metavar="DIR[:CELL]",
        help="report finished campaigns' cells side by side in one table (runs no trials)",
    )
    p.add_argument(
        "--executor",
        choices=("pool", "dask"),
        help="pool: worker processes here (the default); dask: Dask distributed (the default "
        "with --scheduler)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDR",
        help="a Dask scheduler (tcp://HOST:8786); without it --executor dask starts a LocalCluster",
    )
    p.add_argument(
        "--jobs",
        type=int,
        help="workers of the pool or LocalCluster (default 2); with --scheduler, at most this "
        "many trials in flight (default: the cluster's threads)",
    )
    add_specimen_arguments(p, default=None)
    p.add_argument("--out", help="campaign directory (default out/campaign-SEED)")
    p.add_argument(
        "--strategy",
        choices=("deflection", "stiffness"),
        help="the palpation decision rule of every cell (overrides palpation.strategy)",
    )
    p.add_argument("--monitor-hz", type=float, help="detector rate outside palpation (default 1)")
    p.add_argument(
        "--max-sim-time", type=float, help="simulated seconds before a trial gives up (8000)"
    )
    p.add_argument(
        "--no-plots", action="store_true", default=None, help="skip each trial's PNG plots"
    )
    p.add_argument(
        "--quiet", action="store_true", help="no progress bar, only one line per finished trial"
    )
    p.set_defaults(func=run)
