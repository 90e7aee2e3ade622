"""The Deflection Detector on stereo pairs rendered from known geometry (sim_devices.rendering).

Scene: a curved, tilted shell with the circular groove of the path (r = 4 mm) around the task
origin; the initial pair is the intact shell before drilling, as in the paper. Noise is on.
"""

from __future__ import annotations

import numpy as np
import pytest
from ards.config import ConfigError
from ards.vision import (
    STATE_DETACHABLE,
    STATE_INVALID,
    STATE_NON_DETACHABLE,
    DeflectionDetector,
    DetectorConfig,
    StereoCalibration,
)

from sim_devices.rendering.drill import DrillBit
from sim_devices.rendering.groove_scene import GrooveScene
from sim_devices.rendering.mscs_rig import simulated_calibration
from sim_devices.rendering.stereo import StereoRenderer
from sim_devices.rendering.task_grid import TaskGrid

NOISE = 2.0


class Rig:
    def __init__(self, tmp) -> None:
        self.calib = simulated_calibration()
        self.path = self.calib.write_yaml(tmp / "mscs.yaml")
        self.grid = TaskGrid.covering(self.calib)
        self.scene = GrooveScene()
        self.renderer = StereoRenderer(self.calib, self.grid, self.scene.shell(self.grid), seed=11)
        self.intact = self.scene.colour(self.grid, seed=4, drilled=False)
        self.drilled = self.scene.colour(self.grid, seed=4)
        self.vcalib = StereoCalibration.load(self.path)
        self.initial = self.renderer.render(self.intact, noise_sigma=NOISE)

    def surface_z(self, x: float, y: float, height: np.ndarray) -> float:
        g = self.grid
        return float(height[round((y - g.y0_mm) / g.res_mm), round((x - g.x0_mm) / g.res_mm)])

    def frame(self, drill_at: tuple[float, float] | None = None, gain: float = 1.0, **kw):
        h = self.scene.height(self.grid, **kw)
        drill = None
        if drill_at is not None:
            drill = DrillBit((*drill_at, self.surface_z(*drill_at, h)))
        return self.renderer.render(self.drilled, h, drill=drill, gain=gain, noise_sigma=NOISE)

    def detector(self, config: DetectorConfig | None = None) -> DeflectionDetector:
        det = DeflectionDetector(self.vcalib, config)
        det.set_baseline(*self.initial)
        return det


@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> Rig:
    return Rig(tmp_path_factory.mktemp("rig"))


@pytest.fixture(scope="module")
def detector(rig) -> DeflectionDetector:
    return rig.detector()


@pytest.mark.parametrize(
    ("deflection_mm", "state"),
    [
        (0.05, STATE_NON_DETACHABLE),
        (0.08, STATE_NON_DETACHABLE),
        (0.15, STATE_DETACHABLE),
        (0.30, STATE_DETACHABLE),
    ],
)
def test_classifier_on_flap_deflections(rig, detector, deflection_mm, state):
    r = detector.process(*rig.frame(deflection_mm=deflection_mm))
    assert r.state == state, r
    # Pressing the flap down moves it away from the camera: positive residual, dD ~ deflection.
    assert r.d_mean_mm == pytest.approx(deflection_mm, abs=0.02)
    assert abs(r.outer_mean_mm) < 0.01
    assert r.threshold_mm == 0.12
    assert r.inner_px > 20_000 and r.outer_px > 50_000
    assert 0.9 < r.valid_fraction <= 1.0
    assert r.processing_ms > 0


def test_no_deflection_after_drilling_is_non_detachable(rig, detector):
    r = detector.process(*rig.frame())
    assert r.state == STATE_NON_DETACHABLE
    assert abs(r.d_mean_mm) < 0.01


def test_hinged_flap_is_detachable(rig, detector):
    r = detector.process(*rig.frame(deflection_mm=0.2, hinge_deg=40.0))
    assert r.state == STATE_DETACHABLE
    assert r.d_mean_mm == pytest.approx(0.2, abs=0.03)


@pytest.mark.parametrize("shift_mm", [0.25, -0.25])
def test_uniform_shift_of_the_egg_is_not_a_deflection(rig, detector, shift_mm):
    r = detector.process(*rig.frame(shift_mm=shift_mm))
    assert r.state == STATE_NON_DETACHABLE
    assert abs(r.d_mean_mm) < 0.02
    # Both areas moved with the egg (raised egg = closer = negative depth residual).
    assert r.inner_mean_mm == pytest.approx(-shift_mm, abs=0.02)
    assert r.outer_mean_mm == pytest.approx(-shift_mm, abs=0.02)


def test_a_lighting_change_is_not_a_deflection(rig, detector):
    r = detector.process(*rig.frame(gain=1.06, deflection_mm=0.05))
    assert r.state == STATE_NON_DETACHABLE
    assert r.d_mean_mm == pytest.approx(0.05, abs=0.02)


@pytest.mark.parametrize("deflection_mm", [0.0, 0.15])
def test_drill_bit_in_view_moves_dd_by_at_most_0_01_mm(rig, detector, deflection_mm):
    without = detector.process(*rig.frame(deflection_mm=deflection_mm))
    with_bit = detector.process(
        *rig.frame(deflection_mm=deflection_mm, drill_at=(2.0, 1.0)), masks=True
    )
    assert abs(with_bit.d_mean_mm - without.d_mean_mm) <= 0.01
    assert with_bit.state == without.state
    # The bit and its shadow were taken out of the flap area, not averaged in.
    assert with_bit.inner_px < without.inner_px - 1000


def test_frame_without_texture_is_invalid(rig, detector):
    flat = np.empty_like(rig.drilled)
    flat[:] = np.array([120, 165, 210], np.uint8)  # shell colour, no texture
    h = rig.scene.height(rig.grid, deflection_mm=0.2)
    r = detector.process(*rig.renderer.render(flat, h, noise_sigma=NOISE))
    assert r.state == STATE_INVALID
    assert "too few" in r.reason
    assert r.valid_fraction < 0.2


def test_baseline_without_texture_gives_invalid_frames(rig):
    flat = np.empty_like(rig.intact)
    flat[:] = np.array([120, 165, 210], np.uint8)
    det = DeflectionDetector(rig.vcalib)
    det.set_baseline(*rig.renderer.render(flat, noise_sigma=NOISE))
    assert det.process(*rig.frame(deflection_mm=0.2)).state == STATE_INVALID


def moved_rig(tmp_path, dx_mm: float) -> StereoCalibration:
    """The same cameras registered to a task frame ``dx_mm`` away: the path is elsewhere."""
    moved = simulated_calibration()
    moved.T_task_cam[0, 3] += dx_mm
    return StereoCalibration.load(moved.write_yaml(tmp_path / f"moved{dx_mm}.yaml"))


def test_flap_out_of_view_is_invalid(rig, tmp_path):
    # The rig looks 40 mm away from the drilling site: the path projects outside the image.
    det = DeflectionDetector(moved_rig(tmp_path, 40.0))
    det.set_baseline(*rig.initial)
    r = det.process(*rig.frame(deflection_mm=0.2))
    assert r.state == STATE_INVALID
    assert "out of the camera's view" in r.reason
    # 20 mm: the path circle is cut by the image border, too little of the flap is in view (and
    # the right image holds none of the crop's disparity range: the tracking ROI is empty).
    det = DeflectionDetector(moved_rig(tmp_path, 20.0))
    det.set_baseline(*rig.initial)
    r = det.process(*rig.frame(deflection_mm=0.2))
    assert r.state == STATE_INVALID
    assert "too few valid flap pixels" in r.reason


def test_masks_on_request(rig, detector):
    plain = detector.process(*rig.frame(deflection_mm=0.15))
    assert plain.residual is None and plain.inner_mask is None
    r = detector.process(*rig.frame(deflection_mm=0.15), masks=True)
    x, y, w, h = r.crop
    assert r.residual.shape == (h, w) and r.residual.dtype == np.float32
    assert r.inner_mask.shape == (h, w) and r.outer_mask.dtype == np.uint8
    assert r.labels.dtype == np.int32
    inner, outer = r.inner_mask > 0, r.outer_mask > 0
    assert not (inner & outer).any()
    assert int(inner.sum()) == r.inner_px and int(outer.sum()) == r.outer_px
    # The flap is inside the path circle, the outer area outside it.
    cx, cy = detector.path_centre_px
    yy, xx = np.mgrid[y : y + h, x : x + w]
    rr = np.hypot(xx - cx, yy - cy)
    rad = detector.path_radius_px
    assert rr[inner].max() < rad and rr[outer].min() > rad
    assert np.nanmean(r.residual[inner]) == pytest.approx(r.inner_mean_mm, abs=1e-3)
    d = r.to_dict()
    assert d["state_name"] == "detachable" and "residual" not in d


def test_process_before_baseline_and_wrong_images(rig):
    det = DeflectionDetector(rig.vcalib)
    with pytest.raises(RuntimeError, match="baseline"):
        det.process(*rig.initial)
    with pytest.raises(ValueError, match="calibration is for 960x540"):
        det.set_baseline(rig.initial[0][:500], rig.initial[1])
    with pytest.raises(TypeError, match="uint8"):
        det.set_baseline(rig.initial[0].astype(np.float32), rig.initial[1])
    with pytest.raises(ValueError, match="HxWx3"):
        det.set_baseline(rig.initial[0][..., 0], rig.initial[1])


def test_bad_config_is_refused_naming_the_field(rig):
    cfg = DetectorConfig()
    cfg.stereo.sgbm.num_disparities = 40
    with pytest.raises(ConfigError, match="num_disparities = 40"):
        DeflectionDetector(rig.vcalib, cfg)


def test_threads_may_share_a_detector(rig, detector):
    """process() only reads the detector and releases the GIL: concurrent calls give the same
    results as sequential ones."""
    import threading

    frames = [rig.frame(deflection_mm=d) for d in (0.05, 0.2)]
    sequential = [detector.process(*f).d_mean_mm for f in frames]
    out: dict[int, float] = {}

    def work(i: int) -> None:
        out[i] = detector.process(*frames[i]).d_mean_mm

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert [out[0], out[1]] == sequential


def _python_runs_during(call, attempts: int = 10) -> list[bool]:
    """For each of ``attempts`` calls of ``call``: did another Python thread run inside it?

    A helper thread records time.perf_counter() while it holds the GIL, sleeping briefly between
    stamps (which releases the GIL, so the caller gets it back as soon as it wants it). The switch
    interval is raised for the duration, so the interpreter never takes the GIL from the caller:
    the helper can only stamp strictly between the caller's stamps before and after ``call`` if
    ``call`` released the GIL. No timing is asserted, only the order of events.
    """
    import sys
    import threading
    import time

    stamps: list[float] = []
    stop = threading.Event()

    def stamp() -> None:
        while not stop.is_set():
            stamps.append(time.perf_counter())
            time.sleep(1e-4)

    interval = sys.getswitchinterval()
    helper = threading.Thread(target=stamp, daemon=True)
    windows: list[tuple[float, float]] = []
    sys.setswitchinterval(30.0)
    try:
        helper.start()
        for _ in range(attempts):
            time.sleep(2e-3)  # let the helper run between attempts
            t0 = time.perf_counter()
            call()
            t1 = time.perf_counter()
            windows.append((t0, t1))
    finally:
        stop.set()
        helper.join()
        sys.setswitchinterval(interval)
    return [any(t0 < s < t1 for s in stamps) for t0, t1 in windows]


def test_process_and_shell_mask_release_the_gil(rig, detector):
    """A Python thread runs during a single process() (or shell_mask()) call; it never runs
    during a pure-Python busy wait of the same length, which holds the GIL (the control)."""
    import time

    frame = rig.frame(deflection_mm=0.15)
    detector.process(*frame)  # warm up
    assert any(_python_runs_during(lambda: detector.process(*frame)))

    big = np.ascontiguousarray(np.tile(frame[0], (3, 3, 1)))  # a long call: 1620 x 2880
    assert any(_python_runs_during(lambda: detector.shell_mask(big)))

    t = time.perf_counter()
    detector.process(*frame)
    length = min(time.perf_counter() - t, 0.5)

    def busy() -> None:
        end = time.perf_counter() + length
        while time.perf_counter() < end:
            pass

    assert not any(_python_runs_during(busy, attempts=3))
