"""``ards export --mcap LOG``: a run's LCM log and frames as MCAP (Foxglove, Lichtblick,
PlotJuggler); see docs/operator_view.md."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from ards.cli import CliError
from ards.cli.output import JSON_PARENT, emit, progress_bar
from ards.cli.view import add_run_arguments

log = logging.getLogger(__name__)


def run(args: argparse.Namespace) -> int:
    from ards.export_mcap import export_mcap
    from ards.operator.recorded import run_inputs

    path = Path(args.mcap)
    if not path.is_file():
        raise CliError(f"{path} is not a file")
    out = Path(args.out) if args.out else path.with_suffix(".mcap")
    suffix, dirs = run_inputs(path, args.channel_suffix, args.frames)
    bar = progress_bar(None, "export", unit="msg", disable=args.json)
    try:
        counts = export_mcap(path, out, suffix, dirs, lambda n: bar.update(n - bar.n))
    except OSError as exc:
        raise CliError(f"{path}: {exc}") from None
    finally:
        bar.close()
    if not counts:
        raise CliError(f"{path}: no ARDS events (channel suffix {suffix!r}; see --channel-suffix)")
    emit(args, {"mcap": str(out), "topics": counts})
    log.info("%s: %d messages on %d topics", out, sum(counts.values()), len(counts))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        parents=[JSON_PARENT],
        help="a recorded run as MCAP (Foxglove, Lichtblick, PlotJuggler)",
    )
    p.add_argument("--mcap", required=True, metavar="LOG", help="the LCM log to export")
    p.add_argument("--out", help="MCAP file to write (default: LOG with .mcap)")
    add_run_arguments(p)
    p.set_defaults(func=run)
