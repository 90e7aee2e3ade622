"""The workflow's small parts: strategic points, the surface fit, the planner's seed, the config."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from ards.config import ConfigError
from ards.planner import PlannerConfig, TrajectoryPlanner
from ards.workflow import WorkflowConfig, default_config_path, load_config
from ards.workflow.strategic import strategic_points
from ards.workflow.surface import SurfaceModel, touch_off_points, touch_upper_bound


def test_strategic_points_press_next_to_the_least_complete_point_of_each_sector() -> None:
    levels = np.full(32, 0.9)
    low = [3, 10, 17, 30]  # one per quadrant
    levels[low] = [0.5, 0.6, 0.2, 0.7]
    pts = strategic_points(
        levels, radius_mm=4.0, num_points=4, strategy="lowest_completion", inset_mm=0.8
    )
    assert [p.sample_index for p in pts] == low
    for p in pts:
        assert math.hypot(p.x_mm, p.y_mm) == pytest.approx(3.2)  # on the flap, inside the path
        assert p.angle_rad == pytest.approx(2 * math.pi * p.sample_index / 32)
    # rotating the sectors by 45 deg: 3 and 30 share a sector (3 is lower), and the sector
    # from 225 to 315 deg has no low point (its first point is taken)
    shifted = strategic_points(
        levels,
        radius_mm=4.0,
        num_points=4,
        strategy="lowest_completion",
        inset_mm=0.8,
        sector_offset_deg=45,
    )
    assert [p.sample_index for p in shifted] == [10, 17, 20, 3]


def test_strategic_points_fixed_angles() -> None:
    pts = strategic_points(
        np.zeros(32),
        radius_mm=4.0,
        num_points=2,
        strategy="fixed",
        inset_mm=1.0,
        fixed_angles_deg=[0.0, 90.0],
    )
    assert [(round(p.x_mm, 9), round(p.y_mm, 9)) for p in pts] == [(3.0, 0.0), (0.0, 3.0)]


def test_surface_fit_recovers_a_quadric_and_reports_residual() -> None:
    pts = touch_off_points(6, [4.8, 5.6], centre=False)
    assert len(pts) == 12 and all(math.hypot(x, y) > 4.5 for x, y in pts)

    def truth(x: float, y: float) -> float:
        return 0.02 + 0.03 * x - 0.01 * y - x * x / 44 - y * y / 60 + 0.001 * x * y

    xyz = [(x, y, truth(x, y)) for x, y in pts]
    s = SurfaceModel.fit(xyz)
    assert s.quadric and s.residual_rms_mm < 1e-9
    for a in np.linspace(0, 2 * math.pi, 17):
        x, y = 4 * math.cos(a), 4 * math.sin(a)
        assert s.at(x, y) == pytest.approx(truth(x, y), abs=1e-9)  # inside the rings
    plane = SurfaceModel.fit(xyz[:4])
    assert not plane.quadric and plane.residual_rms_mm > 0
    with pytest.raises(ValueError, match="at least 3"):
        SurfaceModel.fit(xyz[:2])


def test_planner_seed_follows_a_pre_drilled_groove_at_its_best_cut_level() -> None:
    cfg = PlannerConfig()
    p = TrajectoryPlanner(cfg, np.zeros(32))
    levels = np.full(32, 0.9)
    levels[5] = 0.4  # a bridge
    z = p.seed(levels)
    assert z[5] == pytest.approx(-0.9 * cfg.thickness_min_mm)  # the bridge is below the path
    assert np.allclose(z, z[0]) and p.cycle == 0
    assert np.all(p.seed(np.zeros(32)) == z)  # never raises a point
    fresh = TrajectoryPlanner(cfg, np.zeros(32))
    assert np.all(fresh.seed(np.zeros(32)) == 0.0)


def test_default_toml_is_the_built_in_defaults_with_the_paper_values() -> None:
    cfg = load_config(default_config_path())
    assert cfg == WorkflowConfig()
    assert cfg.planner.radius_mm == 4.0 and cfg.planner.num_points == 32
    assert cfg.palpation.speed_mm_s == 0.05 and cfg.palpation.force_limit_n == 0.40
    assert cfg.palpation.depth_threshold_mm == 0.12
    assert cfg.drilling.completion_gate == 0.80 and cfg.drilling.repeat_cycles == 10
    assert (cfg.palpation.num_points, cfg.palpation.min_detachable) == (4, 3)


@pytest.mark.parametrize(
    "text, message",
    [
        ("[palpation]\nmin_detachable = 5\n", "palpation.min_detachable = 5: more than"),
        ("[palpation]\nstrategy = 'random'\n", "palpation.strategy = 'random': must be one of"),
        ("[palpation]\nforce_limit_n = -1\n", "palpation.force_limit_n = -1: must be >="),
        ("[touch_off]\nring_offsets_mm = [0.8]\n", "touch_off.ring_offsets_mm"),
        ("[drilling]\nfeed = 2\n", "drilling.feed = 2: unknown setting"),
    ],
)
def test_config_errors_name_field_and_value(tmp_path: Path, text: str, message: str) -> None:
    f = tmp_path / "w.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_config(f)


def test_surface_fit_falls_back_to_a_plane_on_a_single_ring() -> None:
    ring = [(x, y, 0.1 * x - (x * x + y * y) / 40) for x, y in touch_off_points(6, [4.8], False)]
    s = SurfaceModel.fit(ring)
    assert not s.quadric  # one circle: the constant and the curvature are not separable
    assert SurfaceModel.fit(ring, plane=True).coefficients == pytest.approx(s.coefficients)
    # a plane through the ring still predicts the tilt there
    assert s.at(-4.8, 0.0) == pytest.approx(-0.48 - 23.04 / 40, abs=1e-9)


def _random_shell(rng: np.random.Generator) -> Callable[[float, float], float]:
    """A tilted elliptic paraboloid with the egg population's ranges (sim_devices.params)."""
    r_minor, r_major = rng.uniform(19.0, 24.0), rng.uniform(26.0, 34.0)
    axis, tilt, tilt_dir = rng.uniform(0, math.pi), rng.uniform(0.0, 3.0), rng.uniform(0, 6.3)
    c, s = math.cos(axis), math.sin(axis)
    qxx = c * c / r_minor + s * s / r_major
    qyy = s * s / r_minor + c * c / r_major
    qxy = c * s * (1 / r_minor - 1 / r_major)
    slope = math.tan(math.radians(tilt))
    sx, sy = slope * math.cos(tilt_dir), slope * math.sin(tilt_dir)

    def z(x: float, y: float) -> float:
        return sx * x + sy * y - 0.5 * (qxx * x * x + 2 * qxy * x * y + qyy * y * y)

    return z


@pytest.mark.parametrize("ring_points", [3, 4, 5, 6, 8])
def test_touch_bound_lies_above_every_egg_of_the_population(ring_points: int) -> None:
    """The bound that decides where a touch slows down must lie above the surface at every
    point of the layout, on tilted elliptic shells at the population's extremes (a plane through
    the outer rings' touches too did not: a touch at full speed ended at 0.25 N)."""
    rng = np.random.default_rng(ring_points)
    cfg = WorkflowConfig().touch_off
    pts = touch_off_points(ring_points, [4.0 + o for o in cfg.ring_offsets_mm], cfg.centre)
    worst, where = -math.inf, None
    for _ in range(200):
        z = _random_shell(rng)
        contacts: list[tuple[float, float, float]] = []
        for x, y in pts:
            bound = touch_upper_bound(
                contacts,
                x,
                y,
                first_ring=ring_points + int(cfg.centre),
                ring_margin_mm=cfg.prediction_margin_mm,
                outer_margin_mm=cfg.outer_margin_mm,
            )
            if z(x, y) - bound > worst:
                worst, where = z(x, y) - bound, (len(contacts), round(x, 2), round(y, 2))
            contacts.append((x, y, z(x, y)))
    assert worst < 0.0, f"the surface rose {worst:.3f} mm above the bound at touch {where}"
