"""The ``ards`` command. Each subcommand is a module in ``ards.cli`` with
``register(subparsers)`` adding its parser and setting ``func`` to a ``run(args) -> int``.

Add a subcommand by adding its module name to ``SUBCOMMANDS``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from ards import __version__
from ards.cli.output import fail, setup_logging

# Module names under ards.cli, in the order `ards --help` lists them.
SUBCOMMANDS: list[str] = [
    "doctor",
    "lcm_check",
    "keygen",
    "unwrap",
    "sampler",
    "completion",
    "depth",
    "deflection",
    "calibrate",
    "sim",
    "arm_bridge",
    "vision",
    "supervisor",
    "up",
    "replay",
    "trial",
    "campaign",
    "operator",
    "view",
    "export",
    "spy",
    "dbc",
]


class CliError(Exception):
    """A one-line reason to exit non-zero (bad input, bad configuration, missing device)."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ards",
        description="ARDS: autonomous robotic drilling with deflection-based state estimation.",
    )
    parser.add_argument("--version", action="version", version=f"ards {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        importlib.import_module(f"ards.cli.{name}").register(sub)
    return parser


def run(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(args.verbose)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        fail(None, "interrupted")
        return 130
    except Exception as exc:
        # Known failure kinds give one line; anything else keeps its traceback for a bug report.
        from ards.auth import AuthError
        from ards.config import ConfigError
        from ards.lcm_bus import LcmOpenError

        known = CliError | ConfigError | LcmOpenError | AuthError | FileNotFoundError
        if isinstance(exc, known):
            fail(args.command, exc)
            return 2
        raise


def main() -> None:
    sys.exit(run())


def sampler_main() -> None:
    """``ards-sampler``: the same as ``ards sampler``."""
    sys.exit(run(["sampler", *sys.argv[1:]]))
