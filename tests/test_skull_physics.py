"""The mouse skull's physics (sim_devices/profiles/mouse-skull.toml): the scenarios' outcomes
under a scripted press at the skull workflow profile's press point (1.0 mm from the centre),
with the scorer's ground truth. Where the paper's fixed rule (|dD| > 0.12 mm before 0.40 N means
detachable) misjudges a skull, a test says so: the model makes those cases visible."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_devices import profiles
from sim_devices.physics.egg import EggParams
from sim_devices.scoring import scorer
from sim_devices.scripted import press
from sim_devices.world import World

SKULL = profiles.load("mouse-skull")
RULE_MM, LIMIT_N = 0.12, 0.40  # the paper's
PRESS_MM = 1.0  # from the centre: the skull profile's r - inset


def _press(world: World, angle: float):
    return press(world, PRESS_MM * math.cos(angle), PRESS_MM * math.sin(angle))


def test_the_skull_world_is_the_profiles() -> None:
    w = World("fresh", 0, config=SKULL)
    st = w.state()
    assert st.geometry.path_radius_mm == st.groove.r == 2.0
    t = st.groove.thickness
    assert t.min() >= 0.15 and t.max() <= 0.50 and 0.22 < t.mean() < 0.38
    # More curved than any egg: the surface 2 mm out lies 0.15-0.4 mm below the centre.
    r = 2.0
    a = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    drop = st.geometry.surface_z(0.0, 0.0) - st.geometry.surface_z(r * np.cos(a), r * np.sin(a))
    tilt = math.hypot(st.geometry.params.slope_x, st.geometry.params.slope_y)
    assert (drop + r * tilt).min() > 0.1


def test_a_suture_thickens_the_bone_where_it_crosses_the_path() -> None:
    seeds = [s for s in range(40) if EggParams.draw(s, SKULL.eggs, flaw=False).suture is not None]
    assert 8 <= len(seeds) <= 32  # half the skulls, binomial band
    for s in seeds[:4]:
        sc = World("fresh", s, config=SKULL).scenario
        su = sc.egg.suture
        geo = World(sc, s, config=SKULL).state().geometry
        th = geo.thickness_mm
        # Where the path is within 0.1 mm of the line vs far from it.
        dist = np.abs(2.0 * np.cos(geo.bin_angles - su.angle_rad) - su.offset_mm)
        assert th[dist < 0.05].mean() > th[dist > 1.0].mean(), s
    # Eggs have none, and the egg's draws are unchanged by the skull's fields.
    assert all(EggParams.draw(s).suture is None for s in range(20))
    assert all(EggParams.draw(s).surround_n_mm == 0.0 for s in range(20))


@pytest.mark.parametrize("seed", [0, 2])
def test_a_free_flap_on_soft_dura_deflects_past_the_rule(seed: int) -> None:
    w = World("detachable", seed, config=SKULL)
    tr = _press(w, 0.4)
    s = scorer.score(w)
    assert s.detachable and s.successful and s.specimen == "mouse-skull"
    assert s.dura_damaged is False and s.brain_compressed is False
    assert tr.force_at_deflection(RULE_MM) < LIMIT_N  # the rule says detachable: right


def test_a_free_flap_on_stiff_dura_stays_under_the_rule() -> None:
    """The fixed rule misjudges: free, but under 0.12 mm at 0.40 N (dura 4 N/mm)."""
    for seed in range(2):
        w = World("stiff-free", seed, config=SKULL)
        tr = _press(w, 0.4)
        assert scorer.score(w).detachable
        assert tr.deflection_at_force(LIMIT_N) < RULE_MM
        assert tr.deflection_at_force(LIMIT_N) > 0.08  # but it moves: stiffness tells


@pytest.mark.parametrize("seed", range(3))
def test_an_attached_flap_deflects_measurably_but_under_the_rule(seed: int) -> None:
    w = World("near-complete-attached", seed, config=SKULL)
    tr = _press(w, 0.4)
    s = scorer.score(w)
    assert not s.detachable and s.bridges
    d = tr.deflection_at_force(LIMIT_N)
    assert 0.02 < d < RULE_MM  # the egg's: < 1 um
    assert w.state().truth.palpation_failures == 0  # a 0.4 N press breaks no bridge


def test_an_attached_flap_on_soft_ground_deflects_past_the_rule() -> None:
    """The fixed rule misjudges: attached, yet past 0.12 mm before 0.40 N."""
    for seed in range(2):
        w = World("deflecting-attached", seed, config=SKULL)
        tr = _press(w, 0.4)
        s = scorer.score(w)
        assert not s.detachable and s.bridges
        assert tr.force_at_deflection(RULE_MM) < LIMIT_N


@pytest.mark.parametrize("seed", range(2))
def test_a_single_bridge_hinges_when_pressed_opposite(seed: int) -> None:
    w = World("single-bridge", seed, config=SKULL)
    b = w.scenario.bridge_angle_rad
    tr = _press(w, b + math.pi)
    a = 2.0 - 0.25
    near = scorer.flap_deflection_at(w, a * math.cos(b), a * math.sin(b))
    far = scorer.flap_deflection_at(w, -a * math.cos(b), -a * math.sin(b))
    assert far > 3 * abs(near)
    assert tr.deflection_at_force(LIMIT_N) < RULE_MM  # the mean: the rule says attached, right
    assert not scorer.score(w).detachable


def test_damage_on_the_skull_is_the_dura_or_the_brain() -> None:
    s = scorer.score(World("over-drilled", 0, config=SKULL))
    assert s.dura_damaged and not s.brain_compressed and not s.successful
    w = World("detachable", 0, config=SKULL)
    press(
        w, 0.0, 0.0, force_limit_n=1.5, max_travel_mm=1.0
    )  # far past any press the workflow makes
    s = scorer.score(w)
    assert s.brain_compressed and not s.dura_damaged and not s.successful
    # An egg reports neither (its membrane, as before).
    s = scorer.score(World("over-drilled", 0))
    assert s.membrane_damaged and s.dura_damaged is None and s.brain_compressed is None
