"""Ground truth of a simulated trial, for trial reports and tests only (never for the workflow).

Definitions (the paper's, made concrete from the material left in the groove):

* **detachable**: no bin of the path still holds bone (every bin cut through or fractured), so
  the flap is free when drilling stops. Bone thinner than ``SLIVER_MM`` (5 um) does not count:
  a sliver that thin has no strength (drilling crumbles slivers below 25-40 um), and the flap
  model keeps hinged ligaments whatever their thickness.
* **removable**: forcible removal with tweezers succeeds: a 2.5 N load applied in turn at eight
  points 0.3 mm inside the flap's edge (the load case of prying it out) breaks every remaining
  ligament through the flap model's failure laws (a ligament of width b and bone h breaks above
  sigma_f b h^2 / (3 L)). Thin or narrow bridges go; a wide thick bridge does not.
* **membrane damaged**: the burr went more than 0.05 mm (``membrane_tolerance_mm``) past the
  shell's inner surface anywhere on the path, or the flap was pushed more than 1.0 mm into the egg
  (``membrane_tear_mm``), or the shell was crushed (contact force above 4 N).
* On a mouse skull (``specimen.name = "mouse-skull"``) the membrane is the dura and what lies
  under it the brain: **dura damaged** = the burr went more than ``membrane_tolerance_mm`` past
  the bone's inner surface; **brain compressed** = the flap's edge was pushed more than
  ``membrane_tear_mm`` into the brain. Either (or a crushed skull) counts as membrane damaged.
  On an egg both are None.
* **successful**: (detachable or removable) and the membrane is not damaged.
* **case** (the paper's four): 1 successful and detachable; 2 failed but detachable (over-
  drilled); 3 successful but not detachable (forcibly removed); 4 failed and not detachable.

A bridge is a run of adjacent bins that still hold bone; its width is the arc length on the path.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from ards.drill_path import NUM_POINTS

from sim_devices.params import RING_BINS, WorldConfig
from sim_devices.physics.egg import EggParams
from sim_devices.physics.flap import FlapModel
from sim_devices.state import WorldState, WorldView

SLIVER_MM = 0.005  # remaining bone thinner than this does not hold the flap


@dataclass
class Bridge:
    centre_deg: float
    width_mm: float
    max_bone_mm: float
    mean_bone_mm: float


@dataclass
class TrialScore:
    scenario: str
    seed: int
    time_s: float
    average_completion: float
    point_completion: list[float]
    remaining_max_mm: float
    remaining_mean_mm: float
    bridges: list[Bridge]
    detachable: bool
    removable: bool
    membrane_damaged: bool
    membrane_damage_arc_mm: float
    membrane_max_cut_mm: float
    membrane_torn: bool
    cracked: bool
    crushed: bool
    successful: bool
    case: int
    max_contact_force_n: float
    off_path_cut_s: float
    events: list[str] = field(default_factory=list)
    specimen: str = "egg"
    dura_damaged: bool | None = None  # mouse skull only (see the module)
    brain_compressed: bool | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def remaining_mm(world: WorldView) -> np.ndarray:
    """Bone left across the groove per bin (1024 bins, mm)."""
    return world.state().groove.remaining()


def completion(world: WorldView) -> np.ndarray:
    return world.state().groove.completion()


def flap_deflection_mm(world: WorldView) -> float:
    """Mean downward deflection of the flap relative to the shell outside (what dD measures)."""
    return float(world.state().pose.flap_q[0])


def flap_deflection_at(world: WorldView, x: float, y: float) -> float:
    q = world.state().pose.flap_q
    return float(q[0] + q[1] * x + q[2] * y)


def surface_z(world: WorldView, x: Any, y: Any) -> Any:
    """True height (mm) of the undrilled outer surface."""
    return world.state().geometry.surface_z(x, y)


def membrane_cut_mm(world: WorldView) -> np.ndarray:
    return np.array(world.state().groove.membrane_cut, copy=True)


def bridges(world: WorldView) -> list[Bridge]:
    return _bridges(world.state())


def _bridges(state: WorldState) -> list[Bridge]:
    g = state.groove
    h = g.remaining()
    live = holds(h)
    if not live.any():
        return []
    if live.all():
        return [Bridge(0.0, 2 * math.pi * g.r, float(h.max()), float(h.mean()))]
    # Rotate so the ring starts in a gap, then split into runs.
    start = int(np.flatnonzero(~live)[0])
    order = (np.arange(RING_BINS) + start) % RING_BINS
    out: list[Bridge] = []
    run: list[int] = []
    arc = g.r * 2 * math.pi / RING_BINS
    for i in [*order.tolist(), -1]:
        if i >= 0 and live[i]:
            run.append(i)
            continue
        if run:
            idx = np.asarray(run)
            ang = state.geometry.bin_angles[idx]
            centre = math.degrees(math.atan2(np.sin(ang).mean(), np.cos(ang).mean())) % 360
            out.append(Bridge(centre, len(run) * arc, float(h[idx].max()), float(h[idx].mean())))
            run = []
    return out


def holds(remaining_mm: np.ndarray) -> np.ndarray:
    """Bins whose remaining bone still holds the flap."""
    return remaining_mm > SLIVER_MM


def forcibly_removable(world: WorldView) -> bool:
    """Would tweezers free the flap? Tried on a flap model of its own (the world unchanged)."""
    return _forcibly_removable(world.state(), world.scenario.egg, world.config)


def _forcibly_removable(state: WorldState, egg: EggParams, config: WorldConfig) -> bool:
    if not holds(state.groove.remaining()).any():
        return True
    g = state.groove.to_groove(state.geometry)
    flap = FlapModel.of(g, config.flap, egg)
    load = config.flap.tweezer_force_n
    r = flap.radius - 0.3
    for k in range(8):
        a = 2 * math.pi * k / 8
        flap.load(load, r * math.cos(a), r * math.sin(a))  # held force: tweezers
        if not holds(g.remaining()).any():
            return True
    return False


def score(world: WorldView) -> TrialScore:
    state = world.state()
    g = state.groove
    cfg = world.config.flap
    tr = state.truth
    h = g.remaining()
    comp = g.completion()
    idx = (np.arange(NUM_POINTS) * RING_BINS // NUM_POINTS) % RING_BINS
    cut = g.membrane_cut
    damaged_bins = cut > cfg.membrane_tolerance_mm
    arc = g.r * 2 * math.pi / RING_BINS
    detachable = not bool(holds(h).any())
    removable = detachable or _forcibly_removable(state, world.scenario.egg, world.config)
    membrane_damaged = bool(damaged_bins.any()) or tr.membrane_torn or tr.crushed
    successful = removable and not membrane_damaged
    specimen = world.config.specimen.name
    skull = specimen == "mouse-skull"
    if successful:
        case = 1 if detachable else 3
    else:
        case = 2 if detachable else 4
    return TrialScore(
        scenario=world.scenario.name,
        seed=world.seed,
        time_s=state.pose.t,
        average_completion=float(comp.mean()),
        point_completion=[float(v) for v in comp[idx]],
        remaining_max_mm=float(h.max()),
        remaining_mean_mm=float(h.mean()),
        bridges=_bridges(state),
        detachable=detachable,
        removable=removable,
        membrane_damaged=membrane_damaged,
        membrane_damage_arc_mm=float(damaged_bins.sum() * arc),
        membrane_max_cut_mm=float(cut.max()),
        membrane_torn=tr.membrane_torn,
        cracked=tr.cracked,
        crushed=tr.crushed,
        successful=successful,
        case=case,
        max_contact_force_n=tr.max_force_n,
        off_path_cut_s=tr.off_path_cut_s,
        events=[f"{e.t:.2f} s {e.kind}: {e.detail}" for e in tr.events]
        + ([f"... and {tr.events_dropped} more fracture events"] if tr.events_dropped else []),
        specimen=specimen,
        dura_damaged=bool(damaged_bins.any()) if skull else None,
        brain_compressed=tr.membrane_torn if skull else None,
    )
