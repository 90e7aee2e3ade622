"""``ards deflection``: the Deflection Detector on an initial and a current stereo pair."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ards.cli import CliError
from ards.cli._vision_io import load_calibration, read_image
from ards.cli.output import JSON_PARENT, emit


def run(args: argparse.Namespace) -> int:
    from ards.vision import DeflectionDetector, load_detector_config

    calib = load_calibration(args.calib)
    config = load_detector_config(args.config)
    images = {
        name: read_image(getattr(args, name), "--" + name.replace("_", "-"))
        for name in ("initial_left", "initial_right", "left", "right")
    }
    detector = DeflectionDetector(calib, config)
    want_masks = args.masks_out is not None
    try:
        detector.set_baseline(images["initial_left"], images["initial_right"])
        result = detector.process(images["left"], images["right"], masks=want_masks)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    out = result.to_dict()
    if want_masks:
        import cv2

        assert result.residual is not None and result.inner_mask is not None
        assert result.outer_mask is not None  # masks=True fills them
        d = Path(args.masks_out)
        d.mkdir(parents=True, exist_ok=True)
        np.save(d / "residual.npy", result.residual)
        cv2.imwrite(str(d / "inner_mask.png"), result.inner_mask)
        cv2.imwrite(str(d / "outer_mask.png"), result.outer_mask)
        out["masks_out"] = str(d)
    why = f" ({result.reason})" if result.reason else ""
    emit(
        args,
        out,
        f"{result.state_name}{why}: dD = {result.d_mean_mm:+.4f} mm "
        f"(inner {result.inner_mean_mm:+.4f}, outer {result.outer_mean_mm:+.4f}; "
        f"threshold {result.threshold_mm} mm; {result.inner_px}/{result.outer_px} px; "
        f"{result.processing_ms:.1f} ms)",
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "deflection",
        parents=[JSON_PARENT],
        help="Deflection Detector: is the flap deflecting between two stereo pairs?",
        description="Depth residual between the initial pair (before drilling) and the current "
        "one, segmented into flap and outer shell; dD = mean inner - mean outer residual, "
        "|dD| > threshold is detachable. Settings: --config (defaults: ards/vision/detector.toml).",
    )
    p.add_argument("--calib", required=True, help="stereo calibration YAML (OpenCV FileStorage)")
    p.add_argument("--initial-left", required=True, help="left image before drilling")
    p.add_argument("--initial-right", required=True, help="right image before drilling")
    p.add_argument("--left", required=True, help="current left image")
    p.add_argument("--right", required=True, help="current right image")
    p.add_argument("--config", help="detector TOML (every setting documented in detector.toml)")
    p.add_argument("--masks-out", help="directory for residual.npy, inner_mask.png, outer_mask.png")
    p.set_defaults(func=run)
