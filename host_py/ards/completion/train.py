"""Training the completion CNN (needs the optional ``train`` extra: torch and onnx).

A small regression CNN: patch (3x32x32, BGR / 255, path along x) -> completion level 0..1
through a sigmoid; three 3x3 conv blocks (16, 32, 48 channels, batch norm, max pool) and two
dense layers, about 68k parameters (~0.3 MB as ONNX). Loss: smooth L1 (the metric is MAE).
Augmentation: mirror along the path, brightness, contrast and per-channel gain jitter.

Reproducible from the seed for the same dataset, torch build and thread count (deterministic
algorithms on, one fixed thread count, batches drawn from a seeded generator).
"""

from __future__ import annotations

import json
import logging
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ards.completion.dataset import INFO, Sample, dataset_radius_mm, read_dataset
from ards.completion.metrics import band_metrics
from ards.completion.patches import PatchSpec, extract_patches, to_input
from ards.completion.rater import INPUT_NAME, OUTPUT_NAME, model_metadata
from ards.drill_path import RADIUS_MM

_log = logging.getLogger(__name__)


class TrainError(RuntimeError):
    """Training cannot run (torch missing, dataset too small)."""


@dataclass
class TrainConfig:
    seed: int = 0
    epochs: int = 16
    batch_size: int = 128
    learning_rate: float = 3e-3
    weight_decay: float = 1e-4
    val_fraction: float = 0.1
    threads: int = 2
    spec: PatchSpec = field(default_factory=PatchSpec)


def _import_torch() -> Any:
    try:
        import torch
    except ImportError:
        raise TrainError(
            "training needs PyTorch: pip install -e '.[train]' (or pip install torch onnx)"
        ) from None
    return torch


def load_patches(
    samples: list[Sample],
    spec: PatchSpec,
    progress: Callable[[int, int], None] | None = None,
    radius_mm: float = RADIUS_MM,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Patches (M, S, S, 3) uint8, levels (M,) and group ids (M,) (the egg, else the image)."""
    xs, ys, groups = [], [], []
    for i, s in enumerate(samples):
        xs.append(extract_patches(s.load_image(), s.points_px, spec, radius_mm))
        ys.append(s.levels.astype(np.float32))
        groups.append(np.full(len(s.levels), int(s.meta.get("egg_seed", i)), dtype=np.int64))
        if progress:
            progress(i + 1, len(samples))
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(groups)


def build_model(spec: PatchSpec) -> Any:
    torch = _import_torch()
    nn = torch.nn

    def block(cin: int, cout: int) -> list[Any]:
        return [
            nn.Conv2d(cin, cout, 3, padding=1, bias=False),
            nn.BatchNorm2d(cout),
            nn.ReLU(),
            nn.MaxPool2d(2),
        ]

    side = spec.size // 8
    return nn.Sequential(
        *block(3, 16),
        *block(16, 32),
        *block(32, 48),
        nn.Flatten(),
        nn.Linear(48 * side * side, 64),
        nn.ReLU(),
        nn.Linear(64, 1),
        nn.Sigmoid(),
    )


def _augment(torch: Any, x: Any, gen: Any) -> Any:
    n = x.shape[0]
    flip = torch.rand(n, generator=gen) < 0.5
    x = torch.where(flip[:, None, None, None], x.flip(3), x)
    gain = 0.8 + 0.4 * torch.rand(n, 1, 1, 1, generator=gen)
    chan = 0.93 + 0.14 * torch.rand(n, 3, 1, 1, generator=gen)
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    contrast = 0.85 + 0.3 * torch.rand(n, 1, 1, 1, generator=gen)
    x = ((x - mean) * contrast + mean) * gain * chan
    return x.clamp(0.0, 1.0)


def train(
    data_dir: str | Path,
    out_path: str | Path,
    config: TrainConfig | None = None,
    log: Callable[[str], None] = _log.info,
) -> dict[str, Any]:
    """Train on a dataset directory, export ONNX with its metadata, return a summary (also
    written next to the model as ``<name>.json``)."""
    cfg = config or TrainConfig()
    torch = _import_torch()
    try:
        import onnx
    except ImportError:
        raise TrainError("exporting needs the onnx package: pip install -e '.[train]'") from None
    torch.manual_seed(cfg.seed)
    torch.use_deterministic_algorithms(True)
    torch.set_num_threads(max(1, cfg.threads))
    t_start = time.monotonic()

    samples = read_dataset(data_dir)
    last = [0.0]

    def load_progress(i: int, n: int) -> None:
        if time.monotonic() - last[0] > 2 or i == n:
            last[0] = time.monotonic()
            log(f"patches: {i}/{n} images")

    X, y, groups = load_patches(samples, cfg.spec, load_progress, dataset_radius_mm(data_dir))
    rng = np.random.default_rng(cfg.seed)
    uniq = np.unique(groups)
    n_val = round(cfg.val_fraction * len(uniq)) if len(uniq) > 1 else 0
    val_groups = rng.choice(uniq, size=n_val, replace=False) if n_val else np.array([], np.int64)
    is_val = np.isin(groups, val_groups)
    if not np.any(~is_val):
        raise TrainError(f"{data_dir}: no training patches left after the validation split")
    Xt = torch.from_numpy(to_input(X[~is_val]))
    yt = torch.from_numpy(y[~is_val])
    Xv = torch.from_numpy(to_input(X[is_val]))
    yv = y[is_val]
    log(f"training on {len(Xt)} patches, validating on {len(Xv)} ({n_val} eggs held out)")

    model = build_model(cfg.spec)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.learning_rate, weight_decay=cfg.weight_decay)
    steps_per_epoch = max(1, math.ceil(len(Xt) / cfg.batch_size))
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=cfg.learning_rate, total_steps=cfg.epochs * steps_per_epoch
    )
    loss_fn = torch.nn.SmoothL1Loss(beta=0.05)
    gen = torch.Generator().manual_seed(cfg.seed)
    history = []
    for epoch in range(1, cfg.epochs + 1):
        model.train()
        order = torch.randperm(len(Xt), generator=gen)
        total = 0.0
        for k in range(steps_per_epoch):
            idx = order[k * cfg.batch_size : (k + 1) * cfg.batch_size]
            xb = _augment(torch, Xt[idx], gen)
            pred = model(xb).squeeze(1)
            loss = loss_fn(pred, yt[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(idx)
        entry: dict[str, Any] = {"epoch": epoch, "train_loss": total / len(Xt)}
        if len(Xv):
            m = band_metrics(yv, _predict(torch, model, Xv))
            entry["val_mae_below_80"] = m["below_80"]["mae"]
            entry["val_mae_above_80"] = m["above_80"]["mae"]
        history.append(entry)
        val = (
            f", val MAE <80% {entry['val_mae_below_80']:.4f}, >=80% {entry['val_mae_above_80']:.4f}"
            if len(Xv)
            else ""
        )
        elapsed = time.monotonic() - t_start
        log(f"epoch {epoch}/{cfg.epochs}: loss {entry['train_loss']:.5f}{val} ({elapsed:.0f} s)")

    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    val_metrics = band_metrics(yv, _predict(torch, model, Xv)) if len(Xv) else None
    extra = {"ards.train_seed": str(cfg.seed), "ards.train_data": describe_dataset(data_dir)}
    export_onnx(torch, onnx, model, cfg, out, extra)
    summary = {
        "model": str(out),
        "data": str(data_dir),
        "images": len(samples),
        "train_patches": len(Xt),
        "val_patches": len(Xv),
        "config": asdict(cfg),
        "torch": torch.__version__,
        "seconds": round(time.monotonic() - t_start, 1),
        "val_metrics": val_metrics,
        "history": history,
    }
    out.with_suffix(".json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def describe_dataset(data_dir: str | Path) -> str:
    """What the model was trained on, for its metadata: the dataset's own description
    (``dataset.json``: generator, seed, images) when it has one, else its directory name."""
    info = Path(data_dir) / INFO
    if info.is_file():
        try:
            return json.dumps(json.loads(info.read_text()), sort_keys=True)
        except json.JSONDecodeError:
            pass
    return Path(data_dir).name


def _predict(torch: Any, model: Any, X: Any) -> np.ndarray:
    model.eval()
    with torch.no_grad():
        return torch.cat([model(X[i : i + 512]).squeeze(1) for i in range(0, len(X), 512)]).numpy()


def export_onnx(
    torch: Any, onnx: Any, model: Any, cfg: TrainConfig, out: Path, extra: dict[str, str]
) -> None:
    """ONNX (opset 17, dynamic batch) with the input contract in its metadata."""
    model.eval()
    dummy = torch.zeros(1, 3, cfg.spec.size, cfg.spec.size)
    tmp = out.with_suffix(".tmp.onnx")
    # The TorchScript exporter: plain opset-17 graphs that onnxruntime and OpenCV's DNN module
    # both read, and no onnxscript dependency. Torch >= 2.9 marks it deprecated.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            model,
            (dummy,),
            str(tmp),
            input_names=[INPUT_NAME],
            output_names=[OUTPUT_NAME],
            dynamic_axes={INPUT_NAME: {0: "n"}, OUTPUT_NAME: {0: "n"}},
            opset_version=17,
            dynamo=False,
        )
    proto = onnx.load(str(tmp))
    tmp.unlink()
    for key, value in model_metadata(cfg.spec, extra).items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    proto.producer_name = "ards completion train"
    onnx.checker.check_model(proto)
    onnx.save(proto, str(out))
