"""A mirror world for rendering in another process, kept on its world by snapshots.

Rendering in the world's own process would hold it up (a 50 ms stereo render; the rig's force
stream, the lockstep trial's step), so a renderer process keeps a *mirror* world built from the
same scenario, seed and config (same egg, same textures). The world side takes a ``Snapshot``
of what the cameras see (its pose, the groove when it changed, new faults) from the world's
frozen state (``World.state()``); the mirror side ``apply``s it, which shows the mirror that
state (``World.show``), and reads its ordinary camera sources. Users: the lockstep vision
process (ards.runtime.vision_pipeline) and the simulated rig's camera process
(sim_devices.rig.render_process).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from sim_devices.scenarios.faults import FaultSchedule, FaultSpec
from sim_devices.state import GrooveRows, GrooveState, Pose, WorldView


@dataclass(frozen=True)
class Snapshot:
    """What goes to a mirror: the pose always, the groove (whole or as changed rows) only when
    it changed, the fault list only when faults were added."""

    pose: Pose
    groove: GrooveState | None = None
    groove_rows: GrooveRows | None = None
    faults: tuple[FaultSpec, ...] | None = None


class Snapshots:
    """Snapshots of one world for a mirror, the groove included only when it changed since the
    last one taken (the mirror keeps the groove it was last sent).

    ``rows_only``: after the first, a changed groove goes as the depth rows (angular bins) that
    changed since the last snapshot (``GrooveRows``), a few kB instead of ~0.5 MB; the mirror
    must then apply every snapshot, in order."""

    def __init__(self, rows_only: bool = False) -> None:
        self._faults_sent = 0  # faults injected after the mirror was built go in a snapshot
        self._groove_version: tuple[int, int] | None = None
        self._rows_only = rows_only
        self._sent_depth: np.ndarray | None = None

    def take(self, world: WorldView) -> Snapshot:
        state = world.state()
        g = state.groove
        version = (g.version, g.structure_version)
        changed = version != self._groove_version
        self._groove_version = version
        faults = None
        if len(world.faults.specs) != self._faults_sent:
            faults = tuple(world.faults.specs)
            self._faults_sent = len(faults)
        if not changed:
            return Snapshot(state.pose, faults=faults)
        if not self._rows_only or self._sent_depth is None:
            if self._rows_only:
                self._sent_depth = np.array(g.depth, copy=True)
            return Snapshot(state.pose, groove=g, faults=faults)
        rows = np.flatnonzero((g.depth != self._sent_depth).any(axis=1))
        self._sent_depth[rows] = g.depth[rows]
        delta = GrooveRows(
            rows=rows,
            depth=g.depth[rows],  # fancy indexing: a copy
            floor=g.floor,
            fractured=g.fractured,
            hinged=g.hinged,
            membrane_cut=g.membrane_cut,
            version=g.version,
            structure_version=g.structure_version,
        )
        return Snapshot(state.pose, groove_rows=delta, faults=faults)


def apply(world: WorldView, snap: Snapshot) -> None:
    """Put a snapshot into a mirror world (built from the same scenario, seed and config)."""
    if snap.faults is not None:
        world.faults = FaultSchedule(list(snap.faults))
    state = world.state()
    groove = state.groove
    if snap.groove is not None:
        groove = snap.groove
    if snap.groove_rows is not None:
        groove = snap.groove_rows.applied_to(groove)
    world.show(replace(state, pose=snap.pose, groove=groove))
