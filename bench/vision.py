"""Deflection Detector speed at 540 x 960: the C++ core (ards.vision) side by side, in one run,
with a straightforward Python implementation of the same steps on full frames (cv2 and numpy,
plain SGBM, the code a lab would write first), on the same rendered pairs. Reports frames per
second and latency of the whole detector (rectify, disparity, depth, segmentation,
classification), and how closely the two agree on dD. Prints figures; asserts nothing.

    .venv/bin/python bench/vision.py [--frames 40] [--reference-frames 12] [--json]

Targets (issue 4): at least 60 frames/s on 2 cores and at least 3x the straightforward
pipeline, agreeing on dD within 0.01 mm.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
from ards.vision import DeflectionDetector, DetectorConfig, StereoCalibration

from sim_devices.rendering.drill import DrillBit
from sim_devices.rendering.groove_scene import GrooveScene
from sim_devices.rendering.mscs_rig import simulated_calibration
from sim_devices.rendering.stereo import StereoRenderer
from sim_devices.rendering.task_grid import TaskGrid


def log(msg: str) -> None:
    print(f"[bench/vision] {msg}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------------------------
# The straightforward pipeline (what a lab writes first): full frames, plain SGBM, cv2 + numpy.
# ---------------------------------------------------------------------------------------------


class StraightforwardDetector:
    def __init__(self, calib_path: Path, config: DetectorConfig) -> None:
        fs = cv2.FileStorage(str(calib_path), cv2.FILE_STORAGE_READ)
        k1, d1, k2, d2 = (fs.getNode(n).mat() for n in ("K1", "D1", "K2", "D2"))
        r, t, t_task_cam = (fs.getNode(n).mat() for n in ("R", "T", "T_task_cam"))
        size = (int(fs.getNode("image_width").real()), int(fs.getNode("image_height").real()))
        fs.release()
        r1, r2, p1, p2, self.q, _, _ = cv2.stereoRectify(
            k1, d1, k2, d2, size, r, t, flags=0, alpha=0
        )
        self.maps1 = cv2.initUndistortRectifyMap(k1, d1, r1, p1, size, cv2.CV_16SC2)
        self.maps2 = cv2.initUndistortRectifyMap(k2, d2, r2, p2, size, cv2.CV_16SC2)
        self.cfg = config
        # The path circle and the expected disparity from the calibration, as the C++ does.
        cam_from_task = np.linalg.inv(t_task_cam)
        ang = np.linspace(0, 2 * np.pi, 96, endpoint=False)
        c = np.asarray(config.path.centre_task_mm, np.float64)

        def project(radius: float) -> np.ndarray:
            pts = np.stack(
                [
                    c[0] + radius * np.cos(ang),
                    c[1] + radius * np.sin(ang),
                    c[2] + 0 * ang,
                    1 + 0 * ang,
                ]
            )
            pc = r1 @ (cam_from_task @ pts)[:3]
            return np.stack(
                [p1[0, 0] * pc[0] / pc[2] + p1[0, 2], p1[1, 1] * pc[1] / pc[2] + p1[1, 2]], 1
            )

        centre = r1 @ (cam_from_task @ np.array([*c, 1.0]))[:3]
        f, b = p1[0, 0], -p2[0, 3] / p2[0, 0]
        d_c = f * b / centre[2] + (p1[0, 2] - p2[0, 2])
        seg = config.segmentation
        w, h = size
        self.inner_seed = np.zeros((h, w), np.uint8)
        self.outer_seed = np.full((h, w), 255, np.uint8)
        r_mm = config.path.radius_mm
        cv2.fillPoly(
            self.inner_seed, [np.round(project(r_mm - seg.inner_margin_mm)).astype(np.int32)], 255
        )
        cv2.fillPoly(
            self.outer_seed, [np.round(project(r_mm + seg.outer_margin_mm)).astype(np.int32)], 0
        )
        s = config.stereo.sgbm
        bs = s.block_size
        num = s.num_disparities
        self.sgbm = cv2.StereoSGBM_create(
            minDisparity=round(d_c) - num // 2,
            numDisparities=num,
            blockSize=bs,
            P1=8 * bs * bs,
            P2=32 * bs * bs,
            disp12MaxDiff=s.disp12_max_diff,
            preFilterCap=s.pre_filter_cap,
            uniquenessRatio=s.uniqueness_ratio,
            speckleWindowSize=s.speckle_window_size,
            speckleRange=s.speckle_range,
            mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
        )
        self.min_disp = round(d_c) - num // 2
        self.kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * seg.erode_px + 1,) * 2)
        self.base_depth: np.ndarray | None = None
        self.base_shell: np.ndarray | None = None

    def _depth(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lr = cv2.remap(left, *self.maps1, cv2.INTER_LINEAR)
        rr = cv2.remap(right, *self.maps2, cv2.INTER_LINEAR)
        disp = self.sgbm.compute(
            cv2.cvtColor(lr, cv2.COLOR_BGR2GRAY), cv2.cvtColor(rr, cv2.COLOR_BGR2GRAY)
        )
        disp = disp.astype(np.float32) / 16.0
        xyz = cv2.reprojectImageTo3D(disp, self.q)
        z = xyz[..., 2].copy()
        z[disp < self.min_disp] = np.nan
        return z, lr

    def _shell(self, bgr: np.ndarray) -> np.ndarray:
        h = self.cfg.segmentation.shell_hsv
        return cv2.inRange(cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV), tuple(h[:3]), tuple(h[3:]))

    def set_baseline(self, left: np.ndarray, right: np.ndarray) -> None:
        self.base_depth, lr = self._depth(left, right)
        self.base_shell = self._shell(lr)

    def process(self, left: np.ndarray, right: np.ndarray) -> dict[str, float]:
        t0 = time.perf_counter()
        z, lr = self._depth(left, right)
        residual = z - self.base_depth
        shell = self._shell(lr) & self.base_shell
        flood = lr.copy()
        flood[shell == 0] = 0
        shell = cv2.erode(shell, self.kernel)
        markers = np.zeros(shell.shape, np.int32)
        markers[(self.inner_seed > 0) & (shell > 0)] = 1
        markers[(self.outer_seed > 0) & (shell > 0)] = 2
        cv2.watershed(flood, markers)
        ok = (shell > 0) & np.isfinite(residual)
        inner = residual[(markers == 1) & ok]
        outer = residual[(markers == 2) & ok]
        thr = self.cfg.classifier.outlier_mm
        inner = inner[np.abs(inner - np.median(inner)) <= thr]
        outer = outer[np.abs(outer - np.median(outer)) <= thr]
        d = float(inner.mean() - outer.mean())
        return {
            "d_mean_mm": d,
            "inner_px": int(inner.size),
            "outer_px": int(outer.size),
            "ms": (time.perf_counter() - t0) * 1e3,
        }


# ---------------------------------------------------------------------------------------------


def render_frames(n: int, seed: int, tmp: Path):
    calib = simulated_calibration()
    path = calib.write_yaml(tmp / "bench_mscs.yaml")
    grid = TaskGrid.covering(calib)
    scene = GrooveScene()
    renderer = StereoRenderer(calib, grid, scene.shell(grid), seed=seed)
    initial = renderer.render(scene.colour(grid, seed, drilled=False), noise_sigma=2.0)
    colour = scene.colour(grid, seed)
    rng = np.random.default_rng(seed)
    frames, truth = [], []
    for i in range(n):
        defl = float(rng.choice([0.0, 0.05, 0.08, 0.15, 0.3]))
        hinge = float(rng.uniform(0, 360)) if i % 3 == 2 else None
        h = scene.height(grid, deflection_mm=defl, hinge_deg=hinge)
        drill = None
        if i % 2:
            x, y = rng.uniform(-3, 3, 2)
            g = grid
            z = float(h[round((y - g.y0_mm) / g.res_mm), round((x - g.x0_mm) / g.res_mm)])
            drill = DrillBit((float(x), float(y), z))
        frames.append(renderer.render(colour, h, drill=drill, noise_sigma=2.0))
        truth.append(defl)
    return path, initial, frames, truth


def time_renderer(seed: int, reps: int = 20) -> dict[str, dict[str, float]]:
    """sim_devices.rendering.stereo: a stereo pair with a deflected flap, the drill bit, noise and
    gain, as a full render, through the ``changed`` fast path (the window around the path traced
    anew) and for a scene that did not change since the last frame (only the bit and the noise)."""
    calib = simulated_calibration()
    grid = TaskGrid.covering(calib)
    scene = GrooveScene()
    renderer = StereoRenderer(calib, grid, scene.shell(grid), seed=seed)
    colour = scene.colour(grid, seed)
    h = scene.height(grid, deflection_mm=0.2)
    res = grid.res_mm
    rows = slice(round((-4.8 - grid.y0_mm) / res), round((4.8 - grid.y0_mm) / res))
    cols = slice(round((-4.8 - grid.x0_mm) / res), round((4.8 - grid.x0_mm) / res))
    drill = DrillBit((1.0, 0.5, float(h[rows, cols].max())))
    renderer.render(colour, h)
    out = {}
    nothing = (slice(0, 0), slice(0, 0))
    cases = (
        ("full", None),
        ("changed_region", (rows, cols)),  # the flap moved: its window is traced anew
        ("unchanged_scene", nothing),  # only the bit, fresh gain and noise over the window
    )
    for name, changed in cases:
        ms = []
        for _ in range(reps):
            t0 = time.perf_counter()
            renderer.render(
                colour,
                h,
                drill=drill,
                gain=1.02,
                noise_sigma=2.0,
                changed=changed,
                refresh=(rows, cols),
            )
            ms.append((time.perf_counter() - t0) * 1e3)
        out[name] = summarise(ms)
    return out


def summarise(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {
        "median_ms": round(float(np.median(a)), 3),
        "p90_ms": round(float(np.percentile(a, 90)), 3),
        "mean_ms": round(float(a.mean()), 3),
    }


def run_cpp(path: Path, initial, frames, reps: int) -> dict:
    det = DeflectionDetector(StereoCalibration.load(path))
    det.set_baseline(*initial)
    det.process(*frames[0])  # warm-up
    results, wall, cpu = [], [], []
    stages: dict[str, list[float]] = {}
    for k in range(reps):
        left, right = frames[k % len(frames)]
        c0, t0 = time.process_time(), time.perf_counter()
        r = det.process(left, right)
        wall.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
        for name, v in r.stage_ms.items():
            stages.setdefault(name, []).append(v)
        if k < len(frames):
            results.append(r)
    # Throughput with two frames in flight (one detector per thread; the GIL is released).
    dets = [det, DeflectionDetector(StereoCalibration.load(path))]
    dets[1].set_baseline(*initial)
    count = [0, 0]

    def worker(i: int) -> None:
        for k in range(i, reps, 2):
            dets[i].process(*frames[k % len(frames)])
            count[i] += 1

    t0 = time.perf_counter()
    threads = [threading.Thread(target=worker, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    two = time.perf_counter() - t0
    return {
        "latency": summarise(wall),
        "cpu_ms_per_frame": summarise(cpu),
        "fps_one_stream": round(1000.0 / float(np.median(wall)), 1),
        "fps_two_threads": round(sum(count) / two, 1),
        "stage_median_ms": {k: round(float(np.median(v)), 3) for k, v in stages.items()},
        "results": results,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=40, help="C++ detector runs (cycling the pairs)")
    ap.add_argument(
        "--reference-frames", type=int, default=12, help="distinct pairs, and Python runs"
    )
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.frames < 2 or args.reference_frames < 1:
        print("bench/vision: --frames must be >= 2 and --reference-frames >= 1", file=sys.stderr)
        return 2
    tmp = Path(os.environ.get("TMPDIR", "/tmp"))
    log(f"rendering {args.reference_frames} stereo pairs (540 x 960)")
    path, initial, frames, truth = render_frames(args.reference_frames, args.seed, tmp)
    log(f"C++ detector: {args.frames} frames")
    cpp = run_cpp(path, initial, frames, args.frames)
    log(f"straightforward Python: {len(frames)} frames")
    ref = StraightforwardDetector(path, DetectorConfig())
    ref.set_baseline(*initial)
    ref.process(*frames[0])  # warm-up
    py = [ref.process(*f) for f in frames]
    log("renderer (sim_devices.rendering.stereo)")
    render_ms = time_renderer(args.seed)
    diffs = [abs(c.d_mean_mm - p["d_mean_mm"]) for c, p in zip(cpp["results"], py)]
    err_cpp = [abs(c.d_mean_mm - t) for c, t in zip(cpp["results"], truth)]
    err_py = [abs(p["d_mean_mm"] - t) for p, t in zip(py, truth)]
    py_lat = summarise([p["ms"] for p in py])
    out = {
        "image": "540x960",
        "cores": os.cpu_count(),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "cpp": {k: v for k, v in cpp.items() if k != "results"},
        "python_straightforward": {
            "latency": py_lat,
            "fps": round(1000.0 / py_lat["median_ms"], 1),
        },
        "speedup_latency": round(py_lat["median_ms"] / cpp["latency"]["median_ms"], 2),
        "dD_agreement_mm": {
            "max_abs_diff": round(max(diffs), 4),
            "mean_abs_diff": round(float(np.mean(diffs)), 4),
        },
        "dD_error_vs_truth_mm": {
            "cpp_max": round(max(err_cpp), 4),
            "python_max": round(max(err_py), 4),
            "note": "truth = the rendered mean flap deflection; hinged flaps are partly occluded",
        },
        "states_agree": sum(
            int(c.state == (1 if abs(p["d_mean_mm"]) > 0.12 else 0))
            for c, p in zip(cpp["results"], py)
        ),
        "frames_compared": len(frames),
        "renderer_ms_per_pair": render_ms,
    }
    if args.json:
        print(json.dumps(out))
    else:
        c = out["cpp"]
        lat, cpu = c["latency"], c["cpu_ms_per_frame"]
        agree, vs = out["dD_agreement_mm"], out["dD_error_vs_truth_mm"]
        py_fps = out["python_straightforward"]["fps"]
        print(
            f"C++ detector: median {lat['median_ms']:.1f} ms (p90 {lat['p90_ms']:.1f}), "
            f"{c['fps_one_stream']:.0f} fps one stream, {c['fps_two_threads']:.0f} fps two "
            f"threads; CPU {cpu['median_ms']:.1f} ms/frame"
        )
        print(f"  stages (median ms): {c['stage_median_ms']}")
        print(
            f"Python (full frames, plain SGBM): median {py_lat['median_ms']:.1f} ms, {py_fps} fps"
        )
        print(f"speed-up (latency): {out['speedup_latency']:.1f}x")
        print(
            f"dD agreement: max |C++ - Python| = {agree['max_abs_diff']:.4f} mm over "
            f"{len(frames)} frames; vs truth: C++ max {vs['cpp_max']:.4f}, "
            f"Python max {vs['python_max']:.4f} mm"
        )
        rm = out["renderer_ms_per_pair"]
        print(
            f"renderer: {rm['full']['median_ms']:.1f} ms per pair full, "
            f"{rm['changed_region']['median_ms']:.1f} ms with the changed-region fast path, "
            f"{rm['unchanged_scene']['median_ms']:.1f} ms for a scene that did not change"
        )
        print(f"(load average {out['load_average_1min']} on {out['cores']} cores while measuring)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
