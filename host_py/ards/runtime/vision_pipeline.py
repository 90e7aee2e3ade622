"""The lockstep runtime's vision stage: the rig's vision service, in a process of its own.

On the rig the cameras and the Deflection Detector run in their own process and a result
reaches the supervisor some milliseconds after the frame was taken. Here the same happens on the
simulated clock. When a frame is wanted the main process sends a snapshot of the world as it is
at that moment (``sim_devices.rendering.render_mirror``: time, flap pose, contact force, tip, and
the groove when it changed) to a worker process, which applies it to its mirror of the world, reads
its simulated MSCS (the render) and runs the detector, while the main process steps the world
on. The DEFLECTION message is published ``latency_s`` of simulated time after the frame's
capture (the caller picks it per frame), waiting for the worker only if it is not done by then.
A second process, not a thread: rendering and detecting then never compete with the world for
the interpreter lock, and a sparse frame (the exception monitor's) costs the main process only
its snapshot.

The rules are the rig's: a ``VisionService`` (``ards.services.vision``) in the main process
takes VISION_COMMAND, decides what each frame is for (the next frame after capture baseline is
the initial pair; none is detected before it), keeps the statistics and publishes DEFLECTION;
only reading the camera and running the detector happen in the worker, which counts its frames
with the same ``VisionStats``. The worker renders every frame in the order they were taken, so
the sequence of images (lighting drift, noise) is what one camera would give. With
``record_dir`` the worker saves the baseline and frames as ``ards vision --record`` does.
"""

from __future__ import annotations

import logging
import math
import multiprocessing as mp
from collections import deque
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from ards.lcm_bus import Bus
from ards.services.vision import BASELINE, DETECT, VisionService, VisionStats

log = logging.getLogger(__name__)


def _worker(
    commands: Any,
    results: Any,
    world_args: tuple,
    calib_path: str,
    detector_config: Any,
    record: tuple[str, int] | None = None,
) -> None:
    """The vision process: a mirror world, its MSCS and a detector; one result per frame. The
    detector runs on a thread of its own, so a frame is rendered while the last is detected."""
    import queue
    import threading

    from ards.services.frame_record import FrameRecorder
    from ards.vision import DeflectionDetector, StereoCalibration
    from sim_devices.rendering.render_mirror import apply
    from sim_devices.scenarios.faults import FaultSchedule
    from sim_devices.world import World

    scenario, seed, config, faults = world_args
    try:
        world = World(scenario, seed, config=config)
        world.faults = FaultSchedule(list(faults))  # camera_freeze as the main world has it
        camera = world.stereo_camera(fps=20.0)
        camera.write_calibration(calib_path)
        detector = DeflectionDetector(StereoCalibration.load(calib_path), detector_config)
    except Exception as exc:  # the main process raises it, rather than an EOFError
        results.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    recorder = (
        None if record is None else FrameRecorder(Path(record[0]), record[1], Path(calib_path))
    )
    frames: queue.Queue[tuple[str, Any] | None] = queue.Queue(maxsize=2)

    def detect() -> None:
        while (item := frames.get()) is not None:
            kind, frame = item
            if kind == "stale":
                results.send(None)  # a frozen camera's frame again: nothing to publish
            elif kind == "baseline":
                detector.set_baseline(frame.left, frame.right)
                if recorder is not None:
                    recorder.baseline(frame)
            else:
                result = detector.process(frame.left, frame.right)
                if recorder is not None:
                    recorder.processed(frame)
                results.send((frame.utime, frame.seq, result))

    detector_thread = threading.Thread(target=detect, name="detector", daemon=True)
    detector_thread.start()
    results.send("ready")
    stats = VisionStats()
    try:
        while (msg := commands.recv()) is not None:
            kind, snap = msg
            apply(world, snap)
            frame = camera.read()
            if frame is None or not stats.count(frame):
                if kind == "frame":
                    frames.put(("stale", None))
                continue
            frames.put((kind, frame))
    except (EOFError, KeyboardInterrupt):
        pass
    frames.put(None)
    detector_thread.join()
    results.send(stats)


class VisionProcessError(RuntimeError):
    """The vision process could not start or died; the message says why."""


class PipelinedVision:
    def __init__(
        self,
        bus: Bus,
        world: Any,
        calib_path: Path,
        detector_config: Any,
        clock: Callable[[], float],
        latency_s: float = 0.05,
        record_dir: Path | None = None,
        record_every: int = 20,
    ) -> None:
        """Starts the vision process on a mirror of ``world`` (built from its scenario, seed,
        config and faults); it writes the MSCS calibration to ``calib_path``. The caller paces
        the frames (``capture``), so the service's own rate limit is off."""
        self.world = world
        self.clock = clock
        self.latency_s = latency_s
        self.service = VisionService(bus, None, None, clock, rate_hz=math.inf)
        self._pending: deque[float] = deque()  # publish times of the frames in the worker
        from sim_devices.rendering.render_mirror import Snapshots

        self._snapshots = Snapshots(rows_only=True)  # the worker applies every snapshot
        ctx = mp.get_context("spawn")  # a clean interpreter: no LCM state, no threads
        commands_in, self._commands = ctx.Pipe(duplex=False)
        self._results, results_out = ctx.Pipe(duplex=False)
        world_args = (world.scenario.name, world.seed, world.config, list(world.faults.specs))
        record = None if record_dir is None else (str(record_dir), record_every)
        self._proc = ctx.Process(
            target=_worker,
            args=(commands_in, results_out, world_args, str(calib_path), detector_config, record),
            name="lockstep-vision",
            daemon=True,
        )
        self._proc.start()
        commands_in.close()
        results_out.close()
        reply: Any = None
        if self._results.poll(120.0):
            try:
                reply = self._results.recv()
            except EOFError:
                reply = None
        if isinstance(reply, tuple) and reply[0] == "error":
            self._proc.join(timeout=5.0)
            raise VisionProcessError(f"the lockstep vision process could not start: {reply[1]}")
        if reply != "ready":
            raise VisionProcessError(
                "the lockstep vision process did not start (its traceback is above on stderr)"
            )

    @property
    def stats(self) -> VisionStats:
        return self.service.stats

    @property
    def has_baseline(self) -> bool:
        return self.service.has_baseline

    def capture(self, latency_s: float | None = None) -> bool:
        """Take a frame now and start the detector on it; True if a frame went to the detector.
        Its DEFLECTION goes out ``latency_s`` (default: the constructor's) after the capture."""
        role = self.service.role_of_next_frame(self.clock())
        if role == BASELINE:
            self.flush()  # results against the old baseline go out first
            self._commands.send(("baseline", self._snapshots.take(self.world)))
            self.service.baseline_taken()
            return False
        if role != DETECT:
            return False
        self._commands.send(("frame", self._snapshots.take(self.world)))
        latency = self.latency_s if latency_s is None else latency_s
        due = self.world.t + latency
        # Results go out in the order the frames were taken: one with a long latency (the
        # monitor's) taken before this one goes out no later than this one.
        self._pending = deque(min(t, due) for t in self._pending)
        self._pending.append(due)
        return True

    def _publish_next(self, now: float) -> None:
        self._pending.popleft()
        try:
            reply = self._results.recv()
        except EOFError:
            raise RuntimeError(
                "the lockstep vision process died (its traceback is above on stderr)"
            ) from None
        if reply is None:
            return
        utime, seq, result = reply
        frame = SimpleNamespace(utime=utime, seq=seq)  # what to_message reads of a frame
        self.service.publish(result, frame, int(now * 1e6))

    def publish_due(self) -> int:
        """Publish every result whose time has come; returns how many."""
        n = 0
        now = self.clock()
        while self._pending and self._pending[0] <= now + 1e-9:
            self._publish_next(now)
            n += 1
        return n

    def flush(self) -> None:
        while self._pending:
            self._publish_next(self.clock())

    def close(self) -> None:
        if not self._proc.is_alive():
            return
        self.flush()
        self._commands.send(None)
        worker_stats = self._results.recv()
        self.stats.frames_read = worker_stats.frames_read
        self.stats.frames_stale = worker_stats.frames_stale
        self.stats.frames_repeated = worker_stats.frames_repeated
        self.stats.frames_dropped = worker_stats.frames_dropped
        self._proc.join(timeout=10.0)
        if self._proc.is_alive():
            self._proc.terminate()
