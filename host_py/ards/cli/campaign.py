"""``ards campaign``: simulated trials on a random egg population, in parallel processes,
summarised as the paper's Table 1 with the four cases, side by side with the paper's figures."""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from ards.cli import CliError


def _one(job: dict[str, Any]) -> dict[str, Any]:
    """One trial in a worker process (module-level so it pickles)."""
    from ards.runtime.lockstep import LockstepConfig
    from ards.runtime.trial import run_trial, stderr_progress

    rt = LockstepConfig(vision_monitor_hz=job["monitor_hz"], progress_every_s=200.0)
    prefix = f"[trial {job['index'] + 1}] "
    try:
        obj = run_trial(
            "population",
            job["seed"],
            job["out"],
            config=job["config"],
            runtime=rt,
            progress=stderr_progress(prefix) if job["progress"] else None,
            plots=job["plots"],
        )
    except Exception as exc:  # one broken trial must not lose the campaign
        obj = {
            "scenario": "population",
            "seed": job["seed"],
            "outcome": "error",
            "error": repr(exc),
        }
    obj["index"] = job["index"] + 1
    return obj


def run(args: argparse.Namespace) -> int:
    from ards.report import campaign_figures, comparison_table, summary_from_dict, trial_table
    from ards.report.table import CASE_NAMES, PAPER
    from ards.workflow import load_config
    from sim_devices.scenarios import population

    if args.trials < 1:
        raise CliError(f"--trials {args.trials}: must be >= 1")
    if args.jobs < 1:
        raise CliError(f"--jobs {args.jobs}: must be >= 1")
    load_config(args.config)  # refuse a bad config before starting any worker
    out = Path(args.out or f"out/campaign-{args.seed}")
    out.mkdir(parents=True, exist_ok=True)
    seeds = [s.seed for s in population(args.seed, args.trials)]
    jobs = [
        {
            "index": i,
            "seed": s,
            "out": str(out / f"trial-{i + 1:02d}-seed{s}"),
            "config": args.config,
            "monitor_hz": args.monitor_hz,
            "plots": not args.no_plots,
            "progress": not args.quiet,
        }
        for i, s in enumerate(seeds)
    ]
    t0 = time.perf_counter()
    results: list[dict[str, Any]] = []
    with ProcessPoolExecutor(max_workers=min(args.jobs, len(jobs))) as pool:
        futures = [pool.submit(_one, j) for j in jobs]
        for fut in as_completed(futures):
            r = fut.result()
            results.append(r)
            print(
                f"[{len(results)}/{len(jobs)}] trial {r['index']} seed {r['seed']}: "
                f"{r.get('outcome')} successful {r.get('successful')} detachable "
                f"{r.get('detachable')} {r.get('total_time_s', 0):.0f} s sim "
                f"{r.get('wall_time_s', 0):.0f} s wall",
                file=sys.stderr,
                flush=True,
            )
    results.sort(key=lambda r: r["index"])
    summaries = [summary_from_dict(r) for r in results if r.get("outcome") != "error"]
    figures = campaign_figures(summaries)
    figures["wall_time_s"] = round(time.perf_counter() - t0, 1)
    figures["errors"] = sum(r.get("outcome") == "error" for r in results)
    md = [
        f"# ARDS campaign: {args.trials} simulated trials (population seed {args.seed})",
        "",
        trial_table(summaries),
        "",
        "## Against the paper",
        "",
        comparison_table(figures),
        "",
        "Cases: " + "; ".join(f"{k}: {v}" for k, v in CASE_NAMES.items()),
        "",
    ]
    (out / "campaign.md").write_text("\n".join(md))
    doc = {"trials": results, "figures": figures, "paper": PAPER}
    (out / "campaign.json").write_text(json.dumps(doc, indent=2, default=str) + "\n")
    if args.json:
        print(json.dumps(doc, default=str))
    else:
        print(trial_table(summaries))
        print()
        print(comparison_table(figures))
        print(f"\nreport: {out / 'campaign.md'} ({figures['wall_time_s']:.0f} s wall)")
    return 0 if not figures["errors"] else 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "campaign",
        help="simulated trials on a random egg population, summarised as the paper's Table 1",
    )
    p.add_argument("--trials", type=int, default=12, help="number of trials (default 12)")
    p.add_argument("--seed", type=int, default=0, help="population seed (default 0)")
    p.add_argument("--jobs", type=int, default=2, help="parallel worker processes (default 2)")
    p.add_argument("--config", help="workflow TOML (default: the paper's values)")
    p.add_argument("--out", help="output directory (default out/campaign-SEED)")
    p.add_argument("--json", action="store_true", help="print every trial and the figures as JSON")
    p.add_argument("--monitor-hz", type=float, default=1.0, help="detector rate outside palpation")
    p.add_argument("--no-plots", action="store_true", help="skip each trial's PNG plots")
    p.add_argument("--quiet", action="store_true", help="only one line per finished trial")
    p.set_defaults(func=run)
