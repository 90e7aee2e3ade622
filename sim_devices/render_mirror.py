"""Render the simulated cameras in a process of their own, from snapshots of the world.

The simulated rig runs its physics, arm and CAN node in real time; a 50 ms stereo render in the
same process would hold the GIL and delay the force stream past the supervisor's 23 ms watchdog.
So the world process sends a small snapshot of what the cameras see (time, arm tip, flap
displacement, clamp force, groove state) to a renderer process, which keeps a *mirror* world
built from the same scenario and seed (same egg, same textures), copies the snapshot into it and
renders through the ordinary camera sources into shared memory.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import threading
from typing import Any

import numpy as np


def snapshot(world: Any, with_groove: bool) -> dict[str, Any]:
    snap: dict[str, Any] = {
        "t": world.t,
        "q": np.array(world._q, copy=True),
        "f_now": tuple(world._f_now),
        "tip": tuple(world.arm.tip()),
    }
    if with_groove:
        g = world._groove
        snap["groove"] = {
            "depth": g.depth.copy(),
            "floor": g.floor.copy(),
            "fractured": g.fractured.copy(),
            "version": g.version,
            "structure_version": g.structure_version,
        }
    return snap


class Snapshots:
    """Snapshots of one world for a mirror, the groove included only when it changed since the
    last one taken (the mirror keeps the groove it was last sent).

    ``rows_only``: after the first, a changed groove goes as the depth rows (angular bins) that
    changed since the last snapshot (``groove_rows``), a few kB instead of ~0.5 MB; the mirror
    must then apply every snapshot, in order."""

    def __init__(self, rows_only: bool = False) -> None:
        self._faults_sent = 0  # faults injected after the mirror was built go in a snapshot
        self._groove_version: tuple[int, int] | None = None
        self._rows_only = rows_only
        self._sent_depth: np.ndarray | None = None

    def take(self, world: Any) -> dict[str, Any]:
        snap = self._take(world)
        if len(world.faults.specs) != self._faults_sent:
            snap["faults"] = list(world.faults.specs)
            self._faults_sent = len(world.faults.specs)
        return snap

    def _take(self, world: Any) -> dict[str, Any]:
        g = world._groove
        version = (g.version, g.structure_version)
        changed = version != self._groove_version
        self._groove_version = version
        if not (changed and self._rows_only and self._sent_depth is not None):
            snap = snapshot(world, with_groove=changed)
            if changed and self._rows_only:
                self._sent_depth = g.depth.copy()
            return snap
        snap = snapshot(world, with_groove=False)
        rows = np.flatnonzero((g.depth != self._sent_depth).any(axis=1))
        self._sent_depth[rows] = g.depth[rows]
        snap["groove_rows"] = {
            "rows": rows,
            "depth": g.depth[rows],  # fancy indexing: a copy
            "floor": g.floor.copy(),
            "fractured": g.fractured.copy(),
            "version": g.version,
            "structure_version": g.structure_version,
        }
        return snap


def apply(world: Any, snap: dict[str, Any]) -> None:
    from sim_devices.faults import FaultSchedule

    world.t = snap["t"]
    if "faults" in snap:
        world.faults = FaultSchedule(snap["faults"])
    world._q = snap["q"]
    world._f_now = snap["f_now"]
    tip = snap["tip"]
    world.arm.tip = lambda: tip  # the mirror's arm never moves by itself
    groove = snap.get("groove")
    if groove is not None:
        g = world._groove
        g.depth = groove["depth"]
        g.floor = groove["floor"]
        g.fractured = groove["fractured"]
        g.version = groove["version"]  # the cameras' scene recomputes the groove on a new one
        g.structure_version = groove["structure_version"]
    rows = snap.get("groove_rows")
    if rows is not None:
        g = world._groove
        g.depth[rows["rows"]] = rows["depth"]
        g.floor = rows["floor"]
        g.fractured = rows["fractured"]
        g.version = rows["version"]
        g.structure_version = rows["structure_version"]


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
    from ards.rig.camera_pump import CameraPump

    from sim_devices.faults import FaultSchedule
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
                if snap is not None and "groove" in snap and "groove" not in newer:
                    newer["groove"] = snap["groove"]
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
        self._latest: dict[str, Any] | None = None
        self._pending_groove: dict[str, Any] | None = None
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
            if "groove" in snap:
                self._pending_groove = snap["groove"]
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
                    snap["groove"], self._pending_groove = self._pending_groove, None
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
