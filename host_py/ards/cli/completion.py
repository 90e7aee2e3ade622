"""``ards completion``: the completion-level CNN's dataset, training, rating and evaluation.

ards completion dataset  --out DIR --images N --seed S      render a simulated dataset
ards completion train    --data DIR --out MODEL.onnx --seed S   (needs the `train` extra)
ards completion rate     --image IMG --points POINTS.json --json
ards completion evaluate --data DIR [--model MODEL.onnx] --json
ards completion render   --out IMG --seed S [--level L]      one simulated frame to try `rate`
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from ards.cli import CliError
from ards.cli.output import JSON_PARENT, emit, progress_bar
from ards.drill_path import RADIUS_MM


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "completion",
        help="completion-level CNN: dataset, train, rate, evaluate",
        description="Completion Level Recognition: rate the sample points from the overview image.",
    )
    p.set_defaults(func=lambda args: p.print_help() or 2)
    cmds = p.add_subparsers(dest="completion_command", metavar="ACTION")

    d = cmds.add_parser(
        "dataset",
        parents=[JSON_PARENT],
        help="render a simulated dataset (images + annotations.jsonl)",
    )
    d.add_argument("--out", required=True, type=Path, help="new dataset directory")
    d.add_argument("--images", required=True, type=int, help="number of images")
    d.add_argument("--seed", required=True, type=int, help="dataset seed (eggs are seed*100000+i)")
    d.add_argument("--images-per-egg", type=int, default=2, help="completion states per egg")
    d.add_argument("--full-frame", action="store_true", help="write 4K frames, not crops")
    d.add_argument("--margin-mm", type=float, default=2.0, help="crop margin beyond the points")
    d.add_argument("--format", choices=("png", "jpg"), default="png", help="image format")
    d.add_argument(
        "--look", choices=("eggshell", "bone"), default="eggshell", help="specimen's look"
    )
    d.add_argument(
        "--path-radius-mm", type=float, default=4.0, help="drilling circle (mouse skull: 2.0)"
    )
    d.add_argument(
        "--point-jitter-mm", type=float, default=0.03, help="annotation error of the points (sd)"
    )
    d.set_defaults(func=run_dataset)

    t = cmds.add_parser(
        "train", parents=[JSON_PARENT], help="train the CNN and export ONNX (needs torch and onnx)"
    )
    t.add_argument("--data", required=True, type=Path, help="dataset directory")
    t.add_argument("--out", required=True, type=Path, help="output model, .onnx")
    t.add_argument("--seed", type=int, default=0, help="training seed")
    t.add_argument("--epochs", type=int, default=16)
    t.add_argument("--batch-size", type=int, default=128)
    t.add_argument("--learning-rate", type=float, default=3e-3)
    t.add_argument("--threads", type=int, default=2, help="torch threads")
    t.set_defaults(func=run_train)

    r = cmds.add_parser("rate", parents=[JSON_PARENT], help="rate the sample points of one image")
    r.add_argument("--image", required=True, type=Path, help="overview image (BGR, any size)")
    src = r.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--points", type=Path, help='JSON: [[x, y], ...] or {"points_px": [[x, y], ...]}'
    )
    src.add_argument("--calibration", type=Path, help="overview calibration JSON")
    r.add_argument("--model", type=Path, help="ONNX model (default: the shipped one)")
    r.add_argument(
        "--path-radius-mm",
        type=float,
        help="drilling circle of --points (default 4; a --calibration's)",
    )
    r.add_argument("--threads", type=int, default=2, help="onnxruntime threads")
    r.set_defaults(func=run_rate)

    e = cmds.add_parser(
        "evaluate",
        parents=[JSON_PARENT],
        help="accuracy of a model on a dataset, by completion band",
    )
    e.add_argument("--data", required=True, type=Path, help="dataset directory")
    e.add_argument("--model", type=Path, help="ONNX model (default: the shipped one)")
    e.add_argument(
        "--path-radius-mm", type=float, help="drilling circle (default: the dataset.json's, else 4)"
    )
    e.set_defaults(func=run_evaluate)

    g = cmds.add_parser(
        "render",
        parents=[JSON_PARENT],
        help="render one simulated overview frame and its calibration",
    )
    g.add_argument("--out", required=True, type=Path, help="image to write (.png)")
    g.add_argument("--seed", type=int, default=0, help="egg seed")
    g.add_argument("--level", type=float, help="one completion level all round (default random)")
    g.add_argument("--calibration-out", type=Path, help="write the calibration JSON here")
    g.set_defaults(func=run_render)


def _progress(label: str, args: argparse.Namespace) -> Any:
    """A ``report(i, n)`` callback drawing a progress bar (none under --json)."""
    bar: Any = None

    def report(i: int, n: int) -> None:
        nonlocal bar
        if bar is None:
            bar = progress_bar(n, label, unit="image", disable=args.json)
        bar.update(i - bar.n)
        if i == n:
            bar.close()

    return report


def _emit(args: argparse.Namespace, data: dict[str, Any], text: str) -> None:
    emit(args, data, text, indent=2)


def run_dataset(args: argparse.Namespace) -> int:
    from ards.completion.dataset import DatasetError, write_dataset

    if args.images < 1:
        raise CliError(f"--images {args.images}: need at least 1")
    if args.images_per_egg < 1:
        raise CliError(f"--images-per-egg {args.images_per_egg}: need at least 1")
    if args.margin_mm <= 0 or args.point_jitter_mm < 0:
        raise CliError("--margin-mm must be > 0 and --point-jitter-mm >= 0")
    # The simulator is the data source here, as a lab's rig would be; nothing else in ards
    # imports it.
    from sim_devices.rendering.labelled_frames import dataset_info, labelled_frames

    per_egg, jitter = args.images_per_egg, args.point_jitter_mm
    if args.path_radius_mm <= 0:
        raise CliError(f"--path-radius-mm {args.path_radius_mm}: must be > 0")
    specimen = {"look": args.look, "path_radius_mm": args.path_radius_mm}
    report = _progress("images", args)
    try:
        summary = write_dataset(
            args.out,
            labelled_frames(args.seed, args.images, per_egg, jitter, **specimen),
            dataset_info(args.seed, args.images, per_egg, jitter, **specimen),
            crop_margin_mm=None if args.full_frame else args.margin_mm,
            ext="." + args.format,
            progress=lambda n: report(n, args.images),
        )
    except DatasetError as exc:
        raise CliError(str(exc)) from None
    _emit(args, summary, f"wrote {args.images} images to {args.out} ({summary['kinds']})")
    return 0


def run_train(args: argparse.Namespace) -> int:
    from ards.completion.dataset import DatasetError
    from ards.completion.train import TrainConfig, TrainError, train

    if args.epochs < 1 or args.batch_size < 1:
        raise CliError("--epochs and --batch-size must be >= 1")
    if args.out.suffix != ".onnx":
        raise CliError(f"--out {args.out}: expected a .onnx file name")
    cfg = TrainConfig(
        seed=args.seed,
        epochs=args.epochs,
        batch_size=args.batch_size,
        learning_rate=args.learning_rate,
        threads=args.threads,
    )
    try:
        summary = train(args.data, args.out, cfg)
    except (DatasetError, TrainError) as exc:
        raise CliError(str(exc)) from None
    vm = summary["val_metrics"]
    text = f"wrote {args.out} ({summary['seconds']} s)"
    if vm:
        text += (
            f"; validation MAE <80% {vm['below_80']['mae']:.4f}, >=80% {vm['above_80']['mae']:.4f}"
        )
    _emit(args, summary, text)
    return 0


def _load_points(path: Path) -> np.ndarray:
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise CliError(f"points file {path} does not exist") from None
    except json.JSONDecodeError as exc:
        raise CliError(f"{path}: not valid JSON: {exc}") from None
    if isinstance(data, dict):
        data = data.get("points_px")
    try:
        pts = np.asarray(data, dtype=np.float64)
    except (TypeError, ValueError):
        pts = np.zeros((0,))
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3:
        raise CliError(f'{path}: expected [[x, y], ...] or {{"points_px": [[x, y], ...]}} (>= 3)')
    return pts


def _rater(model: Path | None, threads: int = 2) -> Any:
    from ards.completion.rater import CompletionModelError, CompletionRater

    try:
        return CompletionRater(model, threads=threads)
    except CompletionModelError as exc:
        raise CliError(str(exc)) from None


def run_rate(args: argparse.Namespace) -> int:
    import cv2

    from ards.completion.calibration import CalibrationError, OverviewCalibration, sample_points_px

    radius_mm = _radius_arg(args.path_radius_mm)
    if args.points is not None:
        pts = _load_points(args.points)
    else:
        try:
            calib = OverviewCalibration.load(args.calibration)
        except CalibrationError as exc:
            raise CliError(str(exc)) from None
        if radius_mm is not None and radius_mm != calib.radius_mm:
            raise CliError(
                f"--path-radius-mm {radius_mm}: the calibration's path is {calib.radius_mm} mm"
            )
        pts, radius_mm = sample_points_px(calib), calib.radius_mm
    if not args.image.is_file():
        raise CliError(f"image {args.image} does not exist")
    img = cv2.imread(str(args.image), cv2.IMREAD_COLOR)
    if img is None:
        raise CliError(f"{args.image}: cannot read image")
    rater = _rater(args.model, args.threads)
    t0 = time.perf_counter()
    try:
        levels = rater.rate(img, pts, RADIUS_MM if radius_mm is None else radius_mm)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    ms = (time.perf_counter() - t0) * 1e3
    data = {
        "image": str(args.image),
        "model": str(rater.info.path),
        "num_points": len(levels),
        "level": [round(float(v), 4) for v in levels],
        "average": round(float(levels.mean()), 4),
        "ms": round(ms, 2),
    }
    rows = "\n".join(f"{i:3d}  {v:.3f}" for i, v in enumerate(levels))
    _emit(args, data, f"point  level\n{rows}\naverage {levels.mean():.3f}")
    return 0


def _radius_arg(value: float | None) -> float | None:
    if value is not None and not (np.isfinite(value) and value > 0):
        raise CliError(f"--path-radius-mm {value}: need a positive length")
    return value


def run_evaluate(args: argparse.Namespace) -> int:
    from ards.completion.dataset import DatasetError, dataset_radius_mm, read_dataset
    from ards.completion.metrics import band_metrics, format_table

    radius_mm = _radius_arg(args.path_radius_mm)
    try:
        samples = read_dataset(args.data)
        if radius_mm is None:
            radius_mm = dataset_radius_mm(args.data)
    except DatasetError as exc:
        raise CliError(str(exc)) from None
    rater = _rater(args.model)
    try:
        report = _progress("images", args)
        true, pred = [], []
        for i, s in enumerate(samples):
            pred.append(rater.rate(s.load_image(), s.points_px, radius_mm))
            true.append(s.levels)
            report(i + 1, len(samples))
    except (DatasetError, ValueError) as exc:
        raise CliError(str(exc)) from None
    metrics = band_metrics(np.concatenate(true), np.concatenate(pred))
    # The workflow acts on each frame's average level (drill on until it reaches 80 %).
    averages = band_metrics([t.mean() for t in true], [p.mean() for p in pred])
    data: dict[str, Any] = {
        "data": str(args.data),
        "model": str(rater.info.path),
        "images": len(samples),
        "path_radius_mm": radius_mm,
        "patch_side_mm": rater.spec.side_mm,
    }
    data["metrics"] = metrics
    data["frame_average"] = {k: averages[k] for k in ("all", "below_80", "above_80")}
    text = format_table(metrics) + "\n\nframe average:\n" + format_table(data["frame_average"])
    _emit(args, data, text)
    return 0


def run_render(args: argparse.Namespace) -> int:
    import cv2

    from ards.completion.ring import periodic_interp
    from ards.drill_path import sample_angles
    from sim_devices.rendering.completion_states import random_completion
    from sim_devices.rendering.overview_renderer import OverviewRenderer

    if args.level is not None and not 0.0 <= args.level <= 1.0:
        raise CliError(f"--level {args.level}: must be within 0..1")
    renderer = OverviewRenderer.random_egg(args.seed)
    if args.level is None:
        comp = random_completion(np.random.default_rng([args.seed, 0xC0]))
    else:
        comp = np.full(720, args.level)
    img = renderer.render(comp)
    if not cv2.imwrite(str(args.out), img):
        raise CliError(f"cannot write {args.out}")
    if args.calibration_out:
        renderer.calib.save(args.calibration_out)
    levels = periodic_interp(comp, sample_angles()).astype(float)
    data = {"image": str(args.out), "seed": args.seed, "level": [round(v, 4) for v in levels]}
    _emit(args, data, f"wrote {args.out}")
    return 0
