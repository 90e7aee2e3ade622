"""The drilling path's one geometry (ards.drill_path): its points, and a tip's point index."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ards import drill_path
from ards.completion.calibration import OverviewCalibration
from ards.planner import PlannerConfig
from ards.vision.config import PathConfig
from ards.workflow.config import load_config

N = drill_path.NUM_POINTS


def test_sample_points_start_at_plus_x_counter_clockwise() -> None:
    pts = drill_path.sample_points()
    assert pts.shape == (32, 2) and drill_path.RADIUS_MM == 4.0
    assert tuple(pts[0]) == pytest.approx((4.0, 0.0))
    assert tuple(pts[8]) == pytest.approx((0.0, 4.0), abs=1e-12)  # a quarter turn CCW is +y
    assert np.allclose(np.hypot(pts[:, 0], pts[:, 1]), 4.0)
    assert np.array_equal(drill_path.sample_angles(), 2 * math.pi * np.arange(N) / N)


def test_segment_and_nearest_point_differ_only_past_the_half_step() -> None:
    step = 2 * math.pi / N
    for k in (0, 5, N - 1):
        early, late = k * step + 0.2 * step, k * step + 0.8 * step
        assert drill_path.segment_index(math.cos(early), math.sin(early)) == k
        assert drill_path.segment_index(math.cos(late), math.sin(late)) == k
        assert drill_path.nearest_point_index(math.cos(early), math.sin(early)) == k
        assert drill_path.nearest_point_index(math.cos(late), math.sin(late)) == (k + 1) % N
    # Just clockwise of +x: the segment of the last point, but nearest to point 0.
    assert drill_path.segment_index(4.0, -1e-6) == N - 1
    assert drill_path.nearest_point_index(4.0, -1e-6) == 0


def test_every_default_takes_the_one_geometry() -> None:
    """The configs' defaults and the shipped workflow config all name the same path."""
    assert PlannerConfig().radius_mm == drill_path.RADIUS_MM
    assert PlannerConfig().num_points == drill_path.NUM_POINTS
    assert PathConfig().radius_mm == drill_path.RADIUS_MM
    calib = OverviewCalibration()
    assert (calib.radius_mm, calib.num_points) == (drill_path.RADIUS_MM, drill_path.NUM_POINTS)
    shipped = load_config().planner
    assert (shipped.radius_mm, shipped.num_points) == (drill_path.RADIUS_MM, drill_path.NUM_POINTS)
