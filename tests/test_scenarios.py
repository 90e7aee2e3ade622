"""Scenarios by name, seedable, and the campaign population; ground truth via the scorer."""

from __future__ import annotations

import numpy as np
import pytest

from sim_devices.scenarios.catalog import SCENARIOS, build_scenario, population
from sim_devices.scoring import scorer
from sim_devices.world import World


def test_every_named_scenario_builds_and_is_seeded() -> None:
    for name in SCENARIOS:
        a, b, c = World(name, 5), World(name, 5), World(name, 6)
        ra, rb, rc = (scorer.remaining_mm(w) for w in (a, b, c))
        assert np.array_equal(ra, rb), name
        assert not np.array_equal(ra, rc) or name in ("detachable", "over-drilled", "stiff-free"), (
            name
        )
    with pytest.raises(ValueError, match="unknown scenario 'bogus'"):
        build_scenario("bogus")


@pytest.mark.parametrize("seed", range(6))
def test_named_states_match_their_definitions(seed: int) -> None:
    s = scorer.score(World("near-complete-attached", seed))
    assert 0.82 <= s.average_completion <= 0.88 and not s.detachable and s.bridges
    s = scorer.score(World("single-bridge", seed))
    assert len(s.bridges) == 1 and 0.8 < s.bridges[0].width_mm < 1.8 and not s.detachable
    s = scorer.score(World("detachable", seed))
    assert s.detachable and s.successful and s.case == 1
    s = scorer.score(World("over-drilled", seed))
    assert s.detachable and s.membrane_damaged and not s.successful and s.case == 2
    s = scorer.score(World("fresh", seed))
    assert s.average_completion == 0 and not s.removable and s.case == 4
    assert World("crack", seed).scenario.egg.flaw is not None


def test_tweezers_free_thin_bridges_but_not_thick_ones() -> None:
    from sim_devices.physics.egg import EggGeometry

    def ring(residual_mm: float) -> World:
        sc = build_scenario("fresh", 3)
        t = EggGeometry(sc.egg, path_radius_mm=4.0).thickness_mm
        sc.completion = (t - residual_mm) / t
        return World(sc, 3)

    thin, thick = ring(0.02), ring(0.15)
    assert scorer.score(thin).removable and scorer.score(thin).case == 3
    assert not scorer.score(thick).removable
    # The check does not change the world.
    assert (scorer.remaining_mm(thin) > 0).all()


def test_population_is_reproducible_with_flaws_at_the_stated_rate() -> None:
    eggs = population(2024, 300)
    again = population(2024, 300)
    assert [e.egg for e in eggs] == [e.egg for e in again]
    assert len({e.seed for e in eggs}) == 300
    flawed = sum(e.egg.flaw is not None for e in eggs)
    assert 10 <= flawed <= 42  # 8 % of 300 = 24, binomial 3-sigma band
    thick = [e.egg.thickness_mean_mm for e in eggs]
    assert min(thick) >= 0.32 and max(thick) <= 0.38 and np.std(thick) > 0.01
