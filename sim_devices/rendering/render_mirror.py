"""Render the simulated cameras in a process of their own, from snapshots of the world.

The simulated rig runs its physics, arm and CAN node in real time; a 50 ms stereo render in the
same process would hold the GIL and delay the force stream past the supervisor's 23 ms watchdog.
So the world process sends a small snapshot of what the cameras see (time, arm tip, flap
displacement, clamp force, groove state) to a renderer process, which keeps a *mirror* world
built from the same scenario and seed (same egg, same textures), copies the snapshot into it and
renders through the ordinary camera sources into shared memory. A snapshot is made of the
world's own frozen state (``World.state()``) and goes into the mirror by ``World.show``.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import threading
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from sim_devices.scenarios.faults import FaultSchedule, FaultSpec
from sim_devices.state import GrooveRows, GrooveState, Pose

if TYPE_CHECKING:
    from sim_devices.world import World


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

    def take(self, world: World) -> Snapshot:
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


def apply(world: World, snap: Snapshot) -> None:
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


def render_worker(
    conn: Any,
    scenario: str,
    seed: int,
    config: Any,
    faults: list[Any],
    stereo_shm: str | None,
    overview_shm: str | None,
    overview_hz: float,
) -> None:
    from ards.realtime import set_normal

    from sim_devices.rig.camera_pump import CameraPump
    from sim_devices.world import World

    set_normal()  # a spawned child inherits the world's SCHED_FIFO: rendering must not have it
    world = World(scenario, seed, config=config)
    world.faults = FaultSchedule(list(faults))  # the same faults (camera_freeze) as the world
    pumps = []
    if stereo_shm:
        pumps.append(CameraPump(world.stereo_camera(fps=20.0), stereo_shm, stereo=True))
    if overview_shm:
        pumps.append(CameraPump(world.overview_camera(fps=overview_hz), overview_shm, stereo=False))
    try:
        while True:
            snap = conn.recv()
            while conn.poll():  # only the newest snapshot matters
                newer = conn.recv()
                if newer is None:
                    return
                if snap is not None and snap.groove is not None and newer.groove is None:
                    newer = replace(newer, groove=snap.groove)
                snap = newer
            if snap is None:
                return
            apply(world, snap)
            for p in pumps:
                p.pump()
    except (EOFError, KeyboardInterrupt):
        pass
    finally:
        for p in pumps:
            p.close()


class RenderProcess:
    """The world side: starts the renderer and feeds it snapshots at ``snapshot_hz``."""

    def __init__(
        self,
        world: Any,
        *,
        stereo_shm: str | None,
        overview_shm: str | None,
        overview_hz: float = 1.0,
        snapshot_hz: float = 40.0,
    ) -> None:
        self.world = world
        self.period = 1.0 / snapshot_hz
        self._next = -1e18
        self._snapshots = Snapshots()
        ctx = mp.get_context("spawn")  # a clean interpreter: no LCM threads or FIFO inherited
        self.conn, child = ctx.Pipe()
        faults = list(world.faults.specs)
        self.proc = ctx.Process(
            target=render_worker,
            args=(
                child,
                world.scenario.name,
                world.seed,
                world.config,
                faults,
                stereo_shm,
                overview_shm,
                overview_hz,
            ),
            name="sim-cameras",
            daemon=True,
        )
        self.proc.start()
        # A sender thread: a 0.5 MB snapshot can block on the pipe while the renderer is busy,
        # and the world's loop (arm, CAN node) must never wait for it.
        self._latest: Snapshot | None = None
        self._pending_groove: GrooveState | None = None
        self._wake = threading.Condition()
        self._closing = False
        self._sender = threading.Thread(target=self._send_loop, name="snapshots", daemon=True)
        self._sender.start()

    def pump(self) -> None:
        w = self.world
        if w.t < self._next:
            return
        self._next = w.t + self.period
        snap = self._snapshots.take(w)
        with self._wake:
            if snap.groove is not None:
                self._pending_groove = snap.groove
            self._latest = snap
            self._wake.notify()

    def _send_loop(self) -> None:
        while True:
            with self._wake:
                while self._latest is None and not self._closing:
                    self._wake.wait()
                if self._latest is None:
                    return
                snap, self._latest = self._latest, None
                if self._pending_groove is not None:  # a skipped snapshot's groove still counts
                    snap, self._pending_groove = replace(snap, groove=self._pending_groove), None
            try:
                self.conn.send(snap)
            except (BrokenPipeError, OSError):
                return

    def close(self) -> None:
        with self._wake:
            self._closing = True
            self._wake.notify()
        self._sender.join(timeout=5.0)
        with contextlib.suppress(BrokenPipeError, OSError):
            self.conn.send(None)
        self.proc.join(timeout=5.0)
        if self.proc.is_alive():
            self.proc.terminate()
