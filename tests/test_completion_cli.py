"""``ards completion``: render, rate, dataset, evaluate; one-line errors on bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from ards.cli import run

FIXTURES = Path(__file__).parent / "data" / "completion"


@pytest.fixture(scope="module")
def frame(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """One rendered frame, its calibration and its true levels (through the CLI)."""
    d = tmp_path_factory.mktemp("frame")
    img, calib = d / "frame.png", d / "overview.json"
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = run(
            [
                "completion",
                "render",
                "--out",
                str(img),
                "--seed",
                "77123",
                "--level",
                "0.4",
                "--calibration-out",
                str(calib),
                "--json",
            ]
        )
    assert code == 0
    return {"image": img, "calib": calib, "truth": json.loads(out.getvalue())["level"]}


def rate_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict:
    assert run(["completion", "rate", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_rate_with_calibration_and_with_points(frame: dict, tmp_path: Path, capsys) -> None:
    by_calib = rate_json(
        capsys, "--image", str(frame["image"]), "--calibration", str(frame["calib"])
    )
    assert by_calib["num_points"] == 32 and len(by_calib["level"]) == 32
    assert by_calib["average"] == pytest.approx(np.mean(by_calib["level"]), abs=1e-3)
    assert abs(by_calib["average"] - 0.4) < 0.06  # a uniform 40 % groove
    from ards.completion.calibration import OverviewCalibration, sample_points_px

    pts = sample_points_px(OverviewCalibration.load(frame["calib"]))
    pfile = tmp_path / "points.json"
    pfile.write_text(json.dumps({"points_px": pts.tolist()}))
    by_points = rate_json(capsys, "--image", str(frame["image"]), "--points", str(pfile))
    assert by_points["level"] == by_calib["level"]
    pfile.write_text(json.dumps(pts.tolist()))  # a bare list works too
    assert (
        rate_json(capsys, "--image", str(frame["image"]), "--points", str(pfile))["level"]
        == (by_calib["level"])
    )


def test_rate_text_output(frame: dict, capsys) -> None:
    assert (
        run(
            [
                "completion",
                "rate",
                "--image",
                str(frame["image"]),
                "--calibration",
                str(frame["calib"]),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert out.startswith("point  level") and "average" in out


def one_line_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    assert run(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_rate_bad_input(frame: dict, tmp_path: Path, capsys) -> None:
    img, calib = str(frame["image"]), str(frame["calib"])
    msg = one_line_error(
        capsys, ["completion", "rate", "--image", "nope.png", "--calibration", calib]
    )
    assert "nope.png does not exist" in msg
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert "not valid JSON" in one_line_error(
        capsys, ["completion", "rate", "--image", img, "--points", str(bad)]
    )
    bad.write_text(json.dumps({"points_px": [[1, 2]]}))
    assert "expected [[x, y], ...]" in one_line_error(
        capsys, ["completion", "rate", "--image", img, "--points", str(bad)]
    )
    bad.write_text(json.dumps([[1e5, 0], [0, 1e5], [1e5, 1e5]]))
    assert "outside" in one_line_error(
        capsys, ["completion", "rate", "--image", img, "--points", str(bad)]
    )
    msg = one_line_error(
        capsys,
        [
            "completion",
            "rate",
            "--image",
            img,
            "--calibration",
            calib,
            "--model",
            str(FIXTURES / "wrong_version.onnx"),
        ],
    )
    assert "wrong_version.onnx" in msg and "version" in msg
    notimg = tmp_path / "x.png"
    notimg.write_text("text")
    assert "cannot read image" in one_line_error(
        capsys, ["completion", "rate", "--image", str(notimg), "--calibration", calib]
    )


def test_dataset_then_evaluate(tmp_path: Path, capsys) -> None:
    out = tmp_path / "ds"
    assert (
        run(
            [
                "completion",
                "dataset",
                "--out",
                str(out),
                "--images",
                "2",
                "--seed",
                "4242",
                "--json",
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["images"] == 2 and (out / "annotations.jsonl").is_file()
    lines = (out / "annotations.jsonl").read_text().splitlines()
    assert len(lines) == 2 and len(json.loads(lines[0])["levels"]) == 32
    assert run(["completion", "evaluate", "--data", str(out), "--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)["metrics"]
    assert metrics["all"]["count"] == 64
    assert 0 <= metrics["all"]["mae"] < 0.2
    msg = one_line_error(
        capsys, ["completion", "dataset", "--out", str(out), "--images", "1", "--seed", "1"]
    )
    assert "exists" in msg


def test_dataset_and_train_bad_input(tmp_path: Path, capsys) -> None:
    assert "--images 0" in one_line_error(
        capsys,
        ["completion", "dataset", "--out", str(tmp_path / "d"), "--images", "0", "--seed", "1"],
    )
    msg = one_line_error(capsys, ["completion", "evaluate", "--data", str(tmp_path / "missing")])
    assert "annotations.jsonl does not exist" in msg
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "annotations.jsonl").write_text(
        '{"image": "a.png", "points_px": [], "levels": []}\n'
    )
    msg = one_line_error(capsys, ["completion", "evaluate", "--data", str(tmp_path / "bad")])
    assert "annotations.jsonl:1" in msg
    msg = one_line_error(
        capsys, ["completion", "train", "--data", str(tmp_path), "--out", str(tmp_path / "m.txt")]
    )
    assert "expected a .onnx" in msg


def test_train_without_torch_says_how_to_get_it(tmp_path: Path, capsys, monkeypatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "torch", None)  # as on CI: `import torch` fails
    msg = one_line_error(
        capsys, ["completion", "train", "--data", str(tmp_path), "--out", str(tmp_path / "m.onnx")]
    )
    assert "training needs PyTorch" in msg and ".[train]" in msg


def test_completion_without_action_shows_help(capsys) -> None:
    assert run(["completion"]) == 2
    assert "dataset" in capsys.readouterr().out
