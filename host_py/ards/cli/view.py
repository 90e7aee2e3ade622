"""``ards view LOG``: the operator page for a recorded run, with a time slider."""

from __future__ import annotations

import argparse
import asyncio
import signal
from pathlib import Path

from ards.cli import CliError
from ards.cli.operator import add_server_arguments
from ards.cli.output import JSON_PARENT, emit


def run(args: argparse.Namespace) -> int:
    from ards.operator.logview import frames_by_time, load_state, recorded_frames
    from ards.operator.recorded import run_inputs
    from ards.operator.server import OperatorApp, new_token, serve
    from ards.operator.state import Limits
    from ards.workflow.config import load_config

    log = Path(args.log)
    if not log.is_file():
        raise CliError(f"{log} is not a file")
    limits = Limits.from_config(load_config(args.workflow_config))
    suffix, dirs = run_inputs(log, args.channel_suffix, args.frames)
    try:
        state, n = load_state(log, suffix, limits, progress=not args.json)
    except OSError as exc:
        raise CliError(f"{log}: not an LCM log ({exc})") from None
    if n == 0:
        raise CliError(f"{log}: no ARDS events (channel suffix {suffix!r}; see --channel-suffix)")
    frames = recorded_frames(state, dirs)
    app = OperatorApp(state, new_token(), "view", frames=frames_by_time(frames), title=log.name)

    async def main() -> None:
        runner, url = await serve(app, args.bind, args.port)
        info = {"url": url, "events": n, "duration_s": round(state.rel(state.t_last), 1)}
        info["frames"] = len(frames)
        emit(args, info, f"{n} events, {info['duration_s']} s, {len(frames)} frames: {url}")
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, stop.set)
        try:
            await stop.wait()
        finally:
            await runner.cleanup()

    try:
        asyncio.run(main())
    except OSError as exc:
        raise CliError(f"cannot serve on {args.bind}:{args.port}: {exc.strerror or exc}") from None
    return 0


def add_run_arguments(p: argparse.ArgumentParser) -> None:
    """What a recorded run's readers (view, export) take besides the log."""
    p.add_argument(
        "--channel-suffix", help="the suffix the log's channels carry (default: guessed)"
    )
    p.add_argument(
        "--frames", action="append", help="directory of recorded frames (default: beside the log)"
    )


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view",
        parents=[JSON_PARENT],
        help="the operator page for a recorded run (LCM log), with a slider",
    )
    p.add_argument("log", help="an LCM log (trial.lcmlog of ards up / ards trial)")
    add_server_arguments(p, 0)
    add_run_arguments(p)
    p.set_defaults(func=run)
