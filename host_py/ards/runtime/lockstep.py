"""The lockstep runtime: one process, a memq:// Bus, a simulated clock, devices stepped in order.

Every tick (one physics step of the world, 10 ms by default):

1. the world's physics advances to the tick's end (the sim arm takes its due ARM_COMMANDs, moves,
   publishes ARM_STATE);
2. the force sampler steps from conversion to conversion of the emulated ADS1115 up to the tick's
   end, the clock set to each conversion's time and the bus drained before it moves on, so the
   supervisor handles every FORCE sample at the moment it was read (the force between physics
   steps is the world's interpolation);
3. the vision stage takes a frame of the simulated MSCS when one is wanted (every frame, 20 Hz,
   during palpation; ``vision_monitor_hz`` otherwise, stated in the report): a process of its
   own renders it from a snapshot of the world and runs the Deflection Detector, and the
   DEFLECTION goes out ``vision_latency_s`` (palpation) or ``vision_monitor_latency_s`` of
   simulated time after the frame was taken (vision_pipeline.py);
4. the supervisor's ``step()``, then the bus is drained again.

An ``lcm.EventLog`` of every logged channel is written as the trial runs. The supervisor is the
same object the rig runs; it is handed a Bus, a clock and a ``rate()`` callable and cannot tell
this runtime from the rig's. ``sim_devices`` objects are built here and plug in at the device
boundaries (SMBus-like ADC, camera sources, the ARM_* channels); ground truth is read only by the
scorer, after the trial.
"""

from __future__ import annotations

import logging
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ards import channels
from ards.channels import message_class
from ards.lcm_bus import Bus
from ards.runtime.deferred_bus import DeferredPublisher
from ards.runtime.recorder import EventLogRecorder
from ards.workflow import Supervisor, WorkflowConfig
from ards.workflow.machine import Phase

if TYPE_CHECKING:  # imported where used: it loads the CNN runtime
    from ards.completion.live import LiveRater

log = logging.getLogger(__name__)
WorkflowMsg = message_class("workflow_state_t")


class SimClock:
    """The simulated clock every device and the supervisor read."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t

    def set(self, t: float) -> None:
        self.t = t


@dataclass
class LockstepConfig:
    # The exception monitor's rate outside palpation (the detector is costly; the rig would run
    # it on every frame, but a crack shows for seconds, not for one frame).
    vision_monitor_hz: float = field(default=1.0, metadata={"min": 0.0})
    vision_palpation_hz: float = field(default=20.0, metadata={"min": 0.1})
    # Frame capture to DEFLECTION on the simulated clock: the detector's processing time on the
    # rig (about 20-40 ms) rounded up to one frame period.
    vision_latency_s: float = field(default=0.05, metadata={"min": 0.0})
    # The exception monitor's frames: two monitor periods, so that the vision process renders
    # and detects (~20 ms of wall time a frame) while the world is stepped (~30 ms a simulated
    # second of drilling) and the world does not wait for it. A crack is then seen up to this
    # much later than the rig would see it, plus up to one monitor period.
    vision_monitor_latency_s: float = field(default=2.0, metadata={"min": 0.0})
    max_sim_time_s: float = field(default=8000.0, metadata={"min": 1.0})
    progress_every_s: float = field(default=20.0, metadata={"min": 0.1})  # simulated seconds
    osc_error: float | None = None  # the emulated ADC's oscillator error; None: from the seed


@dataclass
class TrialResult:
    scenario: str
    seed: int
    outcome: str | None
    sim_time_s: float
    wall_time_s: float
    log_path: Path
    verdict: dict[str, Any]
    phase_wall_s: dict[str, float]
    phase_sim_s: dict[str, float]
    vision_frames: dict[str, int]
    supervisor: Supervisor
    stage_wall_s: dict[str, float] = field(default_factory=dict)
    rating_wall_s: float = 0.0
    ratings: int = 0
    notes: list[str] = field(default_factory=list)


class LockstepTrial:
    """Build a simulated rig for one scenario and run the supervisor on it."""

    def __init__(
        self,
        scenario: str = "fresh",
        seed: int = 0,
        *,
        config: WorkflowConfig | None = None,
        runtime: LockstepConfig | None = None,
        log_path: str | Path | None = None,
        progress: Callable[[LockstepTrial], None] | None = None,
        world: Any = None,
        record_frames: str | Path | None = None,
        record_every: int = 20,
    ) -> None:
        """``record_frames``: a directory for the vision's baselines and every
        ``record_every``-th processed frame (``ards replay --frames``)."""
        from sim_devices.world import World  # the runtime builds the sim; the workflow never does

        self.cfg = config or WorkflowConfig()
        self.rt = runtime or LockstepConfig()
        self.scenario = scenario
        self.seed = seed
        self.progress = progress
        from sim_devices.rendering.coverage import check_renderable

        self.world = world if world is not None else World(scenario, seed)
        check_renderable(self.world.config)  # refused here, not in the vision process mid-trial
        self.clock = SimClock(self.world.t)
        self.tick_s = 1.0 / self.world.config.physics_hz
        self.bus = Bus("memq://", "", clock=self.clock)
        # The arm's ARM_STATE reaches the bus when the clock reaches its stamp (see the module).
        self._world_bus = DeferredPublisher(self.bus, self.clock)
        self.world.attach_bus(self._world_bus, foreign_with_physics=False)
        self._tmp = tempfile.TemporaryDirectory(prefix="ards-lockstep-")
        self.log_path = Path(log_path) if log_path else Path(self._tmp.name) / "trial.lcmlog"
        self.recorder = EventLogRecorder(self.bus, self.log_path, self.clock)
        self.sampler = self._make_sampler()
        self._record = (Path(record_frames), record_every) if record_frames else None
        self.vision = self._make_vision()
        self.rate_fn = self._make_rater()
        self.supervisor = Supervisor(self.bus, self.cfg, self.rate_fn, self.clock)
        self._phase = Phase.IDLE
        self.bus.subscribe(channels.WORKFLOW, self._on_workflow)
        self.vision_frames = {"palpation": 0, "other": 0}
        # Wall time per stage of the tick (the supervisor's reaction to FORCE samples is in
        # "sampler+force handling"; the completion CNN runs inside "supervisor").
        self.stage_wall = {
            "world": 0.0,
            "sampler+force handling": 0.0,
            "vision": 0.0,
            "supervisor": 0.0,
        }
        self._last_vision = -1e18
        self.phase_wall_s: dict[str, float] = {}
        self.phase_sim_s: dict[str, float] = {}
        self.wall_start = time.perf_counter()

    # --- assembly ---------------------------------------------------------------------------
    def _make_sampler(self) -> Any:
        from ards.sampler.ads1115 import Ads1115Source
        from ards.sampler.config import SamplerConfig
        from ards.sampler.core import Sampler
        from sim_devices.devices.force_chain import default_osc_error, make_ads1115

        osc = self.rt.osc_error
        if osc is None:
            osc = default_osc_error(self.seed)
        # The chip runs on the runtime's clock, which the sampler moves conversion by conversion;
        # it listens to the world's faults, so a dropout injected mid-trial reaches it too.
        chip = make_ads1115(self.world, osc, clock=self.clock, sleep=lambda s: None)
        cell = chip.loadcell
        scfg = SamplerConfig(
            source="sim",
            sensitivity=cell.sensitivity_v_per_n,
            offset=cell.offset_v,
            shunt_n=cell.shunt_n,
        )
        source = Ads1115Source(
            chip,
            address=scfg.address,
            input=scfg.input,
            gain=scfg.gain,
            rate=scfg.rate,
            ready="rdy",
            rdy=chip.rdy,
            clock=self.clock,
            sleep=lambda s: None,
            name="sim",
        )
        self.chip = chip
        # The identity comes from the seed, so that a trial (and its log) is reproducible.
        sampler_id = int(np.random.default_rng([self.seed, 0x51D]).integers(1, 2**62))
        sampler = Sampler(
            source, self.bus, scfg, clock=self.clock, source_id=sampler_id, shunt=cell.shunt_line()
        )
        sampler.start()
        return sampler

    def _make_vision(self) -> Any:
        from ards.runtime.vision_pipeline import PipelinedVision
        from ards.vision import DEFAULT_CONFIG_PATH, load_detector_config
        from ards.vision.config import for_radius

        dcfg = for_radius(load_detector_config(DEFAULT_CONFIG_PATH), self.cfg.planner.radius_mm)
        dcfg.classifier.threshold_mm = self.cfg.palpation.depth_threshold_mm
        dcfg.segmentation.outer_width_mm = self.cfg.palpation.rim_width_mm
        self.detector_config = dcfg
        calib_path = Path(self._tmp.name) / "mscs.yaml"
        record_dir, record_every = self._record or (None, 20)
        return PipelinedVision(
            self.bus,
            self.world,
            calib_path,
            dcfg,
            self.clock,
            self.rt.vision_latency_s,
            record_dir=record_dir,
            record_every=record_every,
        )

    def _make_rater(self) -> LiveRater:
        # The rig's rater (ards.completion.live): the latest 4K frame, the CNN, and the points
        # the shank hides keep their last level. The tip comes from ARM_STATE, as on the rig.
        from ards.completion import CompletionRater, OverviewCalibration
        from ards.completion.live import LiveRater

        overview = self.world.overview_camera()
        calib_path = overview.write_calibration(Path(self._tmp.name) / "overview.json")
        return LiveRater(
            overview.render_now,
            OverviewCalibration.load(calib_path),
            lambda: self.supervisor.arm.tip,
            CompletionRater(),
        )

    # --- running ----------------------------------------------------------------------------
    def _on_workflow(self, msg: Any) -> None:
        self._phase = Phase(msg.phase)

    def _drain_then_set(self, t: float) -> None:
        self.bus.drain()  # deliver what the last conversion published at its own time
        self.clock.set(t)
        if self._world_bus.release():
            self.bus.drain()
        # A conversion is due now: a FORCE stream that stopped is seen at the sample period's
        # resolution (the rig's supervisor loop wakes on every sample or its deadline).
        self.supervisor.check_watchdogs()

    def _vision_step(self) -> None:
        palpating = self._phase is Phase.PALPATION
        hz = self.rt.vision_palpation_hz if palpating else self.rt.vision_monitor_hz
        # Only read the camera when a frame is wanted (reading renders it). The new frame is
        # rendered before the last one's result is collected, so the two overlap in time.
        if hz > 0 and self.clock.t - self._last_vision >= 1.0 / hz - 1e-9:
            latency = self.rt.vision_latency_s if palpating else self.rt.vision_monitor_latency_s
            if self.vision.capture(latency):
                self.vision_frames["palpation" if palpating else "other"] += 1
            self._last_vision = self.clock.t
        self.vision.publish_due()

    def tick(self) -> None:
        pc = time.perf_counter
        w = self.stage_wall
        t0 = pc()
        t1 = self.clock.t + self.tick_s
        self.world.run_until(t1)
        t_a = pc()
        self.sampler.step_until(t1, self._drain_then_set)
        self.clock.set(t1)
        self._world_bus.release()
        self.world.foreign_sampler.step(t1)  # another rig's sampler, if a fault makes one
        self.bus.drain()
        t_b = pc()
        self._vision_step()
        self.bus.drain()
        t_c = pc()
        self.supervisor.step()
        self.bus.drain()
        t_d = pc()
        w["world"] += t_a - t0
        w["sampler+force handling"] += t_b - t_a
        w["vision"] += t_c - t_b
        w["supervisor"] += t_d - t_c

    def run(self) -> TrialResult:
        from sim_devices.scoring import scorer

        wall0 = self.wall_start = time.perf_counter()
        t_start = self.clock.t
        next_progress = t_start
        self.supervisor.start()
        self.bus.drain()
        phase_name = self._phase.name.lower()
        seg_wall, seg_sim = wall0, t_start
        while not self.supervisor.finished:
            if self.clock.t - t_start > self.rt.max_sim_time_s:
                log.warning("lockstep: simulated time cap %.0f s reached", self.rt.max_sim_time_s)
                break
            self.tick()
            name = self._phase.name.lower()
            if name != phase_name:
                now = time.perf_counter()
                self.phase_wall_s[phase_name] = (
                    self.phase_wall_s.get(phase_name, 0) + now - seg_wall
                )
                self.phase_sim_s[phase_name] = (
                    self.phase_sim_s.get(phase_name, 0) + self.clock.t - seg_sim
                )
                phase_name, seg_wall, seg_sim = name, now, self.clock.t
            if self.progress is not None and self.clock.t >= next_progress:
                self.progress(self)
                next_progress += self.rt.progress_every_s
        # Let the retract and the last messages play out, then close the log.
        for _ in range(int(0.5 / self.tick_s)):
            self.tick()
        now = time.perf_counter()
        self.phase_wall_s[phase_name] = self.phase_wall_s.get(phase_name, 0) + now - seg_wall
        self.phase_sim_s[phase_name] = self.phase_sim_s.get(phase_name, 0) + self.clock.t - seg_sim
        self.vision.close()
        self.bus.drain()
        self.recorder.close()
        verdict = scorer.score(self.world).to_dict()
        wall = time.perf_counter() - wall0
        if self.progress is not None:
            self.progress(self)
        return TrialResult(
            scenario=self.scenario,
            seed=self.seed,
            outcome=self.supervisor.outcome,
            sim_time_s=self.clock.t - t_start,
            wall_time_s=wall,
            log_path=self.log_path,
            verdict=verdict,
            phase_wall_s=self.phase_wall_s,
            phase_sim_s=self.phase_sim_s,
            vision_frames=dict(self.vision_frames),
            supervisor=self.supervisor,
            stage_wall_s=dict(self.stage_wall),
            rating_wall_s=self.rate_fn.wall_s,
            ratings=self.rate_fn.ratings,
            notes=[
                f"vision: every frame ({self.rt.vision_palpation_hz:g} Hz) during palpation, "
                f"{self.rt.vision_monitor_hz:g} Hz otherwise (the exception monitor, its "
                f"results {self.rt.vision_monitor_latency_s:g} s after the frame); "
                f"{self.vision_frames['palpation']} + {self.vision_frames['other']} frames "
                "processed",
                f"completion ratings: {self.rate_fn.ratings}, {self.rate_fn.wall_s:.1f} s wall",
            ],
        )

    def close(self) -> None:
        self.vision.close()
        self._tmp.cleanup()


def progress_line(trial: LockstepTrial) -> str:
    s = trial.supervisor.state
    wall = time.perf_counter() - trial.wall_start
    return (
        f"t={trial.clock.t:7.1f} s (wall {wall:5.1f} s)  {s.phase.name.lower():<15} "
        f"cycle {s.cycle:3d}  "
        f"avg {100 * s.average:5.1f} %  palp {s.palpation_round}  rep {s.repeat_round}  "
        f"F {trial.supervisor.force_n:+.3f} N  {trial.supervisor.detail or s.message}"
    )
