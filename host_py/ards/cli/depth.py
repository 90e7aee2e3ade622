"""``ards depth``: a depth map (float32 mm, NaN invalid) in the left rectified frame of a pair."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from ards.cli import CliError
from ards.cli._vision_io import finite_stats, load_calibration, read_image
from ards.cli.output import JSON_PARENT, emit


def _roi(text: str | None) -> tuple[int, int, int, int] | None:
    if text is None:
        return None
    try:
        x, y, w, h = (int(v) for v in text.split(","))
    except ValueError:
        raise CliError(f"--roi {text!r}: expected X,Y,W,H (integers)") from None
    if w <= 0 or h <= 0:
        raise CliError(f"--roi {text!r}: width and height must be positive")
    return x, y, w, h


def run(args: argparse.Namespace) -> int:
    from ards.vision import DepthEstimator, load_detector_config

    calib = load_calibration(args.calib)
    config = load_detector_config(args.config)
    left = read_image(args.left, "--left")
    right = read_image(args.right, "--right")
    estimator = DepthEstimator(calib, config.stereo)
    t0 = time.perf_counter()
    try:
        depth = estimator.depth(left, right, _roi(args.roi))
    except ValueError as exc:
        raise CliError(str(exc)) from None
    ms = (time.perf_counter() - t0) * 1e3
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.save(out, depth.astype(np.float32))
    summary = {
        "out": str(out),
        "shape": list(depth.shape),
        "units": "mm, Z in the left rectified camera; NaN invalid",
        "baseline_mm": calib.baseline_mm,
        "processing_ms": ms,
        **{
            f"depth_{k}" if k not in ("valid_px", "valid_fraction") else k: v
            for k, v in finite_stats(depth).items()
        },
    }
    med = summary["depth_median"]
    emit(
        args,
        summary,
        f"depth {depth.shape[1]}x{depth.shape[0]} -> {out}: "
        f"{summary['valid_fraction']:.1%} valid, median "
        f"{'n/a' if med is None else f'{med:.3f} mm'} ({ms:.0f} ms)",
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "depth",
        parents=[JSON_PARENT],
        help="depth map of a stereo pair (float32 mm, NaN invalid)",
        description="Rectify the pair with the calibration, run SGBM plus sub-pixel refinement "
        "and write the depth (mm, Z in the left rectified camera, NaN invalid) as .npy.",
    )
    p.add_argument("--calib", required=True, help="stereo calibration YAML (OpenCV FileStorage)")
    p.add_argument("--left", required=True, help="left image")
    p.add_argument("--right", required=True, help="right image")
    p.add_argument("--out", required=True, help="output .npy (float32, rectified left frame)")
    p.add_argument(
        "--config", help="detector TOML whose [stereo] settings to use (default: built in)"
    )
    p.add_argument("--roi", help="only this region of the rectified left image: X,Y,W,H")
    p.set_defaults(func=run)
