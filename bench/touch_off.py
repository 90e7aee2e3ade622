"""The touch-off's peak contact force over a population of eggs (issue 14: <= 0.15 N a touch).

Runs each trial's BASELINE phase (park, vision baseline, the touch-off, the planner) in the
lockstep runtime and stops when the workflow leaves it. Each contact of the still drill with the
shell is one touch; its peak is the simulator's true contact force (the bench may read the truth;
the workflow never does). Prints per trial and for the population: touches, the peak's p50, p95
and max, and how many touches went over the bound.

    .venv/bin/python bench/touch_off.py                                  # 4 scenarios x 4 seeds
    .venv/bin/python bench/touch_off.py --scenarios fresh --seeds 1-12 --json
    .venv/bin/python bench/touch_off.py --set touch_off.ring_points=4    # another layout

It prints figures; it asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ards.runtime.lockstep import LockstepConfig, LockstepTrial
from ards.workflow import WorkflowConfig, load_config
from ards.workflow.machine import Phase

from sim_devices.world import World

SCENARIOS = ("fresh", "near-complete-attached", "detachable", "single-bridge")
BOUND_N = 0.15  # the bound on a touch's peak
CONTACT_N = 0.005  # true force that counts as the tip on the shell (one touch = one such run)


def seed_range(text: str) -> list[int]:
    """'1-4' or '1,3,7'."""
    if "-" in text:
        lo, hi = (int(v) for v in text.split("-", 1))
        return list(range(lo, hi + 1))
    return [int(v) for v in text.split(",")]


def apply_override(cfg: WorkflowConfig, text: str) -> None:
    """section.key=value on a workflow config (the value parsed as the field's type)."""
    key, _, value = text.partition("=")
    section, _, name = key.partition(".")
    part = getattr(cfg, section, None)
    if part is None or not hasattr(part, name):
        raise SystemExit(f"--set {text!r}: no workflow setting {key!r}")
    setattr(part, name, type(getattr(part, name))(value))
    if hasattr(part, "validate"):
        part.validate()


def touches(trace: list[tuple[float, float]]) -> list[float]:
    """The peak of each contiguous run of true force above CONTACT_N."""
    peaks: list[float] = []
    inside = False
    for _, f in trace:
        if f > CONTACT_N:
            if not inside:
                peaks.append(f)
                inside = True
            peaks[-1] = max(peaks[-1], f)
        else:
            inside = False
    return peaks


def run_baseline(scenario: str, seed: int, cfg: WorkflowConfig) -> dict[str, Any]:
    world = World(scenario, seed)
    trace: list[tuple[float, float]] = []
    world.step_observers.append(lambda t, f: trace.append((t, f)))
    trial = LockstepTrial(
        scenario, seed, config=cfg, runtime=LockstepConfig(progress_every_s=1e9), world=world
    )
    wall0 = time.perf_counter()
    try:
        trial.supervisor.start()
        trial.bus.drain()
        left = False
        t0 = trial.clock.t
        while not trial.supervisor.finished and trial.clock.t - t0 < 600.0:
            trial.tick()
            phase = trial.supervisor.state.phase
            if phase not in (Phase.IDLE, Phase.BASELINE):
                left = True
                break
    finally:
        trial.close()
    peaks = touches(trace)
    return {
        "scenario": scenario,
        "seed": seed,
        "baseline_done": left,
        "trip": trial.supervisor.trip_reason or "",
        "sim_s": round(trial.clock.t - t0, 1),
        "wall_s": round(time.perf_counter() - wall0, 1),
        "touches": len(peaks),
        "peaks_n": [round(p, 4) for p in peaks],
        "max_n": round(max(peaks, default=0.0), 4),
    }


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    peaks = np.array([p for r in rows for p in r["peaks_n"]])
    if peaks.size == 0:
        return {"touches": 0}
    return {
        "trials": len(rows),
        "baselines_done": sum(r["baseline_done"] for r in rows),
        "touches": int(peaks.size),
        "p50_n": round(float(np.percentile(peaks, 50)), 4),
        "p95_n": round(float(np.percentile(peaks, 95)), 4),
        "max_n": round(float(peaks.max()), 4),
        "over_bound": int((peaks > BOUND_N).sum()),
        "bound_n": BOUND_N,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated names")
    ap.add_argument("--seeds", default="1-4", help="'1-4' or '1,3,7' (default 1-4)")
    ap.add_argument("--config", help="workflow TOML (default: the built-in values)")
    ap.add_argument("--set", action="append", default=[], help="section.key=value, repeatable")
    ap.add_argument("--json", action="store_true", help="print the rows and summary as JSON")
    a = ap.parse_args(argv)
    cfg = load_config(a.config) if a.config else WorkflowConfig()
    for text in a.set:
        apply_override(cfg, text)
    rows = []
    cells = [(s, n) for s in a.scenarios.split(",") for n in seed_range(a.seeds)]
    for i, (scenario, seed) in enumerate(cells, 1):
        row = run_baseline(scenario, seed, cfg)
        rows.append(row)
        trip = f"  trip: {row['trip']}" if row["trip"] else ""
        print(
            f"[{i}/{len(cells)}] {scenario} seed {seed}: {row['touches']} touches, max "
            f"{row['max_n']:.3f} N ({row['wall_s']:.0f} s wall){trip}",
            file=sys.stderr,
            flush=True,
        )
    summary = summarise(rows)
    if a.json:
        print(json.dumps({"rows": rows, "summary": summary}, indent=2))
        return 0
    print(f"{'scenario':<24}{'seed':>5}{'touches':>9}{'max N':>8}  peaks (N)")
    for r in rows:
        peaks = " ".join(f"{p:.3f}" for p in r["peaks_n"])
        print(f"{r['scenario']:<24}{r['seed']:>5}{r['touches']:>9}{r['max_n']:>8.3f}  {peaks}")
    g = summary.get
    print(
        f"\n{g('touches', 0)} touches on {len(rows)} eggs: p50 {g('p50_n', 0):.3f} N, "
        f"p95 {g('p95_n', 0):.3f} N, max {g('max_n', 0):.3f} N; "
        f"{g('over_bound', 0)} over {BOUND_N} N"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
