"""Replay a recorded run offline: the workflow's decisions (and, with recorded frames, the
detector's results) computed again from the log, and where they differ from what was recorded.

Workflow: a fresh ``Supervisor`` on a memq:// bus is fed the recorded inputs (FORCE, DEFLECTION,
ARM_STATE, SUPERVISOR_COMMAND) in log order, its clock set to each event's log timestamp, and
``step()`` called at ``step_hz`` of that clock, as the runtimes do. The CNN is not re-run (the
overview images are not in the log): ``rate()`` hands back the recorded COMPLETION levels in
order. Its outputs are compared with the recorded ones as *decisions*: the phase sequence with
cycles and palpation results, and the arm commands that stop or retract the arm.

Detector: with a frame directory written by ``ards vision --record DIR``, the baseline pair and
the recorded pairs go through a fresh detector and each dD is compared with the logged
DEFLECTION of the same frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ards import channels
from ards.auth import read_log
from ards.lcm_bus import Bus
from ards.vision.config import DetectorConfig

INPUTS = (channels.FORCE, channels.DEFLECTION, channels.ARM_STATE, channels.SUPERVISOR_COMMAND)
ArmCommand = channels.message_class("arm_command_t")
STOPPING_MODES = (ArmCommand.MODE_STOP, ArmCommand.MODE_RETRACT)


@dataclass(frozen=True)
class Decision:
    """One thing the supervisor decided: a phase it entered, or an arm stop/retract."""

    kind: str  # "phase" or "arm"
    what: str
    t_s: float  # since the first event, s

    def key(self) -> tuple[str, str]:
        return self.kind, self.what


@dataclass
class ReplayReport:
    recorded: list[Decision] = field(default_factory=list)
    replayed: list[Decision] = field(default_factory=list)
    first_difference: int | None = None  # index into the decision lists
    max_time_shift_s: float = 0.0
    detector_frames: int = 0
    detector_max_diff_mm: float | None = None
    detector_state_mismatches: int = 0

    @property
    def same_decisions(self) -> bool:
        return self.first_difference is None

    def to_dict(self) -> dict[str, Any]:
        return {
            "same_decisions": self.same_decisions,
            "decisions": len(self.recorded),
            "first_difference": self.first_difference,
            "recorded_at_difference": _fmt(self.recorded, self.first_difference),
            "replayed_at_difference": _fmt(self.replayed, self.first_difference),
            "max_time_shift_s": round(self.max_time_shift_s, 4),
            "detector_frames": self.detector_frames,
            "detector_max_diff_mm": self.detector_max_diff_mm,
            "detector_state_mismatches": self.detector_state_mismatches,
        }


def _fmt(ds: list[Decision], i: int | None) -> str | None:
    if i is None:
        return None
    return f"{ds[i].kind} {ds[i].what} at {ds[i].t_s:.3f} s" if i < len(ds) else "(nothing)"


class DecisionLog:
    """Turns WORKFLOW and ARM_COMMAND messages into decisions, dropping repeats."""

    def __init__(self, t0: float) -> None:
        self.t0 = t0
        self.decisions: list[Decision] = []
        self._last_phase: tuple | None = None

    def on_workflow(self, msg: Any, t: float) -> None:
        from ards.workflow.machine import Phase

        key = (
            msg.phase,
            msg.cycle,
            msg.palpation_round,
            msg.repeat_round,
            tuple(msg.palpation_result),
        )
        if key == self._last_phase:
            return  # the 10 Hz repeat of a state already seen
        self._last_phase = key
        results = "".join("?DN"[r] if 0 <= r < 3 else "?" for r in msg.palpation_result)
        what = (
            f"{Phase(msg.phase).name.lower()} cycle={msg.cycle} palp={msg.palpation_round} "
            f"rep={msg.repeat_round} results={results}"
        )
        self.decisions.append(Decision("phase", what, t - self.t0))

    def on_arm_command(self, msg: Any, t: float) -> None:
        if msg.mode in STOPPING_MODES:
            mode = "stop" if msg.mode == ArmCommand.MODE_STOP else "retract"
            last = self.decisions[-1] if self.decisions else None
            if last is not None and last.kind == "arm" and last.what == mode:
                return  # a repeated stop is the same decision
            self.decisions.append(Decision("arm", mode, t - self.t0))


def read_events(
    path: str | Path, suffix: str, key: bytes | None = None
) -> list[tuple[int, str, bytes]]:
    """The log's ARDS events as plain messages (envelopes unwrapped; with ``key``, only those
    with a good tag: a second rig heard on the same group is left out)."""
    return list(read_log(path, suffix, key))


def log_clock_offset(events: list[tuple[int, str, bytes]]) -> float:
    """Log time minus the supervisor's clock, s. The log is stamped by the logger (wall clock on
    the rig, the simulated clock in the lockstep runtime), the messages by the processes'
    clocks (monotonic on the rig), and the replayed supervisor compares both (a frame's time
    with when it asked for a baseline): the replay runs on the supervisor's clock, taken as the
    log time of each WORKFLOW message minus its own stamp at its least delayed."""
    wf = channels.message_class("workflow_state_t")
    gaps = [ts / 1e6 - wf.decode(d).utime / 1e6 for ts, ch, d in events if ch == channels.WORKFLOW]
    return min(gaps) if gaps else 0.0


def replay_workflow(
    events: list[tuple[int, str, bytes]],
    config: Any = None,
    step_hz: float = 100.0,
) -> ReplayReport:
    from ards.runtime.lockstep import SimClock
    from ards.workflow import Supervisor, WorkflowConfig

    if not events:
        raise ValueError("the log has no ARDS channels (wrong --channel-suffix?)")
    offset = log_clock_offset(events)
    events = [(ts - round(offset * 1e6), ch, data) for ts, ch, data in events]
    t0 = events[0][0] / 1e6
    clock = SimClock(t0)
    bus = Bus("memq://", "", clock=clock)
    recorded = DecisionLog(t0)
    replayed = DecisionLog(t0)
    levels = [
        list(channels.message_class("completion_t").decode(d).level)
        for _, ch, d in events
        if ch == channels.COMPLETION
    ]
    queue = iter(levels)
    last: list[float] = []

    def rate() -> list[float]:
        nonlocal last
        last = next(queue, last)
        return last

    sup = Supervisor(bus, config or WorkflowConfig(), rate, clock)
    bus.subscribe(channels.WORKFLOW, lambda m: replayed.on_workflow(m, clock()))
    bus.subscribe(channels.ARM_COMMAND, lambda m: replayed.on_arm_command(m, clock()))
    wf_t, arm_t = channels.message_class("workflow_state_t"), ArmCommand
    started = False
    period = 1.0 / step_hz
    next_step = t0
    for ts, ch, data in events:
        t = ts / 1e6
        while next_step <= t:
            clock.set(next_step)
            if started:
                sup.step()
            bus.drain()
            next_step += period
        clock.set(t)
        if ch == channels.WORKFLOW:
            recorded.on_workflow(wf_t.decode(data), t)
            if not started:  # the recorded supervisor has started: so does the replay
                sup.start()
                started = True
                bus.drain()
        elif ch == channels.ARM_COMMAND:
            recorded.on_arm_command(arm_t.decode(data), t)
        elif ch in INPUTS:
            bus.publish_encoded(ch, data)  # signed afresh with the replay bus's own key
            bus.drain()
    report = ReplayReport(recorded.decisions, replayed.decisions)
    n = min(len(report.recorded), len(report.replayed))
    for i in range(n):
        if report.recorded[i].key() != report.replayed[i].key():
            report.first_difference = i
            break
        shift = abs(report.recorded[i].t_s - report.replayed[i].t_s)
        report.max_time_shift_s = max(report.max_time_shift_s, shift)
    if report.first_difference is None and len(report.recorded) != len(report.replayed):
        report.first_difference = n
    return report


def replay_detector(
    events: list[tuple[int, str, bytes]],
    frames_dir: Path,
    report: ReplayReport,
    calib: Path | None = None,
    detector_config: Path | DetectorConfig | None = None,
) -> None:
    """Each recorded frame through a fresh detector, against the latest baseline recorded
    before it; dD and state compared with the logged DEFLECTION of the same frame counter.
    ``detector_config``: the run's (a TOML path or the object; default: the directory's
    ``detector.toml`` if it has one, else the shipped one)."""
    import numpy as np

    from ards.services.frame_record import CALIBRATION, DETECTOR_CONFIG, recorded_pairs
    from ards.vision import DeflectionDetector, StereoCalibration, load_detector_config

    frames_dir = Path(frames_dir)
    if not frames_dir.is_dir():
        raise FileNotFoundError(f"frames directory {frames_dir} does not exist")
    if detector_config is None and (frames_dir / DETECTOR_CONFIG).is_file():
        detector_config = frames_dir / DETECTOR_CONFIG  # the one the run used
    config = (
        detector_config
        if isinstance(detector_config, DetectorConfig)
        else load_detector_config(detector_config)
    )
    det = DeflectionDetector(StereoCalibration.load(calib or frames_dir / CALIBRATION), config)
    dmsg = channels.message_class("deflection_t")
    logged = {}
    for _, ch, data in events:
        if ch == channels.DEFLECTION:
            m = dmsg.decode(data)
            logged[m.frame_seq] = m
    diffs = []
    for pair in recorded_pairs(frames_dir):
        if pair.kind == "baseline":
            det.set_baseline(*pair.load())
            continue
        if pair.seq not in logged or not det.has_baseline:
            continue
        r = det.process(*pair.load())
        m = logged[pair.seq]
        if np.isfinite(r.d_mean_mm) and np.isfinite(m.d_mean_mm):
            diffs.append(abs(float(r.d_mean_mm) - m.d_mean_mm))
        report.detector_state_mismatches += int(int(r.state) != m.state)
        report.detector_frames += 1
    report.detector_max_diff_mm = max(diffs) if diffs else None
