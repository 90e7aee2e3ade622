"""The simulated overview camera: camera model, calibration file, renderer, completion states."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ards.completion.calibration import (
    CalibrationError,
    OverviewCalibration,
    sample_points_px,
)
from ards.completion.dataset import read_dataset, write_dataset
from ards.completion.patches import extract_patches
from ards.completion.ring import periodic_interp
from ards.drill_path import sample_points

from sim_devices.rendering.completion_states import COMPLETION_KINDS, random_state
from sim_devices.rendering.labelled_frames import dataset_info, labelled_frames
from sim_devices.rendering.overview_camera import default_camera, random_camera
from sim_devices.rendering.overview_renderer import OverviewRenderer, apparent_completion


@pytest.fixture(scope="module")
def egg() -> OverviewRenderer:
    return OverviewRenderer.random_egg(424242)


def test_default_camera_axes_and_scale() -> None:
    cam = default_camera()
    p = cam.project(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]))
    assert np.allclose(p[0], [(3840 - 1) / 2, (2160 - 1) / 2])
    assert p[1][0] - p[0][0] == pytest.approx(110.0, rel=1e-6)  # +x to the right
    assert p[0][1] - p[2][1] == pytest.approx(110.0, rel=1e-6)  # +y up the image
    assert cam.pixels_per_mm() == pytest.approx(110.0, rel=1e-6)


def test_sample_points_start_at_plus_x_and_run_counter_clockwise() -> None:
    mm = sample_points()
    assert mm.shape == (32, 2)
    assert np.allclose(mm[0], [4.0, 0.0]) and np.allclose(mm[8], [0.0, 4.0], atol=1e-12)
    px = sample_points_px(default_camera())
    # Seen from above (task y up the image), counter-clockwise means point 8 is above point 0.
    centre = px.mean(axis=0)
    assert px[0][0] > centre[0] and px[8][1] < centre[1]
    ang = np.unwrap(np.arctan2(-(px[:, 1] - centre[1]), px[:, 0] - centre[0]))
    assert np.all(np.diff(ang) > 0)
    assert np.allclose(np.linalg.norm(px - centre, axis=1), 440.0, rtol=1e-3)


def test_homography_agrees_with_projection() -> None:
    cam = random_camera(np.random.default_rng(5))
    pts = np.random.default_rng(1).uniform(-6, 6, size=(20, 2))
    hom = (cam.homography() @ np.column_stack([pts, np.ones(20)]).T).T
    assert np.allclose(hom[:, :2] / hom[:, 2:], cam.project(pts), atol=1e-6)


def test_calibration_file_round_trip(tmp_path: Path) -> None:
    cam = random_camera(np.random.default_rng(11))
    path = cam.save(tmp_path / "overview.json")
    back = OverviewCalibration.load(path)
    assert np.allclose(sample_points_px(back), sample_points_px(cam))
    assert back.image_size == (3840, 2160)
    assert json.loads(path.read_text())["format"] == "ards.overview_calibration"


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(format="other"), "not an overview calibration"),
        (lambda d: d.update(version=7), "version = 7"),
        (lambda d: d.update(K=[[1, 0], [0, 1]]), "K has shape (2, 2)"),
        (lambda d: d.pop("tvec_task_to_cam_mm"), "missing field 'tvec_task_to_cam_mm'"),
    ],
)
def test_bad_calibration_names_file_and_field(tmp_path: Path, edit, message: str) -> None:
    data = default_camera().to_dict()
    edit(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(CalibrationError, match=r"bad\.json") as exc:
        OverviewCalibration.load(path)
    assert message in str(exc.value)


def test_missing_calibration(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match="does not exist"):
        OverviewCalibration.load(tmp_path / "none.json")


def test_pose_varies_between_eggs() -> None:
    a = sample_points_px(OverviewRenderer.random_egg(1).calib)
    b = sample_points_px(random_camera(np.random.default_rng(2)))
    assert np.abs(a - b).max() > 5.0
    assert np.abs(a - sample_points_px(default_camera())).max() < 400  # still in view, near centre


def test_frame_shape_and_determinism(egg: OverviewRenderer) -> None:
    comp = np.full(720, 0.5)
    a = egg.render(comp, frame_seed=3)
    b = egg.render(comp, frame_seed=3)
    c = egg.render(comp, frame_seed=4)
    assert a.shape == (2160, 3840, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)
    diff = a.astype(np.int16) - c.astype(np.int16)
    assert 0.5 < float(np.abs(diff).mean()) < 8.0  # fresh sensor noise, same scene
    assert abs(float(diff.mean())) < 3.0
    again = OverviewRenderer.random_egg(424242).render(comp, frame_seed=3)
    assert np.array_equal(a, again)


def _groove_signal(egg: OverviewRenderer, level: float) -> float:
    """Mean change of the sample points' patches from the undrilled shell (same noise)."""
    pts = sample_points_px(egg.calib)
    base = extract_patches(egg.render(np.zeros(32), frame_seed=9), pts).astype(np.float32)
    cut = extract_patches(egg.render(np.full(32, level), frame_seed=9), pts).astype(np.float32)
    return float(np.abs(cut - base).mean())


def test_groove_look_grows_with_completion_and_saturates_above_80(egg: OverviewRenderer) -> None:
    s = {c: _groove_signal(egg, c) for c in (0.2, 0.4, 0.6, 0.8, 1.0)}
    assert s[0.2] < s[0.4] < s[0.6] < s[0.8]
    assert s[1.0] - s[0.8] < 0.25 * (s[0.8] - s[0.4])
    assert s[1.0] >= s[0.8] - 1e-6


def test_apparent_completion_curve() -> None:
    c = np.linspace(0, 1, 101)
    a = apparent_completion(c)
    assert np.allclose(a[c <= 0.7], c[c <= 0.7])
    assert np.all(np.diff(a) >= 0)
    assert a[-1] - a[80] < 0.25 * (a[80] - a[40])


def test_bridge_shows_only_where_it_is(egg: OverviewRenderer) -> None:
    """A 720-bin state: a narrow bridge (c = 0.1) at point 8 in a 0.9 groove."""
    theta = np.arange(720) * (2 * math.pi / 720)
    comp = np.full(720, 0.9)
    comp[np.abs(theta - theta[180]) < math.radians(5)] = 0.1  # point 8 is at 90 deg
    pts = sample_points_px(egg.calib)
    bridged = extract_patches(egg.render(comp, frame_seed=1), pts).astype(np.float32)
    uniform = extract_patches(egg.render(np.full(720, 0.9), frame_seed=1), pts).astype(np.float32)
    change = np.abs(bridged - uniform).mean(axis=(1, 2, 3))
    assert change[8] > 10 * change[24]
    assert int(np.argmax(change)) == 8


def test_drill_bit_in_view(egg: OverviewRenderer) -> None:
    pts = sample_points_px(egg.calib)
    tip = np.array([4.0, 0.0, 0.2])  # above point 0
    with_bit = extract_patches(egg.render(np.full(32, 0.3), drill_tip_mm=tip, frame_seed=2), pts)
    without = extract_patches(egg.render(np.full(32, 0.3), frame_seed=2), pts)
    change = np.abs(with_bit.astype(np.int16) - without.astype(np.int16)).mean(axis=(1, 2, 3))
    assert change[0] > 20 and change[16] < 1


def test_thickness_only_tints_the_groove(egg: OverviewRenderer) -> None:
    """The look follows the fraction c; a thinner shell is only a little more see-through."""
    pts = sample_points_px(egg.calib)

    def patches(level: float, thickness: float | np.ndarray) -> np.ndarray:
        comp = np.full(32, level)
        return extract_patches(egg.render(comp, thickness, frame_seed=5), pts).astype(np.float32)

    thin, thick = patches(0.5, 0.3), patches(0.5, np.full(8, 0.4))
    tint = float(np.abs(thin - thick).mean())
    step = float(np.abs(patches(0.5, 0.35) - patches(0.6, 0.35)).mean())
    assert 0 < tint < 0.5 * step


def test_bad_render_input(egg: OverviewRenderer) -> None:
    with pytest.raises(ValueError, match="completion"):
        egg.render(np.array([]))
    with pytest.raises(ValueError, match="completion"):
        egg.render(np.array([0.1, np.nan, 0.2]))
    with pytest.raises(ValueError, match="thickness"):
        egg.render(np.full(32, 0.2), thickness_mm=-0.1)
    cam = default_camera()
    cam.dist = np.array([0.1, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="distortion"):
        OverviewRenderer(calib=cam)


def test_periodic_interp_wraps() -> None:
    v = np.array([0.0, 1.0, 0.0, 1.0])
    assert periodic_interp(v, np.array([0.0]))[0] == pytest.approx(0.0)
    assert periodic_interp(v, np.array([math.pi / 4]))[0] == pytest.approx(0.5)
    assert periodic_interp(v, np.array([2 * math.pi - math.pi / 4]))[0] == pytest.approx(0.5)
    assert periodic_interp(v, np.array([2 * math.pi + math.pi / 2]))[0] == pytest.approx(1.0)


def test_random_states_cover_kinds_and_levels() -> None:
    rng = np.random.default_rng(0)
    states = [random_state(rng) for _ in range(200)]
    assert {k for _, k in states} == set(COMPLETION_KINDS)
    allv = np.concatenate([c for c, _ in states])
    assert allv.min() >= 0 and allv.max() <= 1
    hist, _ = np.histogram(allv, bins=5, range=(0, 1))
    assert hist.min() > 0.08 * allv.size  # every band well represented
    bridges = [c for c, k in states if k == "bridges"]
    assert all(c.max() - c.min() > 0.15 for c in bridges)


def simulated_dataset(out: Path, images: int, seed: int) -> dict[str, Any]:
    frames = labelled_frames(seed, images, images_per_egg=2, point_jitter_mm=0.03)
    return write_dataset(out, frames, dataset_info(seed, images, 2, 0.03))


def test_write_dataset_matches_the_format(tmp_path: Path) -> None:
    summary = simulated_dataset(tmp_path / "ds", images=3, seed=31)
    assert summary["images"] == 3 and sum(summary["kinds"].values()) == 3
    info = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    assert info["seed"] == 31 and info["crop_margin_mm"] == 2.0 and info["format"] == "png"
    samples = read_dataset(tmp_path / "ds")
    assert len(samples) == 3
    assert samples[0].meta["egg_seed"] == samples[1].meta["egg_seed"] != samples[2].meta["egg_seed"]
    for s in samples:
        img = s.load_image()
        h, w = img.shape[:2]
        assert w < 3840 and h < 2160  # a crop around the path
        assert s.points_px.shape == (32, 2) and s.levels.shape == (32,)
        assert np.all((s.points_px > 0) & (s.points_px < [w, h]))
    # The same labels as the frames the simulator hands out directly (rounded in the file).
    direct = [f.levels for f in labelled_frames(31, 3, images_per_egg=2)]
    assert np.allclose([s.levels for s in samples], direct, atol=1e-5)
    with pytest.raises(ValueError, match="exists"):
        simulated_dataset(tmp_path / "ds", images=1, seed=31)
    # Reproducible from the seed, byte for byte.
    simulated_dataset(tmp_path / "again", images=1, seed=31)
    first = (tmp_path / "ds" / "annotations.jsonl").read_text().splitlines()[0]
    assert (tmp_path / "again" / "annotations.jsonl").read_text().strip() == first
    png = "img_00000.png"
    assert (tmp_path / "again" / png).read_bytes() == (tmp_path / "ds" / png).read_bytes()
