"""The arguments every simulated-trial command takes to choose its specimen: ``--specimen``
(the workflow's and the simulated world's profile), ``--config`` (a workflow TOML instead of the
profile's) and ``--world-config`` (overrides of the world's profile).

The choices are the workflow profiles shipped beside ``ards.workflow`` (its ``profiles/``), read
from the directory rather than through ``ards.workflow.profile_names``, so that building the
CLI's parsers does not import the workflow."""

from __future__ import annotations

import argparse
from pathlib import Path

PROFILES_DIR = Path(__file__).resolve().parents[1] / "workflow" / "profiles"


def specimen_names() -> list[str]:
    return sorted(p.stem for p in PROFILES_DIR.glob("*.toml"))


def add_specimen_arguments(p: argparse.ArgumentParser, *, default: str | None) -> None:
    """``default``: the specimen when none is given (None: the command tells "not given" apart,
    as a campaign does for its sweep)."""
    p.add_argument(
        "--specimen",
        choices=specimen_names(),
        default=default,
        help="specimen profile: the simulated world's and the workflow's (default egg)",
    )
    p.add_argument("--config", help="workflow TOML (default: the specimen's workflow profile)")
    p.add_argument(
        "--world-config",
        metavar="TOML",
        help="simulated-world overrides over the specimen's profile (a WorldConfig table)",
    )
