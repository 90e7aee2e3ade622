"""Stereo calibration recovers a known synthetic rig (the simulated MSCS) from chessboard views."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from ards.cli import run
from ards.vision import DeflectionDetector, StereoCalibration
from ards.vision.calibrate import CalibrationError, calibrate_stereo
from ards.vision.mscs_calibration import MscsCalibration

from sim_devices.rendering.chessboard import BoardPose, ChessboardRenderer, calibration_poses
from sim_devices.rendering.mscs_rig import simulated_calibration

BOARD = (9, 6)
SQUARE_MM = 1.5


@pytest.fixture(scope="module")
def views():
    calib = simulated_calibration()
    renderer = ChessboardRenderer(calib)
    poses = calibration_poses(9, seed=2)
    poses[0] = BoardPose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))  # flat where the egg will be
    pairs = [renderer.render(p, *BOARD, SQUARE_MM, seed=i) for i, p in enumerate(poses)]
    return calib, [a for a, _ in pairs], [b for _, b in pairs]


@pytest.mark.slow
def test_recovers_the_synthetic_rig(views):
    truth, left, right = views
    result = calibrate_stereo(left, right, *BOARD, SQUARE_MM, task_view=0)
    assert result.rms_px < 0.2
    assert result.baseline_mm == pytest.approx(truth.baseline_mm, rel=0.01)
    assert result.K1[0, 0] == pytest.approx(truth.K1[0, 0], rel=0.02)
    # The relative rotation is recovered to a small fraction of a degree.
    dr, _ = cv2.Rodrigues(result.R @ truth.R.T)
    assert np.degrees(np.linalg.norm(dr)) < 0.2
    # The task origin (the board's centre in view 0) projects where the true origin does.
    rvec, _ = cv2.Rodrigues(np.linalg.inv(result.T_task_cam)[:3, :3])
    tvec = np.linalg.inv(result.T_task_cam)[:3, 3]
    px, _ = cv2.projectPoints(np.zeros((1, 3)), rvec, tvec, result.K1, result.D1)
    np.testing.assert_allclose(px.ravel(), truth.project(0, np.zeros((1, 3)))[0], atol=1.0)


@pytest.mark.slow
def test_cli_writes_a_calibration_the_vision_core_loads(views, tmp_path, capsys):
    _, left, right = views
    for side, imgs in (("left", left), ("right", right)):
        d = tmp_path / side
        d.mkdir()
        for i, img in enumerate(imgs):
            cv2.imwrite(str(d / f"view{i:02d}.png"), img)
    out = tmp_path / "mscs.yaml"
    argv = [
        "calibrate",
        "--left-dir",
        str(tmp_path / "left"),
        "--right-dir",
        str(tmp_path / "right"),
    ]
    argv += ["--board", "9x6", "--square-mm", "1.5", "--out", str(out), "--json"]
    assert run(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["views_used"] == len(left) and summary["rms_px"] < 0.2
    assert MscsCalibration.read_yaml(out).rms_px == pytest.approx(summary["rms_px"], abs=1e-12)
    loaded = StereoCalibration.load(out)
    assert loaded.baseline_mm == pytest.approx(120.0, rel=0.01)
    det = DeflectionDetector(loaded)  # the path (task origin) is in view of the calibrated rig
    x, y, w, h = det.crop
    assert w > 300 and h > 300
    # A bound the error cannot meet is refused with a one-line reason.
    assert run([*argv[:-1], "--max-rms", "0.001"]) == 2
    assert "above the bound" in capsys.readouterr().err


def test_too_few_views_are_refused(views):
    _, left, right = views
    blank = [np.full_like(left[0], 90) for _ in range(3)]
    with pytest.raises(CalibrationError, match="found in 2 view pairs"):
        calibrate_stereo(left[:2] + blank, right[:2] + blank, *BOARD, SQUARE_MM)


def test_cli_rejects_bad_arguments(tmp_path, capsys):
    (tmp_path / "l").mkdir()
    (tmp_path / "r").mkdir()
    base = ["calibrate", "--left-dir", str(tmp_path / "l"), "--right-dir", str(tmp_path / "r")]
    assert run([*base, "--board", "nine", "--square-mm", "1.5", "--out", "x.yaml"]) == 2
    assert "--board 'nine'" in capsys.readouterr().err
    assert run([*base, "--board", "9x6", "--square-mm", "1.5", "--out", "x.yaml"]) == 2
    assert "no images" in capsys.readouterr().err
