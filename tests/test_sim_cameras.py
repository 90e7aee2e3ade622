"""Camera sources on the simulated world, and their images through the vision core."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from sim_devices import profiles
from sim_devices.devices.arm import MODE_VELOCITY
from sim_devices.rendering import cameras
from sim_devices.rendering.ground_truth import true_depth_rectified
from sim_devices.scoring import scorer
from sim_devices.scripted import Driver
from sim_devices.world import World

pytest.importorskip("ards._host", reason="the C++ vision core (ards._host) is not built")
import ards.vision as vision
from ards.vision.config import for_radius


@pytest.fixture(scope="module")
def detachable_rig(tmp_path_factory: pytest.TempPathFactory):
    world = World("detachable", 2)
    cam = world.stereo_camera()
    path = cam.write_calibration(tmp_path_factory.mktemp("calib") / "mscs.yaml")
    return world, cam, path


@pytest.mark.slow
def test_stereo_source_paces_frames_and_freezes() -> None:
    world = World("fresh", 1)
    cam = world.stereo_camera(fps=20.0)
    f1 = cam.read()
    assert f1 is not None and f1.seq == 1 and f1.left.shape == (540, 960, 3)
    assert f1.left.dtype == np.uint8 and f1.right.shape == (540, 960, 3)
    assert cam.read() is None  # the next exposure is not due yet
    world.step(0.05)
    f2 = cam.read()
    assert f2 is not None and f2.seq == 2 and f2.utime == f1.utime + 50_000
    assert not np.array_equal(f1.left, f2.left)  # fresh noise and lighting every frame
    world.inject("camera_freeze", duration_s=0.5)
    world.step(0.1)
    assert cam.read() is f2 and cam.read() is f2  # a stalled driver repeats its last frame
    world.step(0.5)
    f3 = cam.read()
    assert f3 is not None and f3.seq == 3


def _show_moved(
    world: World, flap_q: list[float] | None = None, clamp_shift_mm: float | None = None
):
    """Show the world's cameras a pose moved by ``flap_q`` (added) or sunk by ``clamp_shift_mm``."""
    state = world.state()
    pose = state.pose
    if flap_q is not None:
        pose = replace(pose, flap_q=pose.flap_q + np.asarray(flap_q))
    if clamp_shift_mm is not None:
        pose = replace(pose, clamp_shift_mm=clamp_shift_mm)
    world.show(replace(state, pose=pose))


def test_the_scene_reports_what_changed_since_the_last_frame() -> None:
    """The stereo scene tells the renderer which grid region to trace anew: nothing while the
    world is still, the flap when it moves, the groove cells a cut deepened, everything when the
    egg sinks on its clamp."""
    world = World("detachable", 2)
    scene = world.stereo_camera().scene
    scene.update()  # the groove cut into the base surface
    assert scene.changed is not None
    scene.update()
    assert scene.changed is None
    _show_moved(world, flap_q=[0.01, 0.0, 0.0])  # the flap pressed down by 10 um
    scene.update()
    assert scene.changed == scene.inside_box
    scene.update()
    assert scene.changed is None
    # Below the renderer's 1 um tolerance a move waits until it adds up: the height map keeps
    # the pose last drawn, so the picture stays one consistent surface.
    before = scene.height.copy()
    step = [0.6 * cameras.MOVE_STEP_MM, 0.0, 0.0]
    _show_moved(world, flap_q=step)
    scene.update()
    assert scene.changed is None and np.array_equal(scene.height, before)
    _show_moved(world, flap_q=step)
    scene.update()
    assert scene.changed == scene.inside_box and not np.array_equal(scene.height, before)
    _show_moved(world, flap_q=[0.0, 0.3 * cameras.MOVE_STEP_MM, 0.0])  # a tilt, per mm
    scene.update()
    assert scene.changed == scene.inside_box  # 1.2 um at the rim, 4 mm from the axis
    g = world.state().groove
    depth = np.array(g.depth)
    depth[100:104] += 0.01
    world.show(replace(world.state(), groove=replace(g, depth=depth, version=g.version + 1)))
    scene.update()
    rows, cols = scene.changed
    cells = np.isin(scene.band_bin, np.arange(100, 104))
    assert rows.start <= scene.band_rows[cells].min() and rows.stop > scene.band_rows[cells].max()
    assert cols.start <= scene.band_cols[cells].min() and cols.stop > scene.band_cols[cells].max()
    assert (rows.stop - rows.start) * (cols.stop - cols.start) < 0.1 * scene.height.size
    _show_moved(
        world, clamp_shift_mm=0.3 / world.scenario.egg.clamp_n_mm
    )  # the egg sinks under 0.3 N
    scene.update()
    assert scene.changed == (slice(None), slice(None))
    # What the camera takes is everything since it last took it, however often the scene was
    # updated in between.
    scene.take_changed()
    _show_moved(world, flap_q=[0.01, 0.0, 0.0])
    scene.update()
    scene.update()
    assert scene.changed is None and scene.take_changed() == scene.inside_box
    assert scene.take_changed() is None


@pytest.mark.slow
def test_overview_source_shows_the_groove() -> None:
    fresh = World("fresh", 3).overview_camera().read()
    drilled = World("detachable", 3).overview_camera().read()
    assert fresh is not None and drilled is not None
    assert fresh.image.shape == (2160, 3840, 3) and fresh.image.dtype == np.uint8
    cam = World("fresh", 3).overview_camera()
    ring = cam.calibration.project(
        np.column_stack(
            [
                4 * np.cos(np.linspace(0, 6.28, 64)),
                4 * np.sin(np.linspace(0, 6.28, 64)),
                0 * np.ones(64),
            ]
        )
    ).astype(int)
    a = fresh.image[ring[:, 1], ring[:, 0]].astype(float).mean()
    b = drilled.image[ring[:, 1], ring[:, 0]].astype(float).mean()
    assert abs(a - b) > 10  # the groove along the path looks different from the shell


@pytest.mark.slow
def test_rendered_depth_matches_the_true_surface(detachable_rig) -> None:
    world, cam, calib_path = detachable_rig
    frame = cam.read()
    assert frame is not None
    est = vision.DepthEstimator(calib_path)
    rect = est.rectification
    depth = est.depth(frame.left, frame.right)
    height, _ = cam.scene.update()
    assert depth.shape == (540, 960)
    truth = true_depth_rectified(cam.renderer, height, rect.R1, rect.P1)
    h, w = depth.shape
    centre = (slice(h // 4, 3 * h // 4), slice(w // 4, 3 * w // 4))
    d, t = depth[centre], truth[centre]
    ok = np.isfinite(d)
    assert ok.mean() > 0.8
    err = np.abs(d[ok] - t[ok])
    # The MSCS's stated precision is 0.10 +- 0.02 mm; the groove's walls are the worst pixels.
    assert np.median(err) < 0.05
    assert np.percentile(err, 90) < 0.15


def _true_d_mean(cam, height_now, height_base, result, rect) -> float:
    """dD the detector should report: true depth change, averaged over its own masks."""
    z_now = true_depth_rectified(cam.renderer, height_now, rect.R1, rect.P1, roi=result.crop)
    z_base = true_depth_rectified(cam.renderer, height_base, rect.R1, rect.P1, roi=result.crop)
    dz = z_now - z_base
    inner = result.inner_mask > 0
    outer = result.outer_mask > 0
    return float(dz[inner].mean() - dz[outer].mean())


def _press_the_flap(world, cam, calib_path, force_limit_n: float, up_to_mm: float) -> list:
    """Press the flap at -0.05 mm/s; at every 0.03 mm of true deflection run the detector.

    Stops at ``force_limit_n`` or past ``up_to_mm``. Returns (true deflection from the scorer, dD,
    dD expected from the rendered heights over the detector's own masks, state) per step.
    """
    det = vision.DeflectionDetector(calib_path)
    drv = Driver(world)
    x, y = 3.3, 0.0
    zs = scorer.surface_z(world, x, y)
    drv.move_to((x, y, zs + 0.05))
    world.step(0.1)
    frame = cam.read()
    det.set_baseline(frame.left, frame.right)
    base_height = cam.scene.height.copy()
    rect = det.rectification
    steps = []
    for _ in range(160):
        drv.send(MODE_VELOCITY, velocity=(0.0, 0.0, -0.05), max_speed=0.05)
        world.step(0.25)
        if world.contact_force_n() >= force_limit_n:
            break
        truth_mean = scorer.flap_deflection_mm(world)
        if truth_mean < 0.03 * (len(steps) + 1):
            continue
        frame = cam.read()
        if frame is None:
            continue
        r = det.process(frame.left, frame.right, masks=True)
        expected = _true_d_mean(cam, cam.scene.height, base_height, r, rect)
        steps.append((truth_mean, r.d_mean_mm, expected, r.state))
        if truth_mean >= up_to_mm:
            break
    return steps


def _table(steps: list) -> str:
    return "\n".join(
        f"true {t:.3f} mm: dD {d:.4f} (dD - true {d - t:+.4f}, dD - over masks {d - e:+.4f})"
        for t, d, e, _ in steps
    )


@pytest.mark.slow
def test_flap_deflection_through_the_vision_core_within_0_02_mm(detachable_rig) -> None:
    """Up to the palpation force limit (0.40 N): true deflections 0.03 to about 0.18 mm."""
    world, cam, calib_path = detachable_rig
    steps = _press_the_flap(world, cam, calib_path, force_limit_n=0.40, up_to_mm=1.0)
    assert len(steps) >= 3
    # The vision core measures what the rendered surface did over the pixels it chose ...
    assert all(abs(d - e) < 0.02 for _, d, e, _ in steps), _table(steps)
    # ... and that is the flap's true deflection (the scorer's): the requirement.
    assert all(abs(d - t) < 0.02 for t, d, _, _ in steps), _table(steps)
    assert steps[-1][1] > 0.12 and steps[-1][3] == vision.STATE_DETACHABLE
    assert steps[0][3] == vision.STATE_NON_DETACHABLE


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="known gap: past about 0.21 mm the detector under-reads the pressed (tilted) flap, "
    "-0.02 mm at 0.24, -0.03 at 0.27, -0.06 at 0.30 (its deepest part leaves the tracking range of "
    "the current pair and is dropped as invalid depth)",
)
def test_flap_deflection_within_0_02_mm_up_to_0_30_mm(tmp_path) -> None:
    """The issue's range, 0.05 to 0.30 mm: pressing past the force limit (0.62 N for 0.30 mm)."""
    world = World("detachable", 2)
    cam = world.stereo_camera()
    calib_path = cam.write_calibration(tmp_path / "mscs.yaml")
    steps = _press_the_flap(world, cam, calib_path, force_limit_n=1.0, up_to_mm=0.30)
    # Anything but the known gap is a failure, not the expected one (pytest.fail is no
    # AssertionError).
    if steps[-1][0] < 0.30 or not all(abs(d - e) < 0.02 for _, d, e, _ in steps):
        pytest.fail(_table(steps))
    assert all(abs(d - t) < 0.02 for t, d, _, _ in steps), _table(steps)


@pytest.mark.slow
def test_attached_flap_stays_non_detachable_at_the_force_limit(tmp_path) -> None:
    world = World("near-complete-attached", 2)
    cam = world.stereo_camera()
    det = vision.DeflectionDetector(cam.write_calibration(tmp_path / "mscs.yaml"))
    drv = Driver(world)
    zs = scorer.surface_z(world, 3.3, 0.0)
    drv.move_to((3.3, 0.0, zs + 0.02))
    frame = cam.read()
    det.set_baseline(frame.left, frame.right)
    while world.contact_force_n() < 0.40:
        drv.send(MODE_VELOCITY, velocity=(0.0, 0.0, -0.05), max_speed=0.05)
        world.step(0.1)
    world.step(0.05)
    frame = cam.read()
    assert frame is not None
    r = det.process(frame.left, frame.right)
    assert r.state == vision.STATE_NON_DETACHABLE and abs(r.d_mean_mm) < 0.05


@pytest.mark.slow
def test_a_crack_while_drilling_shows_as_deflection(tmp_path) -> None:
    from sim_devices.scripted import drill_pass, path_below_surface

    world = World("crack", 3)
    cam = world.stereo_camera()
    det = vision.DeflectionDetector(cam.write_calibration(tmp_path / "mscs.yaml"))
    frame = cam.read()
    det.set_baseline(frame.left, frame.right)
    before = det.process(frame.left, frame.right)
    assert abs(before.d_mean_mm) < 0.02
    drill_pass(world, path_below_surface(world, lambda t: 0.75 * t))
    assert scorer.score(world).cracked
    world.step(0.05)
    frame = cam.read()
    after = det.process(frame.left, frame.right)
    assert after.d_mean_mm > 0.08  # the flap has dropped: the monitor sees it


@pytest.mark.slow
def test_a_skull_flap_moving_with_its_bent_rim_reads_still_against_the_rim(tmp_path) -> None:
    """The bone around a skull window bends under a press (pose.surround_q, drawn out to its
    reach). A flap moving with it, as an attached flap in soft bone does, reads well under its
    heave against a narrow rim (segmentation.outer_width_mm) and more against the whole outer
    area (the egg's setting); a free flap on a still rim reads its heave against either."""
    world = World("detachable", 1, config=profiles.load("mouse-skull"))
    cam = world.stereo_camera()
    calib = cam.write_calibration(tmp_path / "mscs.yaml")
    rim_cfg = for_radius(vision.load_detector_config(None), 2.0)
    rim_cfg.segmentation.outer_width_mm = 0.5
    dets = {
        "rim": vision.DeflectionDetector(calib, rim_cfg),
        "all": vision.DeflectionDetector(calib, for_radius(vision.load_detector_config(None), 2.0)),
    }
    left, right = cam.render_now()
    for det in dets.values():
        det.set_baseline(left, right)
    state = world.state()
    heave = np.array([0.06, 0.0, 0.0])

    def read(flap_q, surround_q) -> dict[str, float]:
        pose = replace(state.pose, flap_q=state.pose.flap_q + flap_q, surround_q=surround_q)
        world.show(replace(state, pose=pose))
        left, right = cam.render_now()
        out = {}
        for name, det in dets.items():
            r = det.process(left, right)
            assert r.state != 2, r.reason  # valid
            out[name] = abs(r.d_mean_mm)
        return out

    together = read(heave, heave)  # attached in soft bone: the rim goes down with the flap
    free = read(heave, np.zeros(3))  # free on the dura: the rim stays
    # Measured: 0.025 against the rim (0.5-1.0 mm past the path, where the bone has bent
    # 0.84-0.5 of the edge's heave), 0.046 against all of the outer area; free: 0.063 and 0.063.
    assert together["rim"] < 0.5 * heave[0]
    assert together["all"] > together["rim"] + 0.01  # the far bone moves less: seems to deflect
    assert free["rim"] > 0.8 * heave[0] and free["all"] > 0.8 * heave[0]
