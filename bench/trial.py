"""Benchmark of a whole simulated trial in the lockstep runtime: wall time per simulated second,
per phase and per stage of the tick.

Runs ``ards trial``'s path (world physics, sim arm, emulated ADS1115 + sampler, simulated MSCS +
Deflection Detector, 4K overview + completion CNN, the supervisor, the event log) for one or more
scenarios and prints, for each:

* simulated and wall time, and wall seconds per simulated second (the budget is 0.05: a 2000 s
  trial in under 100 s);
* the same per workflow phase (baseline, drilling, palpation, repeat drilling);
* wall time per stage of the tick (world, sampler and force handling, vision, supervisor), with
  the detector frames processed and the completion ratings.

    .venv/bin/python bench/trial.py                                   # fresh egg, seed 1
    .venv/bin/python bench/trial.py --scenario detachable --seed 2 --json
    .venv/bin/python bench/trial.py --scenario fresh --scenario detachable

It prints figures; it asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ards.runtime.lockstep import LockstepConfig, LockstepTrial, progress_line


def bench_one(scenario: str, seed: int, monitor_hz: float, quiet: bool) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="ards-bench-") as tmp:
        rt = LockstepConfig(vision_monitor_hz=monitor_hz, progress_every_s=100.0)

        def progress(t: LockstepTrial) -> None:
            if not quiet:
                print(f"  {progress_line(t)}", file=sys.stderr, flush=True)

        t0 = time.perf_counter()
        trial = LockstepTrial(
            scenario, seed, runtime=rt, log_path=Path(tmp) / "t.lcmlog", progress=progress
        )
        setup = time.perf_counter() - t0
        try:
            r = trial.run()
        finally:
            trial.close()
    phases = {
        name: {
            "sim_s": round(r.phase_sim_s[name], 2),
            "wall_s": round(r.phase_wall_s.get(name, 0.0), 2),
            "wall_per_sim_s": round(r.phase_wall_s.get(name, 0.0) / r.phase_sim_s[name], 4)
            if r.phase_sim_s[name] > 0
            else None,
        }
        for name in r.phase_sim_s
    }
    frames = sum(r.vision_frames.values())
    return {
        "scenario": scenario,
        "seed": seed,
        "outcome": r.outcome,
        "setup_wall_s": round(setup, 2),
        "sim_s": round(r.sim_time_s, 1),
        "wall_s": round(r.wall_time_s, 1),
        "wall_per_sim_s": round(r.wall_time_s / r.sim_time_s, 4),
        "projected_2000s_trial_wall_s": round(2000 * r.wall_time_s / r.sim_time_s, 1),
        "phases": phases,
        "stages_wall_s": {k: round(v, 2) for k, v in r.stage_wall_s.items()},
        "vision_frames": r.vision_frames,
        "vision_ms_per_frame": round(1e3 * r.stage_wall_s.get("vision", 0) / frames, 1)
        if frames
        else None,
        "vision_hz": {"palpation": rt.vision_palpation_hz, "otherwise": rt.vision_monitor_hz},
        "ratings": r.ratings,
        "rating_ms_each": round(1e3 * r.rating_wall_s / r.ratings, 1) if r.ratings else None,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", action="append", help="scenario (repeatable; default fresh)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--monitor-hz", type=float, default=1.0, help="detector rate off palpation")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    args = ap.parse_args()
    rows = [
        bench_one(s, args.seed, args.monitor_hz, args.quiet) for s in (args.scenario or ["fresh"])
    ]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for r in rows:
        print(
            f"{r['scenario']} seed {r['seed']}: {r['outcome']}, {r['sim_s']:.0f} s simulated in "
            f"{r['wall_s']:.1f} s wall = {r['wall_per_sim_s']:.3f} wall s per simulated s "
            f"(a 2000 s trial: {r['projected_2000s_trial_wall_s']:.0f} s; budget 100 s)"
        )
        print(f"  {'phase':<16}{'sim s':>9}{'wall s':>9}{'wall/sim':>10}")
        for name, p in r["phases"].items():
            ratio = f"{p['wall_per_sim_s']:.3f}" if p["wall_per_sim_s"] is not None else "-"
            print(f"  {name:<16}{p['sim_s']:>9.1f}{p['wall_s']:>9.1f}{ratio:>10}")
        print("  stage wall s: " + ", ".join(f"{k} {v:.1f}" for k, v in r["stages_wall_s"].items()))
        print(
            f"  detector frames {r['vision_frames']} at {r['vision_hz']['palpation']:g} Hz in "
            f"palpation, {r['vision_hz']['otherwise']:g} Hz otherwise: "
            f"{r['vision_ms_per_frame']} ms per frame (render + detect); "
            f"ratings {r['ratings']} at {r['rating_ms_each']} ms (4K render + CNN)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
