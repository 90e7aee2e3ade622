"""Training smoke test: runs when torch and onnx are installed, visibly skipped otherwise (CI)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="training needs the `train` extra (torch)")
pytest.importorskip("onnx", reason="training needs the `train` extra (onnx)")

from ards.cli import run  # noqa: E402
from ards.completion import CompletionRater, read_dataset  # noqa: E402
from ards.completion.train import TrainConfig, train  # noqa: E402


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("train") / "ds"
    argv = ["completion", "dataset", "--out", str(out), "--images", "4", "--seed", "5151"]
    assert run([*argv, "--images-per-egg", "2", "--json"]) == 0
    return out


@pytest.mark.slow
def test_train_exports_a_model_the_rater_accepts(tiny_dataset: Path, tmp_path: Path) -> None:
    cfg = TrainConfig(seed=3, epochs=2, batch_size=32, val_fraction=0.5, threads=1)
    logs: list[str] = []
    a = train(tiny_dataset, tmp_path / "a.onnx", cfg, log=logs.append)
    assert any(line.startswith("epoch 2/2") for line in logs)  # progress is shown
    assert a["train_patches"] == 64 and a["val_patches"] == 64  # 1 of 2 eggs held out
    assert (tmp_path / "a.json").is_file()
    rater = CompletionRater(tmp_path / "a.onnx", threads=1)
    assert rater.info.metadata["ards.train_seed"] == "3"
    s = read_dataset(tiny_dataset)[0]
    levels = rater.rate(s.load_image(), s.points_px)
    assert levels.shape == (32,) and np.all((levels >= 0) & (levels <= 1))
    # The loss went down.
    assert a["history"][-1]["train_loss"] < a["history"][0]["train_loss"]

    # Same seed, same data, same threads: the same model.
    train(tiny_dataset, tmp_path / "b.onnx", cfg, log=lambda _: None)
    again = CompletionRater(tmp_path / "b.onnx", threads=1).rate(s.load_image(), s.points_px)
    assert np.array_equal(levels, again)
    # Another seed: another model.
    cfg.seed = 4
    train(tiny_dataset, tmp_path / "c.onnx", cfg, log=lambda _: None)
    other = CompletionRater(tmp_path / "c.onnx", threads=1).rate(s.load_image(), s.points_px)
    assert not np.array_equal(levels, other)
