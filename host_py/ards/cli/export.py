"""``ards export --mcap LOG``: a run's LCM log and frames as MCAP (Foxglove, Lichtblick,
PlotJuggler); see docs/operator_view.md."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ards.cli import CliError
from ards.cli.view import add_run_arguments


def run(args: argparse.Namespace) -> int:
    from ards.export_mcap import export_mcap
    from ards.operator.recorded import run_inputs

    log = Path(args.mcap)
    if not log.is_file():
        raise CliError(f"{log} is not a file")
    out = Path(args.out) if args.out else log.with_suffix(".mcap")
    suffix, dirs = run_inputs(log, args.channel_suffix, args.frames)
    quiet = args.json

    def progress(n: int) -> None:
        if not quiet:
            print(f"[export] {n} messages", file=sys.stderr, flush=True)

    try:
        counts = export_mcap(log, out, suffix, dirs, progress)
    except OSError as exc:
        raise CliError(f"{log}: {exc}") from None
    if not counts:
        raise CliError(f"{log}: no ARDS events (channel suffix {suffix!r}; see --channel-suffix)")
    if args.json:
        print(json.dumps({"mcap": str(out), "topics": counts}))
    else:
        total = sum(counts.values())
        print(f"[export] {out}: {total} messages on {len(counts)} topics", file=sys.stderr)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="a recorded run as MCAP (Foxglove, Lichtblick, PlotJuggler)")
    p.add_argument("--mcap", required=True, metavar="LOG", help="the LCM log to export")
    p.add_argument("--out", help="MCAP file to write (default: LOG with .mcap)")
    add_run_arguments(p)
    p.add_argument("--json", action="store_true", help="print the messages per topic as JSON")
    p.set_defaults(func=run)
