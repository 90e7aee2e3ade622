"""The simulated MSCS: calibration file, geometric consistency of the renderer, occluders, noise."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from ards.vision.mscs_calibration import MscsCalibration

from sim_devices.rendering.drill import DrillBit
from sim_devices.rendering.mscs_rig import MscsRigSpec, simulated_calibration
from sim_devices.rendering.stereo import CATCH_UP_FRAMES, CONVERGED_MM, StereoRenderer
from sim_devices.rendering.task_grid import TaskGrid
from sim_devices.rendering.textures import shell_texture


@pytest.fixture(scope="module")
def calib() -> MscsCalibration:
    return simulated_calibration()


@pytest.fixture(scope="module")
def scene(calib):
    grid = TaskGrid.covering(calib)
    x, y = grid.coords()
    # A curved, tilted shell: sphere of radius 25 mm, 0.1 slope along x.
    base = (-(x**2 + y**2) / 50.0 + 0.1 * x + 0 * y).astype(np.float32)
    renderer = StereoRenderer(calib, grid, base, blur_sigma_px=0.0, seed=3)
    return grid, base, renderer


def test_rig_geometry_matches_the_stated_spec(calib):
    spec = MscsRigSpec()
    assert calib.baseline_mm == pytest.approx(spec.baseline_mm, rel=1e-9)
    assert calib.image_size == (960, 540)
    # The task origin is near the image centre of both cameras, ~500 mm away.
    for cam in (0, 1):
        px = calib.project(cam, np.zeros((1, 3)))[0]
        assert abs(px[0] - 480) < 40 and abs(px[1] - 270) < 60
        _, centre = calib.camera_pose(cam)
        assert np.linalg.norm(centre) == pytest.approx(503.6, abs=0.5)
    # Field of view at the working distance: about 30 mm across 960 px.
    grid = TaskGrid.covering(calib, margin_mm=0.0)
    width_mm = grid.shape[1] * grid.res_mm
    assert 28.0 < width_mm < 36.0


def test_yaml_round_trip(calib, tmp_path):
    path = calib.write_yaml(tmp_path / "mscs.yaml")
    text = path.read_text()
    for key in ("K1", "D1", "K2", "D2", "R", "T", "image_width", "image_height", "T_task_cam"):
        assert f"{key}:" in text
    back = MscsCalibration.read_yaml(path)
    for name in ("K1", "D1", "K2", "D2", "R", "T", "T_task_cam"):
        np.testing.assert_allclose(getattr(back, name), getattr(calib, name), atol=1e-12)
    assert back.image_size == calib.image_size


def test_yaml_keeps_a_sessions_rms_error(calib, tmp_path):
    # The simulator's file has none; a calibration session's (ards calibrate) carries its own.
    assert "rms_px" not in calib.write_yaml(tmp_path / "sim.yaml").read_text()
    assert MscsCalibration.read_yaml(tmp_path / "sim.yaml").rms_px is None
    session = dataclasses.replace(calib, rms_px=0.137)
    back = MscsCalibration.read_yaml(session.write_yaml(tmp_path / "session.yaml"))
    assert back.rms_px == pytest.approx(0.137, abs=1e-12)
    np.testing.assert_allclose(back.T_task_cam, calib.T_task_cam, atol=1e-12)


def test_read_yaml_names_missing_key(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("%YAML:1.0\n---\nimage_width: 960\n")
    with pytest.raises(ValueError, match="K1"):
        MscsCalibration.read_yaml(bad)


@pytest.mark.parametrize("point", [(0.0, 0.0), (5.0, 3.0), (-7.0, -4.0)])
def test_rendered_dot_lands_where_the_calibration_projects_it(calib, scene, point):
    grid, base, renderer = scene
    x, y = grid.coords()
    px, py = point
    lift = 0.3  # render a changed height, not the base, to exercise the per-frame refinement
    pz = -(px**2 + py**2) / 50.0 + 0.1 * px + lift
    blob = np.exp(-((x - px) ** 2 + (y - py) ** 2) / (2 * 0.1**2))
    colour = np.zeros((*grid.shape, 3), np.uint8)
    colour[..., 1] = (blob * 255).astype(np.uint8)
    images = renderer.render(colour, base + lift)
    for cam, img in enumerate(images):
        w = img[..., 1].astype(np.float64)
        w[w < 20] = 0
        yy, xx = np.mgrid[: w.shape[0], : w.shape[1]]
        centroid = np.array([(w * xx).sum() / w.sum(), (w * yy).sum() / w.sum()])
        expected = calib.project(cam, np.array([[px, py, pz]]))[0]
        np.testing.assert_allclose(centroid, expected, atol=0.05)


def test_drill_occludes_and_shadows(scene):
    grid, base, renderer = scene
    colour = shell_texture(grid, seed=2)
    plain, _ = renderer.render(colour)
    drill = DrillBit(tip_mm=(1.0, 0.5, float(-(1.0 + 0.25) / 50.0 + 0.1)))
    with_bit, _ = renderer.render(colour, drill=drill)
    changed = np.any(plain != with_bit, axis=2)
    assert changed.sum() > 500  # the bit and its shadow are visible
    # The tip's pixel shows grey steel (low saturation), not shell.
    u, v = renderer.calib.project(0, np.array([drill.tip_mm]))[0] + np.array([0.0, -3.0])
    b, g, r = with_bit[int(v), int(u)].astype(int)
    assert max(b, g, r) - min(b, g, r) < 25
    # The shadow is darker shell (same pixels got darker, never brighter, outside the bit).
    darker = (with_bit.astype(int).sum(axis=2) < plain.astype(int).sum(axis=2) * 0.6) & changed
    assert darker.sum() > 100
    # Far from the bit nothing changes.
    assert not changed[:, :100].any()


def test_noise_is_seeded_and_has_the_requested_sigma(scene):
    grid, _, r = scene
    colour = np.full((*grid.shape, 3), 128, np.uint8)
    frames = []
    for _ in range(2):
        r.reseed(11)
        frames.append(r.render(colour, noise_sigma=3.0)[0])
    np.testing.assert_array_equal(frames[0], frames[1])
    assert frames[0].astype(float).std() == pytest.approx(3.0, rel=0.1)
    assert np.any(r.render(colour, noise_sigma=3.0)[0] != frames[0])  # the next frame differs
    # A lighting gain scales the image.
    bright, _ = r.render(colour, gain=1.5)
    assert abs(float(bright.mean()) - 192.0) < 1.0


def test_grid_that_does_not_cover_the_view_is_refused(calib):
    small = TaskGrid(-2.0, -2.0, 0.02, (200, 200))
    with pytest.raises(ValueError, match="leaves the scene grid"):
        StereoRenderer(calib, small, np.zeros(small.shape, np.float32))


def test_colour_and_height_shapes_are_checked(scene):
    grid, _, renderer = scene
    with pytest.raises(ValueError, match="colour"):
        renderer.render(np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(ValueError, match="height"):
        renderer.render(np.zeros((*grid.shape, 3), np.uint8), np.zeros((5, 5), np.float32))


def test_changed_region_fast_path_matches_a_full_render(scene):
    grid, base, renderer = scene
    x, y = grid.coords()
    colour = shell_texture(grid, seed=5)
    renderer.render(colour, base)  # the full render the fast path builds on
    r0, r1 = round((-5 - grid.y0_mm) / grid.res_mm), round((5 - grid.y0_mm) / grid.res_mm)
    c0, c1 = round((-5 - grid.x0_mm) / grid.res_mm), round((5 - grid.x0_mm) / grid.res_mm)
    box = (slice(r0, r1), slice(c0, c1))
    height = base.copy()
    bump = np.broadcast_to((x**2 + y**2) < 9.0, grid.shape)
    height[bump] -= 0.25
    colour2 = colour.copy()
    colour2[bump] = (colour2[bump] * 0.8).astype(np.uint8)
    fast = renderer.render(colour2, height, changed=box)
    renderer._last.clear()
    full = renderer.render(colour2, height)
    for a, b in zip(fast, full):
        assert int(np.abs(a.astype(int) - b.astype(int)).max()) <= 1
    assert np.any(fast[0] != renderer.render(colour)[0])  # the change is visible


def test_a_change_is_caught_up_in_the_frames_after_it(calib, scene):
    """Changed-region frames are relative to the last frame: a sudden change is traced where it
    happened and stepped on in the next frames that report no change, until it has converged;
    an unchanged scene costs no tracing at all."""
    grid, base, _ = scene
    x, y = grid.coords()
    colour = shell_texture(grid, seed=5)
    fast_r = StereoRenderer(calib, grid, base, blur_sigma_px=0.0, height_iterations=1)
    exact_r = StereoRenderer(calib, grid, base, blur_sigma_px=0.0, height_iterations=12)
    box = tuple(slice(round((-5 - o) / grid.res_mm), round((5 - o) / grid.res_mm)) for o in
                (grid.y0_mm, grid.x0_mm))  # fmt: skip
    nothing = (slice(0, 0), slice(0, 0))
    fast_r.render(colour, base)
    r = np.hypot(*np.broadcast_arrays(x, y))
    bump = 0.25 * np.cos(np.pi / 2 * np.clip((r - 2.0) / 1.0, 0.0, 1.0)) ** 2  # smooth, 1 mm edge
    height = (base - bump).astype(np.float32)
    exact_t = exact_r.surface_hits(0, height)[0]

    def t_error() -> float:  # mm along the rays, over the traced window
        return float(np.abs(fast_r._scene[0][1] - exact_t)[:, 200:760].max())

    fast_r.render(colour, height, changed=box)
    errors = [t_error()]
    for _ in range(CATCH_UP_FRAMES):
        later = fast_r.render(colour, height, changed=nothing, refresh=box)[0]
        errors.append(t_error())
    assert errors[0] > 0.004  # one step from the old surface: micrometres off on the bump
    assert errors[-1] < CONVERGED_MM and errors == sorted(errors, reverse=True), errors
    assert 0 not in fast_r._pending  # converged: the next unchanged frame traces nothing
    again = fast_r.render(colour, height, changed=nothing, refresh=box)[0]
    assert np.array_equal(again, later)


def test_a_window_catches_up_for_a_few_frames_even_if_the_scene_changes_in_every_one(calib, scene):
    """Each traced window counts its own catch-up frames down: a small change in every frame
    (a groove being cut) must not keep a large window from an earlier change traced for ever."""
    grid, base, _ = scene
    x, y = grid.coords()
    x, y = np.broadcast_arrays(x, y)
    colour = shell_texture(grid, seed=5)
    r = StereoRenderer(calib, grid, base, blur_sigma_px=0.0, height_iterations=1)
    r.render(colour, base)
    rr = np.hypot(x, y)
    bump = 0.25 * np.cos(np.pi / 2 * np.clip((rr - 2.0) / 1.0, 0.0, 1.0)) ** 2  # as above
    height = (base - bump).astype(np.float32)
    box = tuple(slice(round((-5 - o) / grid.res_mm), round((5 - o) / grid.res_mm)) for o in
                (grid.y0_mm, grid.x0_mm))  # fmt: skip
    r.render(colour, height, changed=box)
    ((big, _),) = r._pending[0]
    pit = np.hypot(x - 6.0, y) < 0.8
    rows, cols = np.nonzero(pit)
    small = (slice(rows.min(), rows.max() + 1), slice(cols.min(), cols.max() + 1))
    for _ in range(CATCH_UP_FRAMES + 2):
        height = height.copy()
        height[pit] -= 0.02  # the pit deepens by 20 um in every frame
        r.render(colour, height, changed=small)
    windows = [w for w, _ in r._pending.get(0, [])]
    assert windows, "the pit is still moving, so its window catches up"
    area = max((w[0].stop - w[0].start) * (w[1].stop - w[1].start) for w in windows)
    assert area < 0.5 * (big[0].stop - big[0].start) * (big[1].stop - big[1].start), windows


def test_changed_region_frames_track_a_gradually_pressed_flap(calib, scene):
    """Frame after frame the fast path's hits start from the last frame's: a flap pressed a
    little each frame stays at least as close to the converged surface as a full render."""
    grid, base, _ = scene
    x, y = grid.coords()
    colour = shell_texture(grid, seed=5)
    fast_r = StereoRenderer(calib, grid, base, blur_sigma_px=0.7, seed=3)
    full_r = StereoRenderer(calib, grid, base, blur_sigma_px=0.7, seed=3)
    exact_r = StereoRenderer(calib, grid, base, blur_sigma_px=0.7, height_iterations=12)
    r = np.hypot(*np.broadcast_arrays(x, y))
    u = np.clip((r - 4.0) / 0.25, -1.0, 1.0)
    groove = (0.3 * np.cos(np.pi * u / 2) ** 2).astype(np.float32)  # a smooth 0.3 mm groove
    box = tuple(slice(round((-6 - o) / grid.res_mm), round((6 - o) / grid.res_mm)) for o in
                (grid.y0_mm, grid.x0_mm))  # fmt: skip
    fast_r.render(colour, base - groove)
    for k in range(1, 13):
        height = (base - groove - 0.01 * k * (r < 4.0)).astype(np.float32)
        fast = fast_r.render(colour, height, changed=box)[0].astype(int)
        full = full_r.render(colour, height)[0].astype(int)
        exact = exact_r.render(colour, height)[0].astype(int)
        err_fast = np.abs(fast - exact)[:, 200:760].max()
        err_full = np.abs(full - exact)[:, 200:760].max()
        assert err_fast <= max(err_full, 1), k
