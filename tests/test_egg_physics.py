"""Egg physics: flap mechanics from remaining bone, drilling removal, membrane damage, cracks."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sim_devices.physics.egg import EggGeometry, EggParams
from sim_devices.scenarios.catalog import build_scenario
from sim_devices.scoring import scorer
from sim_devices.scripted import drill_pass, path_below_surface, press
from sim_devices.world import World

PALPATION_POINTS = [(3.3 * math.cos(a), 3.3 * math.sin(a)) for a in (0.4, 2.0, 3.6, 5.2)]


def _path_for_depth(world: World, depth_of_thickness, n: int = 64) -> np.ndarray:
    """A circle whose z is the true surface minus ``depth_of_thickness(t)`` at each point."""
    return path_below_surface(world, depth_of_thickness, n)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_detachable_flap_deflects_past_threshold_before_force_limit(seed: int) -> None:
    for x, y in PALPATION_POINTS[:2]:
        world = World("detachable", seed)
        trace = press(world, x, y)
        f_at = trace.force_at_deflection(0.12)
        assert f_at < 0.40, f"seed {seed} at ({x:.1f}, {y:.1f}): 0.12 mm needed {f_at:.3f} N"
        assert max(trace.flap_mm) > 0.12


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_near_complete_attached_reaches_force_limit_with_little_deflection(seed: int) -> None:
    for x, y in PALPATION_POINTS:
        world = World("near-complete-attached", seed)
        trace = press(world, x, y)
        assert max(trace.force_n) >= 0.40
        assert trace.deflection_at_force(0.40) < 0.05
        assert not scorer.score(world).detachable  # the bridges held


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_single_bridge_hinges_about_the_bridge(seed: int) -> None:
    a = World("single-bridge", seed).scenario.bridge_angle_rad
    near = press(World("single-bridge", seed), 3.3 * math.cos(a), 3.3 * math.sin(a))
    far = press(World("single-bridge", seed), -3.3 * math.cos(a), -3.3 * math.sin(a))
    assert near.deflection_at_force(0.40) < 0.06, "pressing at the bridge: stiff"
    assert far.force_at_deflection(0.12) < 0.40, "pressing opposite the bridge: it hinges"
    # The hinge: the far edge goes down much further than the edge at the bridge.
    w = World("single-bridge", seed)
    trace = press(w, -3.3 * math.cos(a), -3.3 * math.sin(a), force_limit_n=0.2)
    assert max(trace.force_n) >= 0.2
    r = 3.5
    far_edge = scorer.flap_deflection_at(w, -r * math.cos(a), -r * math.sin(a))
    near_edge = scorer.flap_deflection_at(w, r * math.cos(a), r * math.sin(a))
    assert far_edge > 3 * abs(near_edge)


def test_fresh_egg_is_stiff_everywhere() -> None:
    world = World("fresh", 5)
    trace = press(world, 2.0, -1.0)
    assert trace.deflection_at_force(0.40) < 0.001


def test_drilling_past_the_membrane_tolerance_damages_it() -> None:
    world = World("detachable", 4)  # cut through already: the burr meets the membrane at once
    path = _path_for_depth(world, lambda t: t + 0.12)
    drill_pass(world, path, feed_mm_s=1.5)
    s = scorer.score(world)
    assert s.membrane_damaged and s.membrane_max_cut_mm > 0.05
    assert s.case == 2  # detachable but failed: over-drilled

    safe = World("detachable", 4)
    drill_pass(safe, _path_for_depth(safe, lambda t: t + 0.02), feed_mm_s=1.5)
    assert not scorer.score(safe).membrane_damaged


def _thin_residual_world(seed: int, residual_mm: float) -> World:
    """An egg drilled down to ``residual_mm`` of bone all round (before Repeat Drilling)."""
    sc = build_scenario("fresh", seed)
    thick = EggGeometry(sc.egg, path_radius_mm=4.0).thickness_mm
    sc.completion = (thick - residual_mm) / thick
    return World(sc, seed)


@pytest.mark.slow
def test_shell_flex_leaves_residual_bone_that_repeat_passes_remove() -> None:
    world = _thin_residual_world(7, 0.10)
    # A fixed trajectory 0.015 mm short of the inner surface, repeated as Repeat Drilling does:
    # the floor approaches it pass by pass, and bone within h_bt of it crumbles through.
    path = _path_for_depth(world, lambda t: t - 0.015)

    def bone_left() -> float:  # geometric residual across the groove, ignoring fractures
        g = world.state().groove
        return float(np.maximum(g.thickness - g.floor, 0.0).sum())

    geometric = [bone_left()]
    holding = [float(scorer.remaining_mm(world).sum())]
    for _ in range(4):
        drill_pass(world, path, feed_mm_s=1.0)
        geometric.append(bone_left())
        holding.append(float(scorer.remaining_mm(world).sum()))
    # The first pass leaves bone (the floor bent away under the thrust) ...
    assert holding[1] > 0.2 * holding[0]
    # ... every later pass on the same trajectory removes more ...
    assert all(b < a for a, b in itertools.pairwise(geometric))
    # ... and the flap ends up free (cut through, or the last thin ligaments snapped).
    assert holding[-1] < 0.1 * holding[0]
    assert not scorer.score(world).membrane_damaged


@pytest.mark.slow
def test_single_pass_cuts_less_than_commanded_and_slower_feed_cuts_more() -> None:
    cut = {}
    for feed in (0.5, 2.0):
        world = World("fresh", 8)
        drill_pass(world, _path_for_depth(world, lambda t: np.full_like(t, 0.05)), feed_mm_s=feed)
        cut[feed] = float(np.median(world.state().groove.floor))
    assert 0.0 < cut[2.0] < cut[0.5] < 0.05


@pytest.mark.slow
def test_drilling_thrust_reaches_the_force_sensor() -> None:
    world = World("fresh", 9)
    assert world.force_input_n() == 0.0
    stats = drill_pass(world, _path_for_depth(world, lambda t: np.full_like(t, 0.04)))
    assert stats["mean_force_n"] > 0.05
    world.step(1.0)  # retracted: no contact
    assert world.force_input_n() == 0.0


@pytest.mark.slow
def test_crack_moves_the_flap_while_drilling() -> None:
    world = World("crack", 3)
    before = scorer.flap_deflection_mm(world)
    path = _path_for_depth(world, lambda t: 0.75 * t)
    drill_pass(world, path, feed_mm_s=1.0)
    s = scorer.score(world)
    assert s.cracked and any("crack" in e for e in s.events)
    assert scorer.flap_deflection_mm(world) - before > 0.09  # the set alone is 0.10-0.25 mm


def test_eggs_differ_and_stay_in_the_stated_band() -> None:
    t_means = []
    for seed in range(12):
        geo = EggGeometry(EggParams.draw(seed), path_radius_mm=4.0)
        t = geo.thickness_mm
        assert t.min() >= 0.30 and t.max() <= 0.40
        assert np.max(np.abs(np.diff(t))) < 0.002  # smooth around the path
        t_means.append(t.mean())
        a = geo.bin_angles
        z = geo.surface_z(4 * np.cos(a), 4 * np.sin(a))
        assert 0.05 < float(np.ptp(z)) < 0.8  # tilted and curved: the path is not level
        assert float(np.mean(z)) < float(geo.surface_z(0.0, 0.0))  # convex
    assert np.std(t_means) > 0.01


def test_same_seed_same_world_different_seed_different_world() -> None:
    def run(seed: int) -> float:
        w = World("near-complete-attached", seed)
        return float(press(w, 3.0, 1.0).force_n[-1] + scorer.remaining_mm(w).sum())

    assert run(11) == run(11)
    assert run(11) != run(12)
