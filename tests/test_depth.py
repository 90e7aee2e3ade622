"""Depth from the stereo core on pairs rendered from known geometry (sim_devices.rendering).

The rig: the simulated MSCS, 960 x 540, f = 16000 px, baseline 120 mm, 500 mm working distance
(a 30 x 17 mm field; one pixel of disparity is ~0.13 mm of depth). Truth is the ray-cast depth
of the rendered surface in the left rectified camera.
"""

from __future__ import annotations

import numpy as np
import pytest
from ards.vision import DepthEstimator, StereoCalibration, StereoConfig

from sim_devices.rendering.ground_truth import true_depth_rectified
from sim_devices.rendering.mscs_rig import simulated_calibration
from sim_devices.rendering.stereo import StereoRenderer
from sim_devices.rendering.task_grid import TaskGrid
from sim_devices.rendering.textures import shell_texture


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    calib = simulated_calibration()
    path = calib.write_yaml(tmp_path_factory.mktemp("rig") / "mscs.yaml")
    grid = TaskGrid.covering(calib)
    base = np.zeros(grid.shape, np.float32)  # a flat plane: constant disparity, SGBM's worst case
    renderer = StereoRenderer(calib, grid, base, seed=7)
    vision_calib = StereoCalibration.load(path)
    return calib, grid, renderer, vision_calib


_TEXTURES: dict[int, np.ndarray] = {}


def texture(grid, seed: int) -> np.ndarray:
    if seed not in _TEXTURES:
        _TEXTURES[seed] = shell_texture(grid, seed=seed)
    return _TEXTURES[seed]


# The central part of the rectified left image the accuracy tests look at (x, y, w, h).
ROI = (230, 30, 560, 480)


def roi_of(a: np.ndarray) -> np.ndarray:
    x, y, w, h = ROI
    return a[y : y + h, x : x + w]


def region_mask(renderer, rect, inside: np.ndarray) -> np.ndarray:
    """Rectified-left pixels whose surface point lies in the task-grid mask ``inside``."""
    colour = np.zeros((*renderer.grid.shape, 3), np.uint8)
    colour[inside] = 255
    blur = renderer.blur_sigma_px
    renderer.blur_sigma_px = 0.0
    try:
        left, _ = renderer.render(colour)
    finally:
        renderer.blur_sigma_px = blur
    return roi_of(rect.rectify_left(left)[..., 0] > 250)


def depth_errors(rig, height, regions, config=None, noise=1.5):
    _, grid, renderer, vcalib = rig
    estimator = DepthEstimator(vcalib, config)
    rect = estimator.rectification
    left, right = renderer.render(texture(grid, 3), height, noise_sigma=noise)
    depth = estimator.depth(left, right, ROI)
    truth = true_depth_rectified(renderer, height, rect.R1, rect.P1, ROI)
    out = []
    for inside in regions:
        m = region_mask(renderer, rect, inside) & np.isfinite(depth)
        out.append((float(np.mean(depth[m] - truth[m])), int(m.sum())))
    return out, depth


def test_baseline_is_stated_and_depth_map_has_the_image_shape(rig):
    calib, grid, renderer, vcalib = rig
    assert vcalib.baseline_mm == pytest.approx(120.0)
    left, right = renderer.render(texture(grid, 3))
    depth = DepthEstimator(vcalib).depth(left, right)
    assert depth.shape == (540, 960) and depth.dtype == np.float32
    centre = depth[200:340, 380:580]
    assert np.isfinite(centre).mean() > 0.95
    assert 495 < float(np.nanmedian(centre)) < 510  # ~500 mm away
    # Pixels SGBM cannot match (left border, beyond the disparity margin) are NaN, never 0.
    assert np.isnan(depth[:, :5]).all()
    assert not (depth == 0).any()


def test_textured_plane(rig):
    _, grid, _, _ = rig
    x, y = grid.coords()
    height = np.zeros(grid.shape, np.float32)
    centre = np.broadcast_to((x**2 + y**2) < 36.0, grid.shape)
    [(err, n)], _ = depth_errors(rig, height, [centre])
    assert n > 50_000
    assert abs(err) < 0.02, f"plane depth error {err:.4f} mm"


@pytest.mark.parametrize("disc_mm", [+0.2, -0.2])
def test_plane_with_raised_or_sunken_disc(rig, disc_mm):
    _, grid, _, _ = rig
    x, y = grid.coords()
    r = np.broadcast_to(np.hypot(x, y), grid.shape)
    height = np.where(r < 3.0, disc_mm, 0.0).astype(np.float32)
    [(disc_err, n_disc), (plane_err, n_plane)], _ = depth_errors(
        rig, height, [r < 2.6, (r > 3.4) & (r < 6.0)]
    )
    assert n_disc > 20_000 and n_plane > 20_000
    assert abs(disc_err) < 0.02, f"disc {disc_mm:+} mm: mean error {disc_err:.4f} mm"
    assert abs(plane_err) < 0.02, f"plane around the disc: mean error {plane_err:.4f} mm"


@pytest.mark.parametrize("step_mm", [0.05, 0.10, 0.20])
def test_step_height(rig, step_mm):
    """Like the MSCS paper's gauge-block test: the measured step between two flat levels."""
    _, grid, renderer, vcalib = rig
    x, y = grid.coords()
    xx = np.broadcast_to(x, grid.shape)
    yy = np.broadcast_to(y, grid.shape)
    height = np.where(xx > 0, step_mm, 0.0).astype(np.float32)
    low = (xx < -1.0) & (xx > -7.0) & (np.abs(yy) < 6.0)
    high = (xx > 1.0) & (xx < 7.0) & (np.abs(yy) < 6.0)
    estimator = DepthEstimator(vcalib)
    rect = estimator.rectification
    left, right = renderer.render(texture(grid, 3), height, noise_sigma=1.5)
    depth = estimator.depth(left, right, ROI)
    truth = true_depth_rectified(renderer, height, rect.R1, rect.P1, ROI)
    m_low = region_mask(renderer, rect, low) & np.isfinite(depth)
    m_high = region_mask(renderer, rect, high) & np.isfinite(depth)
    measured = float(np.mean(depth[m_low]) - np.mean(depth[m_high]))
    true = float(np.mean(truth[m_low]) - np.mean(truth[m_high]))
    assert true == pytest.approx(step_mm, abs=0.005)
    assert abs(measured - true) < 0.02, f"step {step_mm} mm measured as {measured:.4f} mm"


def test_refinement_removes_sgbm_pixel_locking(rig):
    """Plain SGBM on a flat plane locks towards whole pixels; the refinement does not."""
    _, grid, _, _ = rig
    x, y = grid.coords()
    # Lift the plane so that its disparity sits 0.3 px past a whole pixel, where locking shows.
    renderer = rig[2]
    rect = DepthEstimator(rig[3]).rectification
    z_now = float(
        np.median(true_depth_rectified(renderer, None, rect.R1, rect.P1)[260:280, 470:490])
    )
    d_now = rect.disparity_from_depth(z_now)
    d_want = np.floor(d_now) + 0.3
    lift = z_now - rect.depth_from_disparity(d_want)  # the rectified axis is nearly vertical
    height = np.full(grid.shape, lift, np.float32)
    centre = np.broadcast_to((x**2 + y**2) < 36.0, grid.shape)
    plain = StereoConfig()
    plain.refine.enabled = False
    [(err_plain, _)], _ = depth_errors(rig, height, [centre], plain, noise=0.5)
    [(err_refined, _)], _ = depth_errors(rig, height, [centre], None, noise=0.5)
    assert abs(err_refined) < 0.01
    assert abs(err_refined) < abs(err_plain)


def test_calibration_that_does_not_fit_the_images_is_refused(rig):
    _, _, _, vcalib = rig
    est = DepthEstimator(vcalib)
    small = np.zeros((480, 640, 3), np.uint8)
    good = np.zeros((540, 960, 3), np.uint8)
    with pytest.raises(
        ValueError, match=r"left image is 640x480 but the calibration is for 960x540"
    ):
        est.depth(small, good)
    with pytest.raises(ValueError, match="right image"):
        est.depth(good, small)


def test_bad_calibration_files_are_refused(tmp_path):
    missing_key = tmp_path / "no_t.yaml"
    calib = simulated_calibration()
    calib.write_yaml(missing_key)
    text = missing_key.read_text()
    start = text.index("T:")
    end = text.index("image_width")
    missing_key.write_text(text[:start] + text[end:])
    with pytest.raises(ValueError, match="no 'T'"):
        StereoCalibration.load(missing_key)
    garbage = tmp_path / "garbage.yaml"
    garbage.write_text("this is not a calibration\n")
    with pytest.raises(ValueError):
        StereoCalibration.load(garbage)
    bad_rot = tmp_path / "bad_rot.yaml"
    calib.R = calib.R * 2.0
    calib.write_yaml(bad_rot)
    with pytest.raises(ValueError, match="R is not a rotation"):
        StereoCalibration.load(bad_rot)
    with pytest.raises(FileNotFoundError):
        StereoCalibration.load(tmp_path / "nope.yaml")
