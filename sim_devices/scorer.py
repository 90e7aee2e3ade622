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
* **successful**: (detachable or removable) and the membrane is not damaged.
* **case** (the paper's four): 1 successful and detachable; 2 failed but detachable (over-
  drilled); 3 successful but not detachable (forcibly removed); 4 failed and not detachable.

A bridge is a run of adjacent bins that still hold bone; its width is the arc length at r = 4 mm.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from ards.drill_path import NUM_POINTS

from sim_devices.params import RING_BINS

SLIVER_MM = 0.005  # remaining bone thinner than this does not hold the flap

if TYPE_CHECKING:
    from sim_devices.world import World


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

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def remaining_mm(world: World) -> np.ndarray:
    """Bone left across the groove per bin (1024 bins, mm)."""
    return world._groove.remaining()


def completion(world: World) -> np.ndarray:
    return world._groove.completion()


def flap_deflection_mm(world: World) -> float:
    """Mean downward deflection of the flap relative to the shell outside (what dD measures)."""
    return float(world._flap_q()[0])


def flap_deflection_at(world: World, x: float, y: float) -> float:
    q = world._flap_q()
    return float(q[0] + q[1] * x + q[2] * y)


def surface_z(world: World, x: Any, y: Any) -> Any:
    """True height (mm) of the undrilled outer surface."""
    return world._geo.surface_z(x, y)


def membrane_cut_mm(world: World) -> np.ndarray:
    return world._groove.membrane_cut.copy()


def bridges(world: World) -> list[Bridge]:
    h = world._groove.remaining()
    live = holds(h)
    if not live.any():
        return []
    if live.all():
        return [Bridge(0.0, 2 * math.pi * world._groove.r, float(h.max()), float(h.mean()))]
    # Rotate so the ring starts in a gap, then split into runs.
    start = int(np.flatnonzero(~live)[0])
    order = (np.arange(RING_BINS) + start) % RING_BINS
    out: list[Bridge] = []
    run: list[int] = []
    arc = world._groove.r * 2 * math.pi / RING_BINS
    for i in [*order.tolist(), -1]:
        if i >= 0 and live[i]:
            run.append(i)
            continue
        if run:
            idx = np.asarray(run)
            ang = world._geo.bin_angles[idx]
            centre = math.degrees(math.atan2(np.sin(ang).mean(), np.cos(ang).mean())) % 360
            out.append(Bridge(centre, len(run) * arc, float(h[idx].max()), float(h[idx].mean())))
            run = []
    return out


def holds(remaining_mm: np.ndarray) -> np.ndarray:
    """Bins whose remaining bone still holds the flap."""
    return remaining_mm > SLIVER_MM


def forcibly_removable(world: World) -> bool:
    """Would tweezers free the flap? Tried on a copy of the fracture state (world unchanged)."""
    g, flap = world._groove, world._flap
    if not holds(g.remaining()).any():
        return True
    flap.refresh()  # the stiffness from the groove as it is now
    saved = (g.fractured.copy(), g.hinged.copy(), flap.q_set.copy())
    try:
        flap.q_set = np.zeros(3)
        load = world.config.flap.tweezer_force_n
        r = flap.radius - 0.3
        for k in range(8):
            a = 2 * math.pi * k / 8
            flap.load(load, r * math.cos(a), r * math.sin(a))  # held force: tweezers
            if not holds(g.remaining()).any():
                return True
        return False
    finally:
        g.fractured, g.hinged, flap.q_set = saved
        g.structure_version += 1


def score(world: World) -> TrialScore:
    g = world._groove
    cfg = world.config.flap
    tr = world._truth
    h = g.remaining()
    comp = g.completion()
    idx = (np.arange(NUM_POINTS) * RING_BINS // NUM_POINTS) % RING_BINS
    cut = g.membrane_cut
    damaged_bins = cut > cfg.membrane_tolerance_mm
    arc = g.r * 2 * math.pi / RING_BINS
    detachable = not bool(holds(h).any())
    removable = detachable or forcibly_removable(world)
    membrane_damaged = bool(damaged_bins.any()) or tr.membrane_torn or tr.crushed
    successful = removable and not membrane_damaged
    if successful:
        case = 1 if detachable else 3
    else:
        case = 2 if detachable else 4
    return TrialScore(
        scenario=world.scenario.name,
        seed=world.seed,
        time_s=world.t,
        average_completion=float(comp.mean()),
        point_completion=[float(v) for v in comp[idx]],
        remaining_max_mm=float(h.max()),
        remaining_mean_mm=float(h.mean()),
        bridges=bridges(world),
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
        off_path_cut_s=world._contact.off_path_cut_s,
        events=[f"{e.t:.2f} s {e.kind}: {e.detail}" for e in tr.events]
        + ([f"... and {tr.events_dropped} more fracture events"] if tr.events_dropped else []),
    )
