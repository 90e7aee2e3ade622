"""The planner: Kruger's closed constrained spline and the multimodal velocity damper."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ards.config import ConfigError, from_mapping
from ards.drill_path import sample_angles
from ards.planner import (
    ClosedConstrainedSpline,
    DamperConfig,
    DamperMode,
    PlannerConfig,
    TrajectoryPlanner,
    descend,
    modes,
)
from hypothesis import given, settings
from hypothesis import strategies as st

TAU = 2 * math.pi
N = 32

values_32 = st.lists(
    st.floats(min_value=-1.0, max_value=1.0, allow_nan=False), min_size=N, max_size=N
)


def dense(n: int = 4000) -> np.ndarray:
    return np.linspace(0.0, TAU, n, endpoint=False)


@settings(max_examples=60, deadline=None)
@given(values_32)
def test_spline_passes_through_points(values: list[float]) -> None:
    s = ClosedConstrainedSpline(sample_angles(N), values)
    assert np.allclose(s(sample_angles(N)), values, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(values_32)
def test_spline_never_leaves_the_range_of_its_neighbours(values: list[float]) -> None:
    y = np.asarray(values)
    s = ClosedConstrainedSpline(sample_angles(N), y)
    th = dense()
    k = (th // (TAU / N)).astype(int) % N
    lo = np.minimum(y[k], y[(k + 1) % N])
    hi = np.maximum(y[k], y[(k + 1) % N])
    v = s(th)
    assert np.all(v >= lo - 1e-12) and np.all(v <= hi + 1e-12)


@settings(max_examples=60, deadline=None)
@given(values_32)
def test_spline_is_slope_continuous_and_closed(values: list[float]) -> None:
    s = ClosedConstrainedSpline(sample_angles(N), values)
    eps = 1e-9
    knots = sample_angles(N)
    left = s.derivative(knots - eps)
    right = s.derivative(knots + eps)
    assert np.allclose(left, right, atol=1e-6)
    assert np.allclose(right, s.slopes, atol=1e-6)
    # closed: the curve and its slope agree across the 2*pi seam
    assert float(s(TAU - 1e-12)) == pytest.approx(float(s(0.0)), abs=1e-9)
    assert float(s.derivative(TAU - eps)) == pytest.approx(float(s.derivative(eps)), abs=1e-6)
    # the analytic derivative matches finite differences of the curve
    th = dense(500) + 0.0123
    fd = (s(th + 1e-6) - s(th - 1e-6)) / 2e-6
    assert np.allclose(fd, s.derivative(th), atol=1e-4)


def test_spline_slopes_are_harmonic_means_and_zero_at_extrema() -> None:
    y = np.zeros(8)
    y[2], y[3], y[4] = 1.0, 3.0, 2.0
    s = ClosedConstrainedSpline(sample_angles(8), y)
    h = TAU / 8
    s1, s2 = (y[2] - y[1]) / h, (y[3] - y[2]) / h
    assert s.slopes[2] == pytest.approx(2 / (1 / s1 + 1 / s2))
    assert s.slopes[3] == 0.0  # local maximum: secants change sign
    assert s.slopes[0] == 0.0  # flat neighbours


def test_spline_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="increasing"):
        ClosedConstrainedSpline([0.0, 2.0, 1.0], [0, 0, 0])
    with pytest.raises(ValueError, match="at least 3"):
        ClosedConstrainedSpline([0.0, 1.0], [0, 0])
    with pytest.raises(ValueError, match="finite"):
        ClosedConstrainedSpline([0.0, 1.0, 2.0], [0, math.nan, 0])


def test_damper_modes_switch_with_completion_band_and_depth() -> None:
    cfg = DamperConfig()
    levels = np.array([0.1, 0.6, 0.85, 0.99, 0.1, 0.1])
    depth = np.array([0.0, 0.0, 0.0, 0.0, 0.36, 0.1])
    dist = np.array([0.45, 0.45, 0.45, 0.45, 0.09, 0.0])
    m = modes(levels, depth, dist, cfg, nominal_thickness_mm=0.35)
    assert list(m) == [
        DamperMode.FAR,
        DamperMode.NEAR,
        DamperMode.FINE,
        DamperMode.HOLD,
        DamperMode.FINE,  # deeper than a nominal shell: slow whatever the rating
        DamperMode.HOLD,  # at the floor
    ]


def test_damper_descends_fast_far_from_done_slow_near_done_and_never_below_floor() -> None:
    cfg = DamperConfig()
    z = np.zeros(3)
    floor = np.full(3, -0.45)
    levels = np.array([0.0, 0.7, 0.9])
    new, _ = descend(z, floor, np.zeros(3), levels, cfg, 0.35)
    drop = -new
    assert drop[0] == pytest.approx(cfg.far.step_mm)
    assert drop[0] > drop[1] > drop[2] > 0
    # repeated cycles approach the floor geometrically and never cross it
    for _ in range(500):
        z, _ = descend(z, floor, np.zeros(3), np.zeros(3), cfg, 0.35)
        assert np.all(z >= floor)
        dist = z - floor
    assert np.all(dist < 1e-3)


@settings(max_examples=80, deadline=None)
@given(
    st.lists(st.floats(0.0, 1.0), min_size=N, max_size=N),
    st.lists(st.floats(-0.6, 0.3), min_size=N, max_size=N),
    st.integers(1, 40),
)
def test_planned_path_never_goes_below_the_floor(
    levels: list[float], surface: list[float], cycles: int
) -> None:
    planner = TrajectoryPlanner(PlannerConfig(), surface)
    rng = np.random.default_rng(cycles)
    for _ in range(cycles):
        planner.update(np.clip(np.asarray(levels) + rng.normal(0, 0.2, N), 0, 1))
    assert np.all(planner.z >= planner.floor - 1e-12)
    path = planner.path()
    floors = np.array([planner.floor_at(x, y) for x, y in zip(path.x, path.y)])
    assert np.all(path.z >= floors - 1e-12)
    # the dense path still passes through the sample points (every 8th path point is one)
    assert np.allclose(path.z[:: planner.cfg.path_points_per_segment], planner.z)
    assert np.allclose(np.hypot(path.x, path.y), planner.cfg.radius_mm)


def test_planner_descent_per_cycle_follows_the_damper_and_counts_cycles() -> None:
    planner = TrajectoryPlanner(PlannerConfig(), np.zeros(N))
    levels = np.zeros(N)
    levels[:4] = 0.99
    z1 = planner.update(levels)
    assert planner.cycle == 1
    assert np.all(z1[:4] == 0.0)  # rated complete: held
    assert np.allclose(z1[4:], -planner.cfg.damper.far.step_mm)
    wp = planner.path().waypoints()
    assert wp.shape == (N * 8 + 1, 3) and np.allclose(wp[0], wp[-1])
    with pytest.raises(ValueError, match="32 completion levels"):
        planner.update(np.zeros(5))


def test_planner_config_checks() -> None:
    with pytest.raises(ConfigError, match=r"thickness_nominal_mm = 0\.5"):
        from_mapping(PlannerConfig, {"thickness_nominal_mm": 0.5})
    with pytest.raises(ConfigError, match="need near_level <= fine_level"):
        from_mapping(PlannerConfig, {"damper": {"near_level": 0.9}})
    assert PlannerConfig().floor_depth_mm == pytest.approx(0.45)
