"""The fingerprint of whole lockstep trials, to show a refactor left them bit-identical.

Runs each scenario on a seed and prints, per trial, the summary with its wall time removed and
a SHA-256 of it (every simulated time, force, palpation row and timeline entry). Two commits'
outputs compared side by side (``--json`` into two files, then ``diff``) say whether any trial
moved (``--ignore KEY`` leaves out a summary field the newer commit added). Usage:
``python bench/trial_fingerprint.py [--seed 1] [--scenario NAME ...] [--ignore KEY] [--json]``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from ards.runtime.lockstep import LockstepConfig
from ards.runtime.trial import known_scenarios, run_trial


def _without_wall(obj: Any, ignore: frozenset[str] = frozenset()) -> Any:
    """The summary without its wall-clock figures, at any depth (``wall_time_s``, and
    ``extra.phase_wall_s``, which made the hash differ between two runs of one commit), and
    without the keys in ``ignore`` (fields a newer commit added to the summary)."""
    if isinstance(obj, dict):
        return {
            k: _without_wall(v, ignore)
            for k, v in obj.items()
            if "wall" not in k and k not in ignore
        }
    if isinstance(obj, list):
        return [_without_wall(v, ignore) for v in obj]
    return obj


def fingerprint(
    scenario: str, seed: int, max_sim_time_s: float, ignore: frozenset[str] = frozenset()
) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        run_trial(
            scenario,
            seed,
            Path(tmp),
            runtime=LockstepConfig(max_sim_time_s=max_sim_time_s),
            plots=False,
        )
        summary = json.loads((Path(tmp) / "summary.json").read_text())
    kept = _without_wall(summary, ignore)
    digest = hashlib.sha256(json.dumps(kept, sort_keys=True).encode()).hexdigest()
    return {
        "scenario": scenario,
        "seed": seed,
        "outcome": kept["outcome"],
        "total_time_s": kept["total_time_s"],
        "max_force_n": kept["max_force_n"],
        "max_palpation_force_n": kept["max_palpation_force_n"],
        "sha256": digest,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=1, help="scenario seed (default 1)")
    ap.add_argument(
        "--scenario", action="append", help="a scenario (repeatable; default: all but fresh)"
    )
    ap.add_argument("--max-sim-time", type=float, default=3000.0, help="simulated s per trial")
    ap.add_argument("--json", action="store_true", help="one JSON list on stdout")
    ap.add_argument(
        "--ignore",
        action="append",
        default=[],
        metavar="KEY",
        help="leave this summary key out of the hash, at any depth (a field the newer of two "
        "commits added; repeatable)",
    )
    args = ap.parse_args(argv)
    names = args.scenario or [s for s in known_scenarios() if s != "fresh"]
    rows = []
    for name in names:
        row = fingerprint(name, args.seed, args.max_sim_time, frozenset(args.ignore))
        rows.append(row)
        print(
            f"{name:24s} {row['outcome']:8s} {row['total_time_s']:9.3f} s  "
            f"peak {row['max_force_n']:.4f} N  press {row['max_palpation_force_n']:.4f} N  "
            f"{row['sha256'][:16]}",
            file=sys.stderr,
        )
    if args.json:
        print(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
