"""The simulated rig's cameras in a process of their own: a mirror world fed with snapshots.

The simulated rig runs its physics, arm and CAN node in real time; a 50 ms stereo render in the
same process would hold the GIL and delay the force stream past the supervisor's 23 ms watchdog.
``RenderProcess`` (the world side) sends snapshots (``sim_devices.rendering.render_mirror``) at
40 Hz to ``render_worker``, which keeps a mirror world built from the same scenario, seed and
config, shows it each snapshot and pumps its camera sources into shared memory (``CameraPump``).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import threading
from dataclasses import replace
from typing import Any

from ards.realtime import set_normal

from sim_devices.params import WorldConfig
from sim_devices.rendering.render_mirror import Snapshot, Snapshots, apply
from sim_devices.rig.camera_pump import CameraPump
from sim_devices.scenarios.faults import FaultSchedule, FaultSpec
from sim_devices.state import GrooveState
from sim_devices.world import World


def render_worker(
    conn: Any,
    scenario: str,
    seed: int,
    config: WorldConfig,
    faults: list[FaultSpec],
    stereo_shm: str | None,
    overview_shm: str | None,
    overview_hz: float,
) -> None:
    set_normal()  # a spawned child inherits the world's SCHED_FIFO: rendering must not have it
    pumps = []
    try:
        world = World(scenario, seed, config=config)
        world.faults = FaultSchedule(list(faults))  # the same faults (camera_freeze) as the world
        if stereo_shm:
            pumps.append(CameraPump(world.stereo_camera(fps=20.0), stereo_shm, stereo=True))
        if overview_shm:
            camera = world.overview_camera(fps=overview_hz)
            pumps.append(CameraPump(camera, overview_shm, stereo=False))
    except Exception as exc:  # the world side raises it (RenderProcess.pump), not an EOFError
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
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


class RenderProcessError(RuntimeError):
    """The camera process could not start; the message says why."""


class RenderProcess:
    """The world side: starts the renderer and feeds it snapshots at ``snapshot_hz``."""

    def __init__(
        self,
        world: World,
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
        """Send a snapshot when one is due; raises RenderProcessError once the renderer said it
        could not start (a world its cameras cannot draw)."""
        w = self.world
        if w.t < self._next:
            return
        if self.conn.poll():
            try:
                msg = self.conn.recv()
            except EOFError:
                msg = ("error", "the camera process ended (its traceback is on stderr)")
            if isinstance(msg, tuple) and msg and msg[0] == "error":
                raise RenderProcessError(f"the simulated cameras could not start: {msg[1]}")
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
