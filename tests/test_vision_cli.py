"""``ards depth`` and ``ards deflection`` on rendered pairs written to files."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from ards.cli import run

from sim_devices.rendering.groove_scene import GrooveScene
from sim_devices.rendering.mscs_rig import simulated_calibration
from sim_devices.rendering.stereo import StereoRenderer
from sim_devices.rendering.task_grid import TaskGrid


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("pairs")
    calib = simulated_calibration()
    calib.write_yaml(d / "mscs.yaml")
    grid = TaskGrid.covering(calib)
    scene = GrooveScene()
    renderer = StereoRenderer(calib, grid, scene.shell(grid), seed=5)
    l0, r0 = renderer.render(scene.colour(grid, 2, drilled=False), noise_sigma=1.5)
    h = scene.height(grid, deflection_mm=0.2)
    l1, r1 = renderer.render(scene.colour(grid, 2), h, noise_sigma=1.5)
    for name, img in (("L0", l0), ("R0", r0), ("L1", l1), ("R1", r1)):
        cv2.imwrite(str(d / f"{name}.png"), img)
    return d


def test_depth_writes_npy_and_json_summary(files, capsys):
    out = files / "depth.npy"
    argv = ["depth", "--calib", str(files / "mscs.yaml"), "--left", str(files / "L0.png")]
    argv += ["--right", str(files / "R0.png"), "--out", str(out), "--json"]
    assert run(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    depth = np.load(out)
    assert depth.shape == (540, 960) and depth.dtype == np.float32
    assert summary["shape"] == [540, 960]
    assert 0.5 < summary["valid_fraction"] <= 1.0
    assert 495 < summary["depth_median"] < 510
    assert summary["depth_median"] == pytest.approx(float(np.nanmedian(depth)), abs=1e-3)


def test_deflection_json(files, capsys, tmp_path):
    argv = ["deflection", "--calib", str(files / "mscs.yaml")]
    argv += ["--initial-left", str(files / "L0.png"), "--initial-right", str(files / "R0.png")]
    argv += ["--left", str(files / "L1.png"), "--right", str(files / "R1.png")]
    assert run([*argv, "--json", "--masks-out", str(tmp_path / "m")]) == 0
    result = json.loads(capsys.readouterr().out)
    for key in (
        "state",
        "inner_mean_mm",
        "outer_mean_mm",
        "d_mean_mm",
        "threshold_mm",
        "inner_px",
        "outer_px",
        "valid_fraction",
        "processing_ms",
    ):
        assert key in result
    assert result["state_name"] == "detachable"
    assert result["d_mean_mm"] == pytest.approx(0.2, abs=0.02)
    assert (tmp_path / "m" / "inner_mask.png").exists()
    assert np.load(tmp_path / "m" / "residual.npy").dtype == np.float32
    # A config with a higher threshold changes the verdict, not the measurement.
    cfg = tmp_path / "d.toml"
    cfg.write_text("[classifier]\nthreshold_mm = 0.3\n")
    assert run([*argv, "--json", "--config", str(cfg)]) == 0
    strict = json.loads(capsys.readouterr().out)
    assert strict["state_name"] == "non_detachable"
    assert strict["d_mean_mm"] == pytest.approx(result["d_mean_mm"], abs=0.005)


def test_bad_inputs_exit_2_with_one_line(files, capsys, tmp_path):
    calib = str(files / "mscs.yaml")
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.zeros((100, 100, 3), np.uint8))
    cases = [
        (["--calib", str(tmp_path / "none.yaml")], "does not exist"),
        (["--calib", calib, "--left", str(tmp_path / "nope.png")], "--left"),
        (["--calib", calib, "--left", str(small)], "left image is 100x100"),
    ]
    for extra, msg in cases:
        argv = ["depth", "--left", str(files / "L0.png"), "--right", str(files / "R0.png")]
        argv += ["--out", str(tmp_path / "d.npy"), *extra]
        assert run(argv) == 2
        err = capsys.readouterr().err.strip()
        assert msg in err and "\n" not in err
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("[classifier]\nthreshold_mm = -1\n")
    argv = ["deflection", "--calib", calib, "--initial-left", str(files / "L0.png")]
    argv += ["--initial-right", str(files / "R0.png"), "--left", str(files / "L1.png")]
    argv += ["--right", str(files / "R1.png"), "--config", str(bad_toml)]
    assert run(argv) == 2
    assert "classifier.threshold_mm = -1" in capsys.readouterr().err
