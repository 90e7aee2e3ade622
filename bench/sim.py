"""Benchmark of the simulated world: what one simulated trial costs in wall time.

Measures, on this machine:
* physics: wall time per simulated second while drilling (a scripted pass at 1 mm/s feed), while
  palpating (pressing a flap at 0.05 mm/s) and with the tip in the air, each including the sim
  arm's command handling and ARM_STATE building;
* one stereo pair (scene update + MSCS render) while the flap is pressed (it moves and the egg
  sinks on its clamp every frame), the scene update alone, and a pair of a still scene;
* one 4K overview frame;
* the Deflection Detector on one pair, when the vision core is built (not part of the sim, but
  the lockstep budget needs it).

Then the implied wall time of a 2000 s trial: 72 % drilling / 28 % palpation (the paper's
average), stereo at ``--stereo-hz-palpation`` (20) and ``--stereo-hz-drilling`` (2) Hz, one
overview frame per 25 s cycle.

The budget (issue 5: a trial of about 2000 s in under 100 s of wall time on 2 cores) is set here
as shares of the 200 core-seconds two cores give in 100 s, each checked against what was
measured (a part's wall time here is its time on one core):

* physics (``world.step``), on the lockstep's main core: 15 %;
* stereo renders, in the vision process on the other core: 30 %;
* overview frames: 5 %;
* the rest, 50 %, is the supervisor side's (sampler driver, Deflection Detector, CNN,
  supervisor).

Fitting the core-seconds is necessary, not sufficient: while palpating the world waits for every
frame, so the cores are not both busy all the time. ``bench/trial.py`` measures the whole trial.

The allowance per pair follows from how many pairs the trial takes; for the paper's 28 %
palpation at 20 Hz that is 11 200 pairs, and no renderer of 540 x 960 pairs at ~2.5 ms each is in
sight, so ``--palpation-fraction`` defaults to the share the simulator's own trials show
(``ards campaign``: about 6 %) and the paper's mix is printed beside it.

    .venv/bin/python bench/sim.py            # a table
    .venv/bin/python bench/sim.py --json     # the same figures as JSON
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sim_devices.devices.arm import MODE_MOVE_TO, MODE_VELOCITY
from sim_devices.scoring import scorer
from sim_devices.scripted import Driver, drill_pass, path_below_surface
from sim_devices.world import World


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def bench_drilling(seconds: float) -> dict[str, float]:
    world = World("fresh", 11)
    t_sim = 0.0
    t_wall = 0.0
    depth = 0.0
    while t_sim < seconds:
        depth += 0.04
        path = path_below_surface(world, lambda t, d=depth: 0.0 * t + d)
        w0, s0 = time.perf_counter(), world.t
        drill_pass(world, path, feed_mm_s=1.0)
        t_wall += time.perf_counter() - w0
        t_sim += world.t - s0
    return {"sim_s": t_sim, "wall_s": t_wall, "us_per_sim_ms": t_wall / t_sim * 1e3}


def bench_physics_only(seconds: float) -> dict[str, float]:
    """world.step alone while the tip follows a circle in the groove (no script overhead)."""
    world = World("near-complete-attached", 12)
    drv = Driver(world)
    r = 4.0
    zs = scorer.surface_z(world, r, 0.0)
    drv.move_to((r, 0.0, zs + 0.3), spindle=True)
    drv.move_to((r, 0.0, zs - 0.30), speed=0.2, spindle=True)
    steps = round(seconds / 0.01)
    wall = 0.0
    chunks = []  # wall time of each simulated second: the fastest is the least disturbed
    chunk = 0.0
    for k in range(steps):
        ang = (k + 1) * 0.01 * 1.0 / r  # 1 mm/s along the circle
        z = float(scorer.surface_z(world, r * math.cos(ang), r * math.sin(ang))) - 0.33
        drv.send(
            MODE_MOVE_TO,
            target=(r * math.cos(ang), r * math.sin(ang), z),
            max_speed=1.5,
            spindle=True,
        )
        t0 = time.perf_counter()
        world.step(0.01)
        dt = time.perf_counter() - t0
        wall += dt
        chunk += dt
        if (k + 1) % 100 == 0:
            chunks.append(chunk)
            chunk = 0.0
    return {
        "sim_s": seconds,
        "wall_s": wall,
        "us_per_sim_ms": wall / seconds * 1e3,
        "us_per_sim_ms_best_second": min(chunks) * 1e3 if chunks else math.nan,
    }


def bench_palpation(seconds: float) -> dict[str, float]:
    world = World("detachable", 13)
    drv = Driver(world)
    zs = scorer.surface_z(world, 3.3, 0.0)
    drv.move_to((3.3, 0.0, zs + 0.02))
    wall = 0.0
    steps = round(seconds / 0.01)
    for k in range(steps):
        if k % 10 == 0:
            drv.send(MODE_VELOCITY, velocity=(0, 0, -0.05), max_speed=0.05)
        t0 = time.perf_counter()
        world.step(0.01)
        wall += time.perf_counter() - t0
    return {"sim_s": seconds, "wall_s": wall, "us_per_sim_ms": wall / seconds * 1e3}


def bench_idle(seconds: float) -> dict[str, float]:
    world = World("fresh", 14)
    t0 = time.perf_counter()
    world.step(seconds)
    wall = time.perf_counter() - t0
    return {"sim_s": seconds, "wall_s": wall, "us_per_sim_ms": wall / seconds * 1e3}


def bench_stereo(frames: int) -> dict[str, float]:
    world = World("near-complete-attached", 15)
    t0 = time.perf_counter()
    cam = world.stereo_camera()
    setup = time.perf_counter() - t0
    cam.read()
    pair, update, still = [], [], []
    for k in range(frames):
        world.step(0.05)
        # A press as palpation gives it, frame by frame: the flap 2.5 um lower (0.05 mm/s), the
        # force 0.02 N higher (the egg sinks on its clamp), the groove repainted as drilling does.
        state = world.state()  # shown to the cameras until the next step
        g = state.groove
        floor = np.array(g.floor)
        floor[:8] += 0.01 * (k + 1)
        pose = replace(
            state.pose,
            flap_q=state.pose.flap_q + np.array([0.0025 * (k + 1), 0.0, 0.0]),
            clamp_shift_mm=0.02 * (k + 1) / world.scenario.egg.clamp_n_mm,
        )
        world.show(replace(state, pose=pose, groove=replace(g, floor=floor)))
        t0 = time.perf_counter()
        cam.scene.update()
        update.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        frame = cam.read()
        pair.append(time.perf_counter() - t0)
        assert frame is not None
    for _ in range(frames):  # nothing moves but the lighting and the noise
        world.step(0.05)
        t0 = time.perf_counter()
        assert cam.read() is not None
        still.append(time.perf_counter() - t0)
    out = {
        "setup_s": setup,
        "pair_ms": float(np.median(pair) * 1e3),
        "still_pair_ms": float(np.median(still) * 1e3),
        "scene_update_ms": float(np.median(update) * 1e3),
    }
    try:
        import ards.vision as vision
    except ImportError:
        return out
    with tempfile.TemporaryDirectory() as tmp:
        det = vision.DeflectionDetector(cam.write_calibration(Path(tmp) / "mscs.yaml"))
    det.set_baseline(frame.left, frame.right)
    times = []
    for _ in range(frames):
        t0 = time.perf_counter()
        det.process(frame.left, frame.right)
        times.append(time.perf_counter() - t0)
    out["detector_ms"] = float(np.median(times) * 1e3)
    return out


def bench_overview(frames: int) -> dict[str, float]:
    world = World("near-complete-attached", 16)
    cam = world.overview_camera()
    times = []
    for _ in range(frames):
        world.step(0.04)
        t0 = time.perf_counter()
        cam.read()
        times.append(time.perf_counter() - t0)
    return {"frame_ms": float(np.median(times) * 1e3)}


PAPER_PALPATION_FRACTION = 0.28  # Table 1: 28.1 % of 2052 s
BUDGET_SHARES = {"physics": 0.15, "stereo": 0.30, "overview": 0.05}  # of 2 x --budget-s


def estimate(res: dict[str, Any], args: argparse.Namespace, palp_fraction: float) -> dict:
    """The sim's wall time over a trial of --trial-s with this palpation share, and the
    budget's allowance for each part (measured <= allowed: within budget)."""
    T = args.trial_s
    t_palp = T * palp_fraction
    t_drill = T - t_palp
    phys = (
        t_drill * res["drilling_physics"]["us_per_sim_ms"]
        + t_palp * res["palpation_physics"]["us_per_sim_ms"]
    ) / 1e3
    stereo = res["stereo"]
    n_pairs = t_palp * args.stereo_hz_palpation + t_drill * args.stereo_hz_drilling
    n_overview = t_drill / args.cycle_s
    render = n_pairs * stereo["pair_ms"] / 1e3
    detect = n_pairs * stereo.get("detector_ms", 0.0) / 1e3
    overview = n_overview * res["overview"]["frame_ms"] / 1e3
    allowed = {k: v * 2 * args.budget_s for k, v in BUDGET_SHARES.items()}  # 2 cores
    return {
        "trial_s": T,
        "palpation_fraction": palp_fraction,
        "physics_wall_s": phys,
        "stereo_pairs": n_pairs,
        "stereo_render_wall_s": render,
        "detector_wall_s": detect,
        "overview_wall_s": overview,
        "sim_total_wall_s": phys + render + overview,
        "with_detector_wall_s": phys + render + overview + detect,
        "budget_s": args.budget_s,
        "allowed_wall_s": allowed,
        "allowed_per_unit": {
            "physics_us_per_sim_ms": allowed["physics"] / T * 1e3,
            "stereo_pair_ms": allowed["stereo"] / n_pairs * 1e3 if n_pairs else math.inf,
            "overview_frame_ms": allowed["overview"] / n_overview * 1e3 if n_overview else math.inf,
        },
        "within": {
            "physics": phys <= allowed["physics"],
            "stereo": render <= allowed["stereo"],
            "overview": overview <= allowed["overview"],
        },
    }


def budget_lines(e: dict[str, Any]) -> list[str]:
    per, ok = e["allowed_per_unit"], e["within"]

    def mark(part: str) -> str:
        return "within" if ok[part] else "OVER"

    return [
        f"budget, {100 * e['palpation_fraction']:.0f} % palpation ({2 * e['budget_s']:.0f}"
        f" core-s for a {e['trial_s']:.0f} s trial): physics {e['physics_wall_s']:.1f} of"
        f" {e['allowed_wall_s']['physics']:.0f} s ({per['physics_us_per_sim_ms']:.1f} us/simulated"
        f" ms allowed) {mark('physics')}; stereo {e['stereo_render_wall_s']:.1f} of"
        f" {e['allowed_wall_s']['stereo']:.0f} s ({e['stereo_pairs']:.0f} pairs,"
        f" {per['stereo_pair_ms']:.1f} ms each allowed) {mark('stereo')}; overview"
        f" {e['overview_wall_s']:.1f} of {e['allowed_wall_s']['overview']:.0f} s"
        f" {mark('overview')}"
    ]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--drill-s", type=float, default=50.0, help="simulated seconds of drilling")
    ap.add_argument("--frames", type=int, default=10, help="stereo / overview frames to time")
    ap.add_argument("--trial-s", type=float, default=2000.0)
    ap.add_argument(
        "--palpation-fraction",
        type=float,
        default=0.06,
        help="share of the trial spent palpating (the simulator's campaigns: about 0.06; "
        "the paper's 0.28 is printed beside it)",
    )
    ap.add_argument("--stereo-hz-palpation", type=float, default=20.0)
    ap.add_argument(
        "--stereo-hz-drilling",
        type=float,
        default=1.0,
        help="the exception monitor's rate (the lockstep runtime's vision_monitor_hz)",
    )
    ap.add_argument("--budget-s", type=float, default=100.0, help="wall time for --trial-s")
    ap.add_argument("--cycle-s", type=float, default=25.0, help="one drilling cycle (overview)")
    args = ap.parse_args()
    if args.drill_s <= 0 or args.frames <= 0 or args.trial_s <= 0 or args.budget_s <= 0:
        ap.error("--drill-s, --frames, --trial-s and --budget-s must be positive")
    if not 0 <= args.palpation_fraction <= 1:
        ap.error(f"--palpation-fraction {args.palpation_fraction}: must be 0..1")
    res: dict[str, Any] = {}
    log("drilling (scripted passes) ...")
    res["drilling_scripted"] = bench_drilling(args.drill_s)
    log("drilling (world.step only) ...")
    res["drilling_physics"] = bench_physics_only(min(args.drill_s, 30.0))
    log("palpation ...")
    res["palpation_physics"] = bench_palpation(20.0)
    log("idle ...")
    res["idle_physics"] = bench_idle(60.0)
    log("stereo pairs ...")
    res["stereo"] = bench_stereo(args.frames)
    log("overview frames ...")
    res["overview"] = bench_overview(max(3, args.frames // 3))

    res["trial_estimate"] = estimate(res, args, args.palpation_fraction)
    res["trial_estimate_paper_mix"] = estimate(res, args, PAPER_PALPATION_FRACTION)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    r: dict[str, Any] = res
    e = r["trial_estimate"]
    stereo, T = r["stereo"], args.trial_s
    lines = [
        f"physics, drilling   {r['drilling_physics']['us_per_sim_ms']:6.1f} us/simulated ms"
        f" (world.step only; least disturbed second"
        f" {r['drilling_physics']['us_per_sim_ms_best_second']:.1f})",
        f"  with the script   {r['drilling_scripted']['us_per_sim_ms']:6.1f} us/simulated ms",
        f"physics, palpation  {r['palpation_physics']['us_per_sim_ms']:6.1f} us/simulated ms",
        f"physics, idle       {r['idle_physics']['us_per_sim_ms']:6.1f} us/simulated ms",
        f"stereo pair         {stereo['pair_ms']:6.1f} ms while pressing"
        f" (scene update {stereo['scene_update_ms']:.1f} ms; a still scene"
        f" {stereo['still_pair_ms']:.1f} ms)",
    ]
    if "detector_ms" in stereo:
        lines.append(f"detector            {stereo['detector_ms']:6.1f} ms per pair")
    lines.append(f"4K overview frame   {r['overview']['frame_ms']:6.1f} ms")
    lines.append(
        f"a {T:.0f} s trial, {100 * e['palpation_fraction']:.0f} % palpation:"
        f" physics {e['physics_wall_s']:.1f} s, {e['stereo_pairs']:.0f} pairs"
        f" {e['stereo_render_wall_s']:.1f} s, overview {e['overview_wall_s']:.1f} s -> sim"
        f" {e['sim_total_wall_s']:.1f} s; with the detector {e['with_detector_wall_s']:.1f} s"
    )
    lines += budget_lines(e)
    lines += budget_lines(r["trial_estimate_paper_mix"])
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
