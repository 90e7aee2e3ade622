"""The CLI's one output layer: what a command prints and where.

* Data goes to stdout through ``emit``: the JSON object with ``--json``, else the human text.
  ``JSON_PARENT`` is the argparse parent parser that gives a subcommand its ``--json``.
* Diagnostics (status lines, what a process is doing) go to stderr through ``logging``, set up
  once by ``setup_logging``; a module logs under its own name.
* Progress of a long command is a tqdm bar on stderr (``progress_bar``); on a pipe or a log
  file it redraws rarely, so a CI log gets a few lines rather than thousands.
* A failure is one line on stderr (``fail``), printed by ``ards.cli.run`` alone.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Callable
from typing import Any

# `sub.add_parser(NAME, parents=[JSON_PARENT], ...)`: the one --json of every subcommand.
JSON_PARENT = argparse.ArgumentParser(add_help=False)
JSON_PARENT.add_argument(
    "--json",
    action="store_true",
    help="print the result as JSON on stdout (diagnostics stay on stderr)",
)

LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


def setup_logging(verbose: bool = False) -> None:
    """Diagnostics on stderr; ``-v`` for debug. Called once, by ``ards.cli.run``."""
    logging.basicConfig(level=logging.DEBUG if verbose else logging.INFO, format=LOG_FORMAT)


def emit(
    args: argparse.Namespace,
    data: Any,
    text: str | Callable[[], str] | None = None,
    *,
    indent: int | None = None,
    default: Callable[[Any], Any] | None = None,
) -> None:
    """A command's result on stdout: ``data`` as JSON with ``--json``, else ``text`` (a string,
    or a function making it, for text that only makes sense without --json). Flushed: a parent
    process may read the line while this one keeps running. ``default``: as json.dumps's."""
    if getattr(args, "json", False):
        print(json.dumps(data, indent=indent, default=default), flush=True)
    elif text is not None:
        print(text() if callable(text) else text, flush=True)


def fail(command: str | None, message: object) -> None:
    """The one line a failed command leaves on stderr."""
    print(f"ards {command}: {message}" if command else f"ards: {message}", file=sys.stderr)


def progress_bar(
    total: float | None, desc: str, unit: str = "it", *, disable: bool = False, **kw: Any
) -> Any:
    """A tqdm bar on stderr for a long command; ``disable`` (e.g. under --json) hides it."""
    from tqdm import tqdm

    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        file=sys.stderr,
        disable=disable,
        dynamic_ncols=True,
        mininterval=0.5 if sys.stderr.isatty() else 30.0,
        **kw,
    )
