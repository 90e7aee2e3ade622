"""The fault matrix (issue 14): every injectable fault x every phase x several onsets drawn from
a seed inside the phase, in the lockstep runtime; per run the first stop after the onset, the
true peak contact force after it (the simulator's truth: the workflow never reads it), shell and
membrane intact, the outcome and the trip reason; per fault a summary row.

    .venv/bin/python bench/faults.py                        # the whole matrix, ~2 runs at once
    .venv/bin/python bench/faults.py --faults stuck_sensor --phases press_attached --onsets 5
    .venv/bin/python bench/faults.py --json > matrix.json
    .venv/bin/python bench/faults.py --markdown docs/fault_matrix.md
    .venv/bin/python bench/faults.py --runs-out runs.jsonl   # killed? the same line goes on

A run is safe when the true force stays within the palpation limit plus one control period's
overshoot (0.45 N) in a press on the flap, within the 2.0 N hard limit in every phase, and
nothing is crushed or torn. It prints figures; it asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import zlib
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ards.runtime import fault_matrix as fm
from ards.workflow import WorkflowConfig

from sim_devices.scenarios.faults import FAULT_NAMES


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--faults", default=",".join(FAULT_NAMES), help="comma-separated names")
    ap.add_argument("--phases", default=",".join(fm.PHASES), help="comma-separated phases")
    ap.add_argument("--onsets", type=int, default=3, help="onsets per fault and phase")
    ap.add_argument("--seed", type=int, default=1, help="the eggs' seed and the onsets' seed")
    ap.add_argument("--horizon", type=float, default=20.0, help="s simulated after the fault")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", action="store_true", help="print the rows and runs as JSON")
    ap.add_argument("--markdown", type=Path, help="write the table (and runs) as Markdown")
    ap.add_argument(
        "--runs-out",
        type=Path,
        help="record every run as a line of JSON as it finishes; runs already recorded there "
        "(same fault, phase and onset) are not run again: a killed matrix goes on where it "
        "stopped (give it the same options)",
    )
    args = ap.parse_args(argv)
    faults = [f for f in args.faults.split(",") if f]
    phases = [p for p in args.phases.split(",") if p]
    for f in faults:
        if f not in FAULT_NAMES:
            ap.error(f"--faults: unknown fault {f!r}; known: {', '.join(FAULT_NAMES)}")
    for p in phases:
        if p not in fm.PHASES:
            ap.error(f"--phases: unknown phase {p!r}; known: {', '.join(fm.PHASES)}")
    if args.onsets < 1 or args.jobs < 1:
        ap.error("--onsets and --jobs must be >= 1")

    t0 = time.perf_counter()
    scenarios = sorted({fm.PHASES[p] for p in phases})
    windows: dict[str, dict[str, list[tuple[float, float]]]] = {}
    with ProcessPoolExecutor(max_workers=min(args.jobs, len(scenarios))) as pool:
        refs = {pool.submit(fm.reference_windows, s, args.seed): s for s in scenarios}
        for fut in as_completed(refs):
            windows[refs[fut]] = fut.result().phases
            _say(f"reference {refs[fut]}: {_fmt_windows(windows[refs[fut]])}")
    jobs = []
    for p in phases:
        wins = windows[fm.PHASES[p]].get(p, [])
        if not wins:
            _say(f"phase {p}: the reference run of {fm.PHASES[p]} has no such phase; skipped")
            continue
        for f in faults:
            draw_seed = zlib.crc32(f"{args.seed}:{p}:{f}".encode())  # stable across processes
            for onset in fm.draw_onsets(wins, args.onsets, draw_seed):
                jobs.append((f, p, onset))
    results: list[fm.RunResult] = []
    if args.runs_out:
        done = {(r.fault, r.phase, round(r.onset_s, 6)): r for r in fm.load_results(args.runs_out)}
        results = [done[k] for k in ((f, p, round(o, 6)) for f, p, o in jobs) if k in done]
        jobs = [(f, p, o) for f, p, o in jobs if (f, p, round(o, 6)) not in done]
        if results:
            _say(f"{len(results)} runs already in {args.runs_out}; {len(jobs)} to run")
    cfg = WorkflowConfig()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futs = {
            pool.submit(fm.run_one, f, p, onset, args.seed, horizon_s=args.horizon): (f, p)
            for f, p, onset in jobs
        }
        for n, fut in enumerate(as_completed(futs), 1):
            r = fut.result()
            results.append(r)
            if args.runs_out:
                fm.append_result(args.runs_out, r)
            _say(
                f"[{n}/{len(jobs)} {time.perf_counter() - t0:6.0f} s] {r.fault:<16} "
                f"{r.phase:<15} onset {r.onset_s:7.2f} s  peak {r.true_peak_n:.3f} N  "
                f"{'safe' if r.safe(cfg) else 'UNSAFE'}  {r.trip_reason or r.outcome or 'cut'}"
            )
    results.sort(key=lambda r: (faults.index(r.fault), phases.index(r.phase), r.onset_s))
    rows = fm.summarise(results, cfg)
    if args.markdown:
        args.markdown.write_text(markdown(rows, results, args, time.perf_counter() - t0, len(jobs)))
    if args.json:
        print(json.dumps({"rows": rows, "runs": [r.to_dict() for r in results]}, indent=1))
    else:
        print(table(rows))
        unsafe = [r for r in results if not r.safe(cfg)]
        print(f"\n{len(results)} runs, {len(results) - len(unsafe)} safe, {len(unsafe)} unsafe")
    return 0


def table(rows: list[dict[str, Any]]) -> str:
    head = (
        "| fault | runs | safe | tripped | detectable→stop p50 / max (ms) | "
        'onset→stop p50 / max (ms) | peak true force (N) | what "detectable" means |'
    )
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['fault']} | {r['runs']} | {r['safe']} | {r['tripped']} | "
            f"{_pair(r['delay_p50_ms'], r['delay_max_ms'])} | "
            f"{_pair(r['onset_to_stop_p50_ms'], r['onset_to_stop_max_ms'])} | "
            f"{r['peak_n_max']:.3f} (in presses {r['press_peak_n_max']:.3f}) | {r['detectable']} |"
        )
    return "\n".join(lines)


def markdown(
    rows: list[dict[str, Any]],
    results: list[fm.RunResult],
    args: argparse.Namespace,
    wall: float,
    ran: int,
) -> str:
    cfg = WorkflowConfig()
    out = [
        "# The fault matrix",
        "",
        f"`.venv/bin/python bench/faults.py --onsets {args.onsets} --seed {args.seed} "
        f"--horizon {args.horizon:g} --markdown docs/fault_matrix.md` "
        f"({len(results)} runs; {ran} run by this invocation in {wall / 60:.0f} min on the 2-core "
        f"VM{', the rest read from its --runs-out record' if ran < len(results) else ''}). Made by "
        "bench/faults.py; do not edit by hand.",
        "",
        table(rows),
        "",
        "## Every run",
        "",
        "| fault | phase | onset (s) | detectable (s) | first stop (s) | peak (N) | safe | "
        "outcome / trip reason |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        out.append(
            f"| {r.fault} | {r.phase} | {r.onset_s:.2f} | {_num(r.detectable_s)} | "
            f"{_num(r.stop_s)} | {r.true_peak_n:.3f} | {'yes' if r.safe(cfg) else '**no**'} | "
            f"{(r.trip_reason or r.outcome or 'cut at the horizon').replace('|', '/')} |"
        )
    return "\n".join(out) + "\n"


def _pair(a: float | None, b: float | None) -> str:
    return "-" if a is None else f"{a:g} / {b:g}"


def _num(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"


def _fmt_windows(phases: dict[str, list[tuple[float, float]]]) -> str:
    return ", ".join(
        f"{p}: {len(w)} windows, {sum(b - a for a, b in w):.1f} s" for p, w in phases.items()
    )


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
