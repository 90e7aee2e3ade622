"""``ards operator``: the live operator page of a running rig (``ards up`` starts it).

It subscribes to every channel like any other process and serves the page on ``--bind`` /
``--port`` (0 = a free port). The token comes from ``ARDS_OPERATOR_TOKEN`` (so it is not in the
process list) or is made here; the page's URL with the token is printed, and written to
``--url-file`` for the launcher.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time
from pathlib import Path

from ards.cli import CliError
from ards.lcm_bus import Bus, add_lcm_arguments

TOKEN_ENV = "ARDS_OPERATOR_TOKEN"

log = logging.getLogger(__name__)


def run(args: argparse.Namespace) -> int:
    from ards.operator.preview import PreviewFile
    from ards.operator.server import Frames, OperatorApp, new_token, run_live
    from ards.operator.state import Limits, OperatorState
    from ards.rig.supervisor_process import KEYS, send_command
    from ards.workflow.config import load_config

    if not 0 <= args.port <= 65535:
        raise CliError(f"--port {args.port}: must be 0..65535")
    limits = Limits.from_config(load_config(args.workflow_config))
    bus = Bus.from_args(args)
    codes = {"start": KEYS["g"], "pause": KEYS["p"], "resume": KEYS["r"]}
    codes |= {"stop": KEYS["s"], "acknowledge": KEYS["a"]}
    preview = PreviewFile(Path(args.preview)) if args.preview else None
    frames = Frames()
    if preview is not None:
        frames.latest = lambda: (preview.version, preview.data)
    app = OperatorApp(
        OperatorState(limits),
        os.environ.get(TOKEN_ENV) or new_token(),
        "live",
        frames=frames,
        send_command=lambda name, note: send_command(bus, codes[name], note),
        clock=time.time,
        title=f"ARDS operator{' ' + args.channel_suffix if args.channel_suffix else ''}",
    )

    def ready(url: str) -> None:
        log.info("page: %s", url)
        if args.url_file:
            tmp = Path(args.url_file + ".tmp")
            tmp.write_text(json.dumps({"url": url}))
            tmp.replace(args.url_file)

    try:
        run_live(bus, app, args.bind, args.port, ready, preview=preview, duration_s=args.duration)
    except OSError as exc:
        raise CliError(f"cannot serve on {args.bind}:{args.port}: {exc.strerror or exc}") from None
    return 0


def add_server_arguments(p: argparse.ArgumentParser, default_port: int) -> None:
    p.add_argument("--bind", default="127.0.0.1", help="address to serve on (default 127.0.0.1)")
    p.add_argument(
        "--port", type=int, default=default_port, help=f"port (default {default_port}; 0 = free)"
    )
    p.add_argument("--workflow-config", help="the supervisor's workflow TOML (limits, watchdogs)")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("operator", help="serve the live operator page of a running rig")
    add_lcm_arguments(p)
    add_server_arguments(p, 8765)
    p.add_argument("--preview", metavar="JPG", help="the stereo preview the vision process writes")
    p.add_argument("--url-file", help="write the page's URL (JSON) here once it serves")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.set_defaults(func=run)
