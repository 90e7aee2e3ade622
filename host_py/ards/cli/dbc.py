"""``ards dbc``: the sensor node's CAN protocol as a DBC file for one node id (cantools)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from ards.cli import CliError

log = logging.getLogger(__name__)


def run(args: argparse.Namespace) -> int:
    from ards.proto_dbc import dbc_text

    try:
        text = dbc_text(args.node)
    except ValueError as exc:
        raise CliError(f"--node: {exc}") from None
    if args.out:
        Path(args.out).write_text(text)
        log.info("%s (node %s)", args.out, args.node)
    else:
        sys.stdout.write(text)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dbc", help="the sensor node's CAN protocol as a DBC file")
    p.add_argument("--node", type=int, default=1, help="node id 1..127 (default 1)")
    p.add_argument("--out", help="file to write (default: standard output)")
    p.set_defaults(func=run)
