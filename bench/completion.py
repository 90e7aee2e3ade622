"""Latency of Completion Level Recognition per 4K overview frame: patch extraction plus rating
the 32 patches, with onnxruntime (the supervisor's path) and with OpenCV's DNN module running
the same ONNX file. Target: under 10 ms per frame on 2 cores. Prints figures; asserts nothing.

    .venv/bin/python bench/completion.py [--reps 100] [--threads 2] [--model M.onnx] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from ards.completion import CompletionRater, default_model_path, sample_points_px
from ards.completion.patches import extract_patches, to_input

from sim_devices.rendering.labelled_frames import labelled_frames


def interleaved(fns: dict[str, object], reps: int) -> dict[str, np.ndarray]:
    """Times each function once per round, ``reps`` rounds, so that load from other processes
    on the shared machine hits every path alike."""
    for fn in fns.values():
        fn()  # warm-up
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(reps):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append((time.perf_counter() - t0) * 1e3)
    return {name: np.asarray(t) for name, t in times.items()}


def stats(ms: np.ndarray) -> dict[str, float]:
    return {
        "median_ms": round(float(np.median(ms)), 3),
        "p90_ms": round(float(np.percentile(ms, 90)), 3),
        "mean_ms": round(float(ms.mean()), 3),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=100)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--model", type=Path, default=default_model_path())
    ap.add_argument("--seed", type=int, default=77, help="dataset seed of the rendered frame")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    print("rendering a 4K frame...", file=sys.stderr)
    t0 = time.perf_counter()
    frame = next(labelled_frames(args.seed, 1))
    render_ms = (time.perf_counter() - t0) * 1e3  # includes the egg's one-off set-up
    img, pts = frame.image, sample_points_px(frame.calib)

    rater = CompletionRater(args.model, threads=args.threads)
    spec = rater.spec
    patches = extract_patches(img, pts, spec)

    cv2.setNumThreads(args.threads)
    net = cv2.dnn.readNetFromONNX(str(args.model))

    def cv_infer(p: np.ndarray) -> np.ndarray:
        net.setInput(to_input(p))
        return np.clip(net.forward().reshape(-1), 0, 1)

    lv_ort = rater.rate(img, pts)
    lv_cv = cv_infer(extract_patches(img, pts, spec))
    print(f"timing {args.reps} rounds...", file=sys.stderr)
    t = interleaved(
        {
            "extract": lambda: extract_patches(img, pts, spec),
            "ort_infer": lambda: rater.rate_patches(patches),
            "ort_frame": lambda: rater.rate(img, pts),
            "cv_infer": lambda: cv_infer(patches),
            "cv_frame": lambda: cv_infer(extract_patches(img, pts, spec)),
        },
        args.reps,
    )
    t_extract, t_ort_infer, t_ort = t["extract"], t["ort_infer"], t["ort_frame"]
    t_cv_infer, t_cv = t["cv_infer"], t["cv_frame"]

    result = {
        "frame": f"{img.shape[1]}x{img.shape[0]}",
        "points": len(pts),
        "threads": args.threads,
        "reps": args.reps,
        "model": str(args.model),
        "render_first_frame_ms": round(render_ms, 1),
        "extract": stats(t_extract),
        "onnxruntime": {"infer": stats(t_ort_infer), "frame": stats(t_ort)},
        "opencv_dnn": {"infer": stats(t_cv_infer), "frame": stats(t_cv)},
        "max_abs_diff_ort_vs_cv": float(np.abs(np.asarray(lv_ort) - np.asarray(lv_cv)).max()),
        "versions": {"opencv": cv2.__version__, "onnxruntime": _ort_version()},
        "load_average_1min": round(os.getloadavg()[0], 2),  # the machine is shared
    }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(
            f"frame {result['frame']}, {len(pts)} points, {args.threads} threads, {args.reps} reps"
        )
        print(f"  extract patches        median {result['extract']['median_ms']:.2f} ms")
        for name in ("onnxruntime", "opencv_dnn"):
            r = result[name]
            print(
                f"  {name:<12} infer    median {r['infer']['median_ms']:.2f} ms;"
                f" frame (extract + rate) median {r['frame']['median_ms']:.2f} ms,"
                f" p90 {r['frame']['p90_ms']:.2f} ms"
            )
        print(f"  max |onnxruntime - opencv| = {result['max_abs_diff_ort_vs_cv']:.2e}")
        print(f"  (first frame render incl. egg set-up: {render_ms:.0f} ms)")
        print(f"  (load average while timing: {result['load_average_1min']})")
    return 0


def _ort_version() -> str:
    import onnxruntime

    return onnxruntime.__version__


if __name__ == "__main__":
    sys.exit(main())
