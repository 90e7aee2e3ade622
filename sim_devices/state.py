"""The simulator's one seam: what a ``World`` holds, as frozen data (``World.state()``).

Cameras, the scorer and the render mirror read a world only through a ``WorldState``; none of
them reaches into ``World``'s fields. A mirror world (the one a renderer process keeps) is
handed a state with ``World.show(state)`` and reports it until it is next stepped.

* ``Pose``: what moves every physics step (time, drill tip, flap displacement, contact force),
  small enough to send 40 times a second;
* ``GrooveState``: the drilled groove (depth grid, floor, fractured and hinged ligaments,
  membrane cuts) with the two version counters the renderers key their caches on;
* ``Truth``: what happened (crack, crush, membrane tear, peak force, events), for the scorer.

The arrays are read-only copies: a reader cannot change the world through them. Readers type
the world they hold as ``WorldView`` (below), so nothing under ``sim_devices.world`` imports it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from sim_devices.params import WorldConfig
from sim_devices.physics.egg import EggGeometry
from sim_devices.physics.groove import Groove, completion_of, remaining_bone
from sim_devices.scenarios.catalog import Scenario
from sim_devices.scenarios.faults import FaultSchedule


def frozen_copy(a: np.ndarray) -> np.ndarray:
    """A read-only copy of ``a``."""
    out = np.array(a, copy=True)
    out.setflags(write=False)
    return out


def frozen_view(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (for arrays the world never changes)."""
    out = a.view()
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class WorldEvent:
    t: float
    kind: str  # crack, overload, membrane_tear, fracture
    detail: str


@dataclass(frozen=True)
class Pose:
    """What changes every physics step."""

    t: float  # the world's clock, s
    tip_mm: tuple[float, float, float]  # the burr's lowest point (the arm's tip), task frame
    flap_q: np.ndarray  # flap displacement (w0 mm, ax, ay): w(x, y) = w0 + ax x + ay y
    contact_force_n: float  # at the last physics step (no chatter, no knocks)
    clamp_shift_mm: float  # how far the whole egg sits lower on its clamp under that force
    # The bone around the window, bent by the flap's bridges (w0 mm, ax, ay) at the rim; zero
    # for a rigid surround (the egg's).
    surround_q: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class GrooveState:
    """The drilled state on the (angle bin x radial offset) grid around the path."""

    depth: np.ndarray  # (bins, radial) mm below the undrilled surface
    floor: np.ndarray  # deepest cut per bin
    fractured: np.ndarray  # per bin: ligament broken
    hinged: np.ndarray  # per bin: ligament's top cracked
    membrane_cut: np.ndarray  # deepest cut past the inner surface per bin, mm
    thickness: np.ndarray  # shell thickness per bin (constant)
    u: np.ndarray  # radial offsets of the grid's columns from the path (constant)
    r: float  # path radius, mm
    dtheta: float  # angular bin width, rad
    version: int  # bumped whenever the depth changes
    structure_version: int  # bumped when ligaments fracture or hinge

    def remaining(self) -> np.ndarray:
        """Bone left across the groove per bin (mm); 0 where cut through or fractured."""
        return remaining_bone(self.thickness, self.floor, self.fractured)

    def completion(self) -> np.ndarray:
        """Drilled fraction of the local thickness per bin, 0..1."""
        return completion_of(self.floor, self.thickness)

    @classmethod
    def of(cls, g: Groove) -> GrooveState:
        """The groove as frozen data (copies: drilling goes on changing ``g``)."""
        return cls(
            depth=frozen_copy(g.depth),
            floor=frozen_copy(g.floor),
            fractured=frozen_copy(g.fractured),
            hinged=frozen_copy(g.hinged),
            membrane_cut=frozen_copy(g.membrane_cut),
            thickness=frozen_view(g.thickness),
            u=frozen_view(g.u),
            r=g.r,
            dtheta=g.dtheta,
            version=g.version,
            structure_version=g.structure_version,
        )

    def to_groove(self, geometry: EggGeometry) -> Groove:
        """A groove of its own on ``geometry`` in this drilled state (to try things on)."""
        g = Groove(geometry)
        g.depth = np.array(self.depth, copy=True)
        g.floor = np.array(self.floor, copy=True)
        g.fractured = np.array(self.fractured, copy=True)
        g.hinged = np.array(self.hinged, copy=True)
        g.membrane_cut = np.array(self.membrane_cut, copy=True)
        g.version, g.structure_version = self.version, self.structure_version
        return g


@dataclass(frozen=True)
class GrooveRows:
    """A groove change as the depth rows (angle bins) that changed, for a mirror that holds the
    groove it was sent before (a few kB instead of ~0.5 MB)."""

    rows: np.ndarray
    depth: np.ndarray  # depth[rows]
    floor: np.ndarray
    fractured: np.ndarray
    hinged: np.ndarray
    membrane_cut: np.ndarray
    version: int
    structure_version: int

    def applied_to(self, g: GrooveState) -> GrooveState:
        depth = np.array(g.depth, copy=True)
        depth[self.rows] = self.depth
        depth.setflags(write=False)
        return GrooveState(
            depth=depth,
            floor=self.floor,
            fractured=self.fractured,
            hinged=self.hinged,
            membrane_cut=self.membrane_cut,
            thickness=g.thickness,
            u=g.u,
            r=g.r,
            dtheta=g.dtheta,
            version=self.version,
            structure_version=self.structure_version,
        )


@dataclass(frozen=True)
class Truth:
    events: tuple[WorldEvent, ...] = ()
    events_dropped: int = 0
    cracked: bool = False
    crushed: bool = False
    membrane_torn: bool = False
    max_force_n: float = 0.0
    palpation_failures: int = 0
    off_path_cut_s: float = 0.0  # time the burr cut outside the groove's grid


@dataclass(frozen=True)
class WorldState:
    pose: Pose
    groove: GrooveState
    geometry: EggGeometry  # the egg's shape (constant; the scorer's true surface)
    truth: Truth = field(default_factory=Truth)


class WorldView(Protocol):
    """A world as the seam's readers (cameras, scorer, render mirror, devices) hold it: its
    frozen state, the constants it was built from and the faults at its device boundary.
    ``sim_devices.world.World`` is one; typing against this keeps them below the world."""

    t: float
    seed: int
    config: WorldConfig
    scenario: Scenario
    faults: FaultSchedule

    def state(self) -> WorldState: ...

    def show(self, state: WorldState) -> None: ...
