"""``ards calibrate``: stereo calibration of the MSCS from chessboard views."""

from __future__ import annotations

import argparse
import logging
import re

from ards.cli import CliError
from ards.cli._vision_io import images_in, read_image
from ards.cli.output import JSON_PARENT, emit

log = logging.getLogger(__name__)


def _board(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise CliError(f"--board {text!r}: expected COLSxROWS of inner corners, e.g. 9x6")
    cols, rows = int(m.group(1)), int(m.group(2))
    if cols < 3 or rows < 3:
        raise CliError(f"--board {text!r}: at least 3x3 inner corners")
    return cols, rows


def run(args: argparse.Namespace) -> int:
    from ards.vision.calibrate import CalibrationError, calibrate_stereo

    cols, rows = _board(args.board)
    if not args.square_mm > 0:
        raise CliError(f"--square-mm {args.square_mm}: must be positive")
    if not args.max_rms > 0:
        raise CliError(f"--max-rms {args.max_rms}: must be positive")
    left_files = images_in(args.left_dir, "--left-dir")
    right_files = images_in(args.right_dir, "--right-dir")
    if len(left_files) != len(right_files):
        raise CliError(
            f"{len(left_files)} images in --left-dir but {len(right_files)} in --right-dir; "
            "views are paired by sorted file name"
        )

    def progress(msg: str) -> None:
        log.info("%s", msg)

    left = [read_image(p, "--left-dir") for p in left_files]
    right = [read_image(p, "--right-dir") for p in right_files]
    names = [f"{a.name}|{b.name}" for a, b in zip(left_files, right_files)]
    try:
        result = calibrate_stereo(
            left,
            right,
            cols,
            rows,
            args.square_mm,
            names=names,
            task_view=args.task_view,
            max_rms_px=args.max_rms,
            progress=progress,
        )
    except CalibrationError as exc:
        raise CliError(str(exc)) from None
    out = result.write_yaml(args.out)
    summary = {"out": str(out), **result.summary()}
    emit(
        args,
        summary,
        f"calibration -> {out}: RMS {result.rms_px:.3f} px (left {result.rms_left_px:.3f}, "
        f"right {result.rms_right_px:.3f}), baseline {result.baseline_mm:.3f} mm, "
        f"{len(result.views_used)} views used, {len(result.views_skipped)} skipped",
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate",
        parents=[JSON_PARENT],
        help="stereo calibration from chessboard views (writes the calibration YAML)",
        description="Calibrate both cameras and the pair from chessboard views (paired by sorted "
        "file name). Refused when the RMS reprojection error exceeds --max-rms. The task frame "
        "is the board in --task-view: origin at its centre, x along its columns, z up.",
    )
    p.add_argument("--left-dir", required=True, help="directory of left images")
    p.add_argument("--right-dir", required=True, help="directory of right images")
    p.add_argument("--board", required=True, help="inner corners COLSxROWS, e.g. 9x6")
    p.add_argument("--square-mm", required=True, type=float, help="square size, mm")
    p.add_argument("--out", required=True, help="calibration YAML to write")
    p.add_argument("--max-rms", type=float, default=1.0, help="refuse above this RMS, px (1.0)")
    p.add_argument("--task-view", type=int, default=0, help="view whose board is the task frame")
    p.set_defaults(func=run)
