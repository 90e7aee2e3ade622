"""Scenarios by name, each seedable: an egg plus the state drilling has left it in.

* ``fresh``: an undrilled egg, no flaw;
* ``near-complete-attached``: ~85 % average completion, uneven: cut through over 0-40 % of the
  path, thin residual bone elsewhere, and 3-5 bridges of 0.10-0.20 mm bone about 1 mm wide;
* ``single-bridge``: cut through except one bridge (0.18-0.25 mm bone, 0.9-1.3 mm wide);
* ``detachable``: cut through everywhere, 0-0.03 mm into the membrane (within its tolerance);
* ``over-drilled``: cut through, 0.08-0.20 mm into the membrane over 60-180 deg (damaged);
* ``crack``: ~65 % drilled, with a latent flaw that opens under the next cutting thrust above
  0.05-0.15 N;
* ``deflecting-attached``: ``near-complete-attached`` on the population's softest specimen
  (the lowest membrane heave and surround stiffness of its ranges): on a skull the attached flap
  deflects past the paper's 0.12 mm before 0.40 N (the fixed rule, measured against distant
  bone, calls it detachable), the bone around it bending with it (measured against its rim it
  hardly moves); on an egg (a rigid surround) it stays stiff;
* ``stiff-free``: ``detachable`` on the population's stiffest membrane (the dura at the top of
  its range): on a skull the free flap stays under 0.12 mm up to 0.40 N (the fixed rule calls
  it attached);
* ``population``: an undrilled egg with a flaw at the stated rate (``flaw_probability``, 8 %).

"Completion" of a bin is its groove depth over its local shell thickness. The pre-drilled
grooves are ball-shaped (the burr's profile) around the path. ``population(seed, n)`` gives the
eggs of a campaign.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from sim_devices.params import RING_BINS, EggPopulation, WorldConfig
from sim_devices.physics.egg import EggGeometry, EggParams, Flaw
from sim_devices.physics.groove import Groove
from sim_devices.scenarios.faults import FaultSpec

ANGLES = (np.arange(RING_BINS) + 0.5) * (2 * math.pi / RING_BINS)


@dataclass
class Scenario:
    name: str
    seed: int
    egg: EggParams
    # Completion per bin (depth / thickness); values >= 1 are cut through, and ``past_mm`` says
    # how far past the inner surface the cut went there. None: a fresh egg.
    completion: np.ndarray | None = None
    past_mm: np.ndarray | None = None
    faults: list[FaultSpec] = field(default_factory=list)
    description: str = ""
    bridge_angle_rad: float | None = None  # single-bridge: where the bridge is (tests aim by it)

    def apply_groove(self, groove: Groove, burr_radius_mm: float) -> None:
        if self.completion is None:
            return
        t = groove.thickness
        depth = np.where(
            self.completion >= 1.0,
            t + (self.past_mm if self.past_mm is not None else 0.0),
            self.completion * t,
        )
        groove.set_centreline_depth(depth, burr_radius_mm)


def _smooth(rng: np.random.Generator, orders: int = 6) -> np.ndarray:
    out = np.zeros(RING_BINS)
    for k in range(1, orders + 1):
        out += rng.normal(0, 1.0 / k) * np.cos(k * ANGLES + rng.uniform(0, 2 * math.pi))
    return out / (np.abs(out).max() + 1e-9)


def _arc_window(centre: float, width_rad: float, edge_rad: float) -> np.ndarray:
    """1 inside an arc of ``width_rad`` about ``centre``, smooth edges, 0 outside."""
    d = np.abs((ANGLES - centre + math.pi) % (2 * math.pi) - math.pi)
    return 0.5 * (1 - np.tanh((d - width_rad / 2) / max(edge_rad, 1e-6)))


def _egg(seed: int, pop: EggPopulation, flaw: bool | None = False) -> EggParams:
    return EggParams.draw(seed, pop, flaw=flaw)


def fresh(seed: int, config: WorldConfig) -> Scenario:
    pop = config.eggs
    return Scenario("fresh", seed, _egg(seed, pop), description="an undrilled egg")


def near_complete_attached(seed: int, config: WorldConfig) -> Scenario:
    return _near_complete(seed, config, _egg(seed, config.eggs), "near-complete-attached")


def _near_complete(seed: int, config: WorldConfig, egg: EggParams, name: str) -> Scenario:
    pop = config.eggs
    rng = np.random.default_rng([seed, 0x5C1])
    r = config.specimen.path_radius_mm
    thick = EggGeometry(egg, pop, path_radius_mm=r).thickness_mm
    base = 1.0 + 0.15 * _smooth(rng)
    n_bridges = int(rng.integers(3, 6))
    centres = rng.uniform(0, 2 * math.pi) + np.arange(n_bridges) * 2 * math.pi / n_bridges
    centres += rng.normal(0, 0.25, n_bridges)
    dips = np.zeros(RING_BINS)
    for c in centres:
        h_bridge = rng.uniform(0.10, 0.20)  # bone left at the bridge's thinnest, mm
        width = rng.uniform(0.8, 1.4) / r
        dips = np.maximum(dips, _arc_window(c, width, 0.15 / r) * h_bridge)
    comp = base - dips / thick
    # Shift the background so the average completion is 85 % (+- the seed's scatter).
    target = 0.85 + rng.uniform(-0.02, 0.02)
    for _ in range(40):
        mean = float(np.minimum(comp, 1.0).mean())
        comp += (target - mean) * 0.8
    # Bridges keep their bone (the shift must not close them).
    comp = np.where(dips > 0.02, np.minimum(comp, 1.0 - dips / thick), comp)
    past = np.where(comp >= 1.0, rng.uniform(0.0, 0.02, RING_BINS), 0.0)
    return Scenario(
        name,
        seed,
        egg,
        np.clip(comp, 0.0, None),
        past,
        description=f"~85 % average completion, {n_bridges} bridges",
    )


def single_bridge(seed: int, config: WorldConfig) -> Scenario:
    pop = config.eggs
    egg = _egg(seed, pop)
    rng = np.random.default_rng([seed, 0x5B1])
    r = config.specimen.path_radius_mm
    thick = EggGeometry(egg, pop, path_radius_mm=r).thickness_mm
    centre = rng.uniform(0, 2 * math.pi)
    h_bridge = rng.uniform(0.18, 0.25)
    width = rng.uniform(0.9, 1.3) / r
    win = _arc_window(centre, width, 0.1 / r)
    comp = np.where(win > 0.02, 1.0 - win * h_bridge / thick, 1.0)
    past = np.where(comp >= 1.0, rng.uniform(0.0, 0.02, RING_BINS), 0.0)
    return Scenario(
        "single-bridge",
        seed,
        egg,
        comp,
        past,
        description=f"cut through except one bridge at {math.degrees(centre):.0f} deg",
        bridge_angle_rad=float(centre),
    )


def detachable(seed: int, config: WorldConfig) -> Scenario:
    return _detachable(seed, _egg(seed, config.eggs), "detachable")


def _detachable(seed: int, egg: EggParams, name: str) -> Scenario:
    rng = np.random.default_rng([seed, 0x5D1])
    comp = np.ones(RING_BINS)
    past = np.clip(0.015 + 0.015 * _smooth(rng), 0.0, 0.03)
    return Scenario(name, seed, egg, comp, past, description="cut through, flap free")


def deflecting_attached(seed: int, config: WorldConfig) -> Scenario:
    pop = config.eggs
    egg = replace(
        _egg(seed, pop),
        membrane_heave_n_mm=pop.membrane_heave_n_mm[0],
        surround_n_mm=pop.surround_n_mm[0],
    )
    return _near_complete(seed, config, egg, "deflecting-attached")


def stiff_free(seed: int, config: WorldConfig) -> Scenario:
    pop = config.eggs
    egg = replace(_egg(seed, pop), membrane_heave_n_mm=pop.membrane_heave_n_mm[1])
    return _detachable(seed, egg, "stiff-free")


def over_drilled(seed: int, config: WorldConfig) -> Scenario:
    pop = config.eggs
    egg = _egg(seed, pop)
    rng = np.random.default_rng([seed, 0x5E1])
    comp = np.ones(RING_BINS)
    arc = math.radians(rng.uniform(60, 180))
    win = _arc_window(rng.uniform(0, 2 * math.pi), arc, 0.2)
    past = 0.01 + win * rng.uniform(0.08, 0.20)
    return Scenario(
        "over-drilled", seed, egg, comp, past, description="cut through, membrane cut over an arc"
    )


def crack(seed: int, config: WorldConfig) -> Scenario:
    pop = config.eggs
    egg = _egg(seed, pop, flaw=True)
    rng = np.random.default_rng([seed, 0x5F1])
    assert egg.flaw is not None
    egg = replace(
        egg,
        flaw=Flaw(
            angle_rad=egg.flaw.angle_rad,
            force_n=float(rng.uniform(0.05, 0.15)),
            completion=float(rng.uniform(0.5, 0.6)),
            drop_mm=egg.flaw.drop_mm,
            arc_rad=egg.flaw.arc_rad,
        ),
    )
    comp = 0.65 + 0.05 * _smooth(rng)
    return Scenario(
        "crack", seed, egg, comp, np.zeros(RING_BINS), description="~65 % drilled, latent flaw"
    )


def population_egg(seed: int, config: WorldConfig) -> Scenario:
    pop = config.eggs
    return Scenario("population", seed, _egg(seed, pop, flaw=None), description="campaign egg")


SCENARIOS: dict[str, Callable[[int, WorldConfig], Scenario]] = {
    "fresh": fresh,
    "near-complete-attached": near_complete_attached,
    "single-bridge": single_bridge,
    "detachable": detachable,
    "over-drilled": over_drilled,
    "crack": crack,
    "deflecting-attached": deflecting_attached,
    "stiff-free": stiff_free,
    "population": population_egg,
}


def build_scenario(name: str, seed: int = 0, config: WorldConfig | None = None) -> Scenario:
    """The scenario ``name`` on a specimen of ``config``'s profile (default: an egg)."""
    try:
        make = SCENARIOS[name]
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}") from None
    return make(seed, config or WorldConfig())


def population(seed: int, n: int, pop: EggPopulation | None = None) -> list[Scenario]:
    """The eggs of a campaign: n fresh eggs drawn from ``seed`` (flaws at the stated rate)."""
    rng = np.random.default_rng([seed, 0x909])
    seeds = rng.integers(0, 2**31 - 1, size=n)
    cfg = WorldConfig(eggs=pop or EggPopulation())
    return [population_egg(int(s), cfg) for s in seeds]
