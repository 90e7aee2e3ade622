"""The renderers cover any surface a specimen profile can draw (issue 16), refuse up front what
they cannot, scale with the path radius and draw bone for the skull."""

from __future__ import annotations

import math
import subprocess
import sys

import cv2
import numpy as np
import pytest
from ards.completion.calibration import sample_points_px
from ards.completion.occlusion import PATCH_HALF_DIAGONAL_MM, patch_half_diagonal_mm
from ards.completion.patches import PatchSpec
from ards.config import ConfigError
from ards.vision.config import DetectorConfig, for_radius

from sim_devices.params import WorldConfig
from sim_devices.rendering.coverage import CLIP_DEPTH_MM, check_renderable, scene_grid
from sim_devices.rendering.mscs_rig import simulated_calibration
from sim_devices.rendering.overview_renderer import OverviewRenderer
from sim_devices.rendering.task_grid import TaskGrid
from sim_devices.rendering.textures import bone_texture, shell_texture
from sim_devices.world import World


def curved_config() -> WorldConfig:
    """The issue's eggs: more curved and tilted than the defaults (they crashed the renderer)."""
    cfg = WorldConfig()
    cfg.eggs.curvature_radius_minor_mm = (14.0, 16.0)
    cfg.eggs.curvature_radius_major_mm = (17.0, 20.0)
    cfg.eggs.tilt_deg = (3.5, 6.0)
    return cfg


def skull_config() -> WorldConfig:
    cfg = WorldConfig()
    cfg.eggs.curvature_radius_minor_mm = (5.0, 7.0)
    cfg.eggs.curvature_radius_major_mm = (7.0, 10.0)
    cfg.eggs.tilt_deg = (5.0, 10.0)
    cfg.specimen.path_radius_mm = 2.0
    cfg.specimen.look = "bone"
    return cfg


def _hits_on_surface(cam, world: World) -> None:
    """Every pixel's base hit lies on the world's surface (the fixed point converged) and
    inside the grid."""
    geo = world.state().geometry
    for i in (0, 1):
        c = cam.renderer.cams[i]
        t = c.t0.astype(np.float64)
        x = c.origin[0] + t * c.dirs[..., 0]
        y = c.origin[1] + t * c.dirs[..., 1]
        z = c.origin[2] + t * c.dirs[..., 2]
        want = np.maximum(geo.surface_z(x, y), -CLIP_DEPTH_MM)
        err = np.abs(z - want)
        assert err.max() < 0.05  # the grid's bilinear heights on a steep or kinked far field
        near = (np.abs(x) < 4) & (np.abs(y) < 4)  # where the detector looks
        assert near.sum() > 10_000 and err[near].max() < 0.002
        rows, cols = cam.grid.shape
        assert c.gx0.min() >= 1 and c.gx0.max() <= cols - 2
        assert c.gy0.min() >= 1 and c.gy0.max() <= rows - 2


def test_curved_tilted_eggs_render():
    cfg = curved_config()
    check_renderable(cfg)
    # Seed 1 of this population crashed with "camera 0's view ... leaves the scene grid".
    world = World("detachable", 1, config=cfg)
    cam = world.stereo_camera()
    default = TaskGrid.covering(cam.calibration)
    assert cam.grid.shape[1] > default.shape[1]  # grown to the surface's view
    _hits_on_surface(cam, world)
    left, right = cam.render_now()
    assert left.shape == right.shape == (540, 960, 3)
    assert 60 < left.mean() < 230


def test_default_egg_keeps_its_grid():
    world = World("detachable", 1)
    calib = simulated_calibration()
    grid = scene_grid(calib, world.state().geometry.surface_z)
    assert grid == TaskGrid.covering(calib)  # so eggs render bit for bit as before


def test_skull_world_renders_stereo_and_overview():
    cfg = skull_config()
    check_renderable(cfg)
    world = World("detachable", 2, config=cfg)
    cam = world.stereo_camera()
    _hits_on_surface(cam, world)
    left, right = cam.render_now()
    assert left.shape == (540, 960, 3) and left.std() > 5
    # The square rendered anew follows the radius (r + 2 mm: 4 mm half side, not the egg's 6).
    rows = cam._animate[0]
    assert abs((rows.stop - rows.start) * cam.grid.res_mm - 8.0) < 0.1
    ov = world.overview_camera()
    assert ov.calibration.radius_mm == 2.0
    assert ov.calibration.pixels_per_mm() == pytest.approx(220.0, rel=0.05)  # zoomed 2x
    pts = sample_points_px(ov.calibration)
    assert np.all(pts > 0) and np.all(pts[:, 0] < 3840) and np.all(pts[:, 1] < 2160)
    img = ov.render_now()
    assert img.shape == (2160, 3840, 3)


def test_unrenderable_config_refused_naming_the_field():
    cfg = WorldConfig()
    cfg.eggs.curvature_radius_minor_mm = (1.0, 2.0)
    cfg.eggs.curvature_radius_major_mm = (3.0, 4.0)
    with pytest.raises(ConfigError, match=r"eggs\.curvature_radius_minor_mm = \(1\.0, 2\.0\): "):
        check_renderable(cfg)
    cfg = WorldConfig()
    cfg.eggs.tilt_deg = (60.0, 70.0)
    with pytest.raises(ConfigError, match=r"eggs\.tilt_deg = \(60\.0, 70\.0\): "):
        check_renderable(cfg)
    cfg = WorldConfig()
    cfg.specimen.path_radius_mm = 7.5
    with pytest.raises(ConfigError, match=r"specimen\.path_radius_mm = 7\.5: .*field of view"):
        check_renderable(cfg)


def test_trial_with_unrenderable_world_fails_fast(tmp_path):
    toml = tmp_path / "world.toml"
    toml.write_text(
        "[eggs]\ncurvature_radius_minor_mm = [1.0, 2.0]\ncurvature_radius_major_mm = [3.0, 4.0]\n"
    )
    args = ["trial", "--scenario", "detachable", "--seed", "1", "--world-config", str(toml)]
    out = subprocess.run(
        [sys.executable, "-m", "ards", *args, "--out", str(tmp_path / "t"), "--quiet"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2
    assert "eggs.curvature_radius_minor_mm = (1.0, 2.0)" in out.stderr
    assert "EOFError" not in out.stderr and "Traceback" not in out.stderr


def test_vision_process_failure_surfaces_its_message(tmp_path):
    """A world the cameras cannot draw that got past the up-front check: the vision process
    says why, the main process raises that (not an EOFError)."""
    from ards.lcm_bus import Bus
    from ards.runtime.vision_pipeline import PipelinedVision, VisionProcessError
    from ards.vision import DEFAULT_CONFIG_PATH, load_detector_config

    cfg = WorldConfig()
    cfg.eggs.curvature_radius_minor_mm = (0.3, 0.5)  # the rays graze its sides
    cfg.eggs.curvature_radius_major_mm = (0.3, 0.5)
    world = World("detachable", 1, config=cfg)
    with pytest.raises(VisionProcessError, match=r"could not start: ConfigError: eggs: "):
        PipelinedVision(
            Bus("memq://"),
            world,
            tmp_path / "mscs.yaml",
            load_detector_config(DEFAULT_CONFIG_PATH),
            lambda: 0.0,
        )


def test_bone_look_differs_from_eggshell_and_is_deterministic():
    grid = TaskGrid(-3.0, -3.0, 0.02, (300, 300))
    shell, bone = shell_texture(grid, seed=4), bone_texture(grid, seed=4)
    assert np.array_equal(bone, bone_texture(grid, seed=4))
    assert not np.array_equal(bone, bone_texture(grid, seed=5))
    hs, hb = cv2.cvtColor(shell, cv2.COLOR_BGR2HSV), cv2.cvtColor(bone, cv2.COLOR_BGR2HSV)
    # Bone is paler (less saturated) and brighter than the shell ...
    assert hb[..., 1].mean() < hs[..., 1].mean() - 15
    assert hb[..., 2].mean() > hs[..., 2].mean() + 5
    # ... and stays in the detector's shell band, so the Deflection Detector segments it.
    h, s, v = hb[..., 0], hb[..., 1], hb[..., 2]
    inside = (h >= 8) & (h <= 30) & (s >= 60) & (v >= 110)
    assert inside.mean() > 0.98
    # The overview: the same specimen seed, bone against eggshell.
    egg = OverviewRenderer.for_specimen(7, path_radius_mm=2.0).render(np.full(32, 0.5))
    skull = OverviewRenderer.for_specimen(7, path_radius_mm=2.0, look="bone")
    frame = skull.render(np.full(32, 0.5), frame_seed=0)
    assert np.array_equal(frame, skull.render(np.full(32, 0.5), frame_seed=0))
    assert np.abs(frame.astype(int) - egg.astype(int)).mean() > 5
    b, g, r = (frame[..., i].astype(float).mean() for i in range(3))
    assert r > g > b  # ivory with a pink tint


def test_sutures_darken_the_bone_beside_the_path():
    from sim_devices.rendering.bone import random_sutures, suture_shade

    sut = random_sutures(np.random.default_rng(3), 2.0)
    x, y = np.meshgrid(np.linspace(-9, 9, 361), np.linspace(-9, 9, 361))
    shade = suture_shade(x, y, sut)
    assert shade.min() < 0.85  # a seam in view
    inside = np.hypot(x, y) < 2.5  # the window and its groove stay clear of them
    assert shade[inside].min() > 0.99


def test_detector_config_for_radius():
    d = for_radius(DetectorConfig(), 4.0)
    assert d == DetectorConfig()  # the egg's is the shipped one
    s = for_radius(DetectorConfig(), 2.0)
    assert s.path.radius_mm == 2.0 and s.crop.half_size_mm == 3.5
    assert s.segmentation.inner_margin_mm == 0.5 == s.segmentation.outer_margin_mm
    # the least pixel counts follow the areas: the inner disc (1.5 / 3.2 mm)^2, the outer
    # area (7^2 - pi 2.5^2) / (11^2 - pi 4.8^2)
    assert s.classifier.min_inner_px == round(1500 * (1.5 / 3.2) ** 2) == 330
    assert s.classifier.min_outer_px == round(
        1500 * (49 - math.pi * 6.25) / (121 - math.pi * 23.04)
    )
    custom_px = DetectorConfig()
    custom_px.classifier.min_inner_px = 2000
    assert for_radius(custom_px, 2.0).classifier.min_inner_px == 2000
    custom = DetectorConfig()
    custom.crop.half_size_mm = 4.2
    assert for_radius(custom, 2.0).crop.half_size_mm == 4.2  # a file's choice is kept
    with pytest.raises(ConfigError, match=r"path\.radius_mm"):
        for_radius(DetectorConfig(), 0.0)


def test_occlusion_patch_stays_in_mm():
    """The CNN's patch keeps the egg's 1.6 mm on a skull (the groove's share of it is what the
    model learnt), and the occlusion check uses that patch."""
    assert PatchSpec().side_mm == 1.6
    assert patch_half_diagonal_mm() == PATCH_HALF_DIAGONAL_MM == pytest.approx(0.8 * 2**0.5)
    assert patch_half_diagonal_mm(0.8) == pytest.approx(PATCH_HALF_DIAGONAL_MM / 2)


def test_rig_camera_process_failure_surfaces_its_message():
    """The simulated rig's camera process (ards sim arm): its start-up failure comes back as
    its message on the world side's next pump."""
    import time

    from sim_devices.rig.render_process import RenderProcess, RenderProcessError

    cfg = WorldConfig()
    cfg.eggs.curvature_radius_minor_mm = (0.3, 0.5)
    cfg.eggs.curvature_radius_major_mm = (0.3, 0.5)
    world = World("detachable", 1, config=cfg)
    proc = RenderProcess(world, stereo_shm="ards-test-rend16-none", overview_shm=None)
    try:
        proc.proc.join(timeout=120.0)  # it ends as soon as it has said why
        assert not proc.proc.is_alive()
        with pytest.raises(RenderProcessError, match=r"could not start: ConfigError: eggs: "):
            for _ in range(50):
                world.step(0.05)
                proc.pump()
                time.sleep(0.01)
    finally:
        proc.close()
