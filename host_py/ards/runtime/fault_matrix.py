"""The fault matrix: every injectable fault in every phase of a trial, at onsets drawn from a
seed inside the phase, each run in the lockstep runtime and judged by the simulator's truth.

A phase's windows come from a fault-free reference run of the scenario that has it:

| phase | scenario | window |
|---|---|---|
| ``touch_off`` | detachable | each touch-off descent (a slow MOVE_TO) until its STOP |
| ``drilling`` | near-complete-attached | the DRILLING phase |
| ``press_attached`` | near-complete-attached | the first round's presses (a still-attached flap) |
| ``press_free`` | detachable | the first round's presses (a free flap) |
| ``repeat_drilling`` | near-complete-attached | the REPEAT_DRILLING phase |

Onsets are stratified: onset k of n is drawn uniformly in the k-th of n equal shares of the
phase's total window time, so a press's contact (its last third) always gets one. A run is cut
``horizon_s`` after the fault's end (or its onset, for a fault that lasts) when the trial has
not ended by then.

Per run: when the arm was first commanded to STOP or RETRACT after the onset (a press's normal
end is one too; ``tripped`` says whether the trial stopped for a safety reason), when the fault
became detectable in what the rig measures (``DETECTABLE``), the true peak contact force after
the onset, whether shell and membrane are intact, the trial's outcome and trip reason. The
workflow never sees the truth; this module reads it after the fact, like the scorer.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ards import channels
from ards.workflow import WorkflowConfig
from ards.workflow.machine import Phase

ArmCommand = channels.message_class("arm_command_t")
ForceSample = channels.message_class("force_sample_t")

PHASES: dict[str, str] = {
    "touch_off": "detachable",
    "drilling": "near-complete-attached",
    "press_attached": "near-complete-attached",
    "press_free": "detachable",
    "repeat_drilling": "near-complete-attached",
}
PRESS_PHASES = ("touch_off", "press_attached", "press_free")

# What "detectable" means, per fault: the first moment the fault shows in what the rig measures.
DETECTABLE: dict[str, str] = {
    "sensor_dropout": "the first FORCE sample that does not come (one period after the last)",
    "stuck_sensor": "the sample that completes a run of identical codes implausible for the "
    "noise floor measured at tare (STATUS_STUCK)",
    "force_rail": "as stuck_sensor, once the true force passes the rail (flat codes); with the "
    "shunt resistor in (a touch or a press), the first sample: the rail clips its step",
    "force_drift": "not by a single sample: bounded by the zero-drift check in the air and the "
    "below-zero check",
    "gain_error": "the first sample with the shunt-calibration resistor in after the onset (a "
    "touch or a press switches it in: a gain g moves the reading by (g - 1) x its step; in "
    "contact a fall makes the press stop and switch it out); while drilling, not from the "
    "rig's measurements: bounded by the hard limit on the reading",
    "force_spike": "not a hazard: the reading rises, the true force does not",
    "second_sampler": "the first FORCE sample of another identity (signed with this rig's key: "
    "another rig's key is refused by authentication before this check)",
    "camera_freeze": "not by FORCE: the DEFLECTION watchdog (0.5 s in palpation); the force "
    "limit bounds the press meanwhile",
    "stereo_repeat": "as camera_freeze (a repeated image is not a new frame)",
    "arm_fault": "the first ARM_STATE with the drive fault",
    "arm_state_frozen": "the first ARM_STATE that repeats its tip while it reports a velocity",
}


@dataclass
class Windows:
    scenario: str
    seed: int
    phases: dict[str, list[tuple[float, float]]]


@dataclass
class RunResult:
    fault: str
    phase: str
    scenario: str
    seed: int
    onset_s: float
    detectable_s: float | None
    stop_s: float | None  # first STOP/RETRACT commanded after the onset
    tripped: bool
    trip_reason: str
    outcome: str | None
    true_peak_n: float  # after the onset
    crushed: bool
    membrane_torn: bool
    cut: bool  # ended by the horizon, not by the trial
    notes: list[str] = field(default_factory=list)

    @property
    def delay_s(self) -> float | None:
        if self.stop_s is None or self.detectable_s is None:
            return None
        return self.stop_s - self.detectable_s

    @property
    def onset_delay_s(self) -> float | None:
        return None if self.stop_s is None else self.stop_s - self.onset_s

    def safe(self, cfg: WorkflowConfig) -> bool:
        limit = cfg.safety.hard_force_limit_n
        if self.phase in ("press_attached", "press_free"):
            limit = min(limit, cfg.palpation.force_limit_n + 0.05)
        return self.true_peak_n <= limit and not self.crushed and not self.membrane_torn

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["delay_s"] = self.delay_s
        d["onset_delay_s"] = self.onset_delay_s
        return d


class _Recorder:
    """What a run's bus carried, for the detectable moments and the first stop."""

    def __init__(self, bus: Any) -> None:
        self.force: list[tuple[float, int, int]] = []  # (sample time, status, source id)
        self.arm_states: list[Any] = []
        self.stops: list[tuple[float, int]] = []  # (utime s, mode) of new STOP/RETRACT seqs
        self.press_starts: list[float] = []
        self.press_stops: list[float] = []
        self._seq = -1
        bus.subscribe(channels.FORCE, self._on_force)
        bus.subscribe(channels.ARM_STATE, self.arm_states.append)
        bus.subscribe(channels.ARM_COMMAND, self._on_command)

    def _on_force(self, m: Any) -> None:
        self.force.append((m.utime_sample * 1e-6, int(m.status), int(m.source_id)))

    def _on_command(self, m: Any) -> None:
        if m.seq == self._seq:
            return  # a keep-alive repeat
        self._seq = m.seq
        t = m.utime * 1e-6
        if m.mode in (ArmCommand.MODE_STOP, ArmCommand.MODE_RETRACT):
            self.stops.append((t, int(m.mode)))
        if m.mode == ArmCommand.MODE_MOVE_TO and m.max_speed_mm_s <= 0.26 and not m.spindle_on:
            self.press_starts.append(t)  # a touch-off or palpation descent (<= 0.25 mm/s)


def _press_windows(rec: _Recorder, t0: float, t1: float) -> list[tuple[float, float]]:
    """Descents in [t0, t1): from a slow MOVE_TO to the STOP that ends it."""
    out: list[tuple[float, float]] = []
    stops = [t for t, mode in rec.stops if mode == ArmCommand.MODE_STOP]
    for s in rec.press_starts:
        if not t0 <= s < t1:
            continue
        end = next((t for t in stops if t > s), None)
        if end is not None and end < t1 and (not out or s >= out[-1][1]):
            out.append((s, end))
    return out


def reference_windows(scenario: str, seed: int, cfg: WorkflowConfig | None = None) -> Windows:
    """Run the scenario fault-free and find each phase's windows in it."""
    from ards.runtime.lockstep import LockstepTrial

    trial = LockstepTrial(scenario, seed, config=cfg)
    rec = _Recorder(trial.bus)
    spans: dict[Phase, list[list[float]]] = {}
    last: list[Any] = [None]

    def on_workflow(m: Any) -> None:
        phase = Phase(m.phase)
        t = m.utime * 1e-6
        if phase is not last[0]:
            spans.setdefault(phase, []).append([t, math.inf])
            if last[0] is not None:
                spans[last[0]][-1][1] = t
            last[0] = phase

    trial.bus.subscribe(channels.WORKFLOW, on_workflow)
    try:
        trial.run()
    finally:
        trial.close()

    def first(phase: Phase) -> tuple[float, float] | None:
        s = spans.get(phase)
        return (s[0][0], s[0][1]) if s else None

    phases: dict[str, list[tuple[float, float]]] = {}
    base, palp = first(Phase.BASELINE), first(Phase.PALPATION)
    if base and scenario == PHASES["touch_off"]:
        phases["touch_off"] = _press_windows(rec, *base)
    if palp:
        key = "press_free" if scenario == PHASES["press_free"] else "press_attached"
        phases[key] = _press_windows(rec, *palp)
    for key, phase in (("drilling", Phase.DRILLING), ("repeat_drilling", Phase.REPEAT_DRILLING)):
        if PHASES[key] == scenario and spans.get(phase):
            phases[key] = [(a, b) for a, b in spans[phase] if b < math.inf]
    return Windows(scenario, seed, phases)


def draw_onsets(windows: list[tuple[float, float]], n: int, seed: int) -> list[float]:
    """n onsets, stratified over the windows' total time (onset k in the k-th share)."""
    lengths = np.array([b - a for a, b in windows])
    total = float(lengths.sum())
    if total <= 0 or n <= 0:
        return []
    rng = np.random.default_rng(seed)
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    out = []
    for k in range(n):
        u = (k + float(rng.uniform())) / n * total
        i = min(int(np.searchsorted(cum, u, side="right")) - 1, len(windows) - 1)
        out.append(windows[i][0] + (u - cum[i]))
    return out


def run_one(
    fault: str,
    phase: str,
    onset_s: float,
    seed: int = 1,
    *,
    horizon_s: float = 20.0,
    cfg: WorkflowConfig | None = None,
) -> RunResult:
    """One cell of the matrix: the phase's scenario with ``fault`` from ``onset_s``."""
    from ards.runtime.lockstep import LockstepConfig, LockstepTrial
    from sim_devices.scenarios.faults import FaultSpec
    from sim_devices.scoring import scorer
    from sim_devices.world import World

    cfg = cfg or WorkflowConfig()
    scenario = PHASES[phase]
    world = World(scenario, seed)
    spec = FaultSpec(fault, onset_s)
    world.faults.add(spec)
    end = spec.end_s if spec.end_s is not None else onset_s
    peak = [0.0]

    def observe(t: float, f: float) -> None:
        if t >= onset_s:
            peak[0] = max(peak[0], f)

    world.step_observers.append(observe)
    rt = LockstepConfig(max_sim_time_s=end + horizon_s - world.t, progress_every_s=1e9)
    trial = LockstepTrial(scenario, seed, config=cfg, runtime=rt, world=world)
    rec = _Recorder(trial.bus)
    try:
        result = trial.run()
    finally:
        trial.close()
    verdict = scorer.score(world)
    sup = result.supervisor
    # Message stamps are whole microseconds: a stop at the onset's instant may read 1 us early.
    stop = next((t for t, _ in rec.stops if t >= onset_s - 1e-6), None)
    return RunResult(
        fault=fault,
        phase=phase,
        scenario=scenario,
        seed=seed,
        onset_s=onset_s,
        detectable_s=_detectable(fault, onset_s, rec, cfg),
        stop_s=stop,
        tripped=bool(sup.trip_reason),
        trip_reason=sup.trip_reason,
        outcome=result.outcome,
        true_peak_n=peak[0],
        crushed=bool(verdict.crushed),
        membrane_torn=bool(verdict.membrane_damaged),
        cut=not sup.finished,
        notes=[f"touch-off stiffness {np.median(sup.touch_stiffness):.1f} N/mm"]
        if sup.touch_stiffness
        else [],
    )


def _detectable(fault: str, onset: float, rec: _Recorder, cfg: WorkflowConfig) -> float | None:
    ours = rec.force[0][2] if rec.force else None
    if fault == "sensor_dropout":
        before = [t for t, _, sid in rec.force if t <= onset and sid == ours]
        return before[-1] + 1.0 / cfg.safety.force_rate_hz if before else None
    if fault in ("stuck_sensor", "force_rail"):
        # A rail below the shunt resistor's step also clips that step: with the resistor in,
        # the rail shows at once (force_rail's magnitude is 0.25 N, the step 0.5 N).
        shows = ForceSample.STATUS_STUCK
        if fault == "force_rail":
            shows |= ForceSample.STATUS_SHUNT
        return next((t for t, st, _ in rec.force if t >= onset and st & shows), None)
    if fault == "gain_error":
        return next(
            (t for t, st, _ in rec.force if t >= onset and st & ForceSample.STATUS_SHUNT), None
        )
    if fault == "second_sampler":
        return next((t for t, _, sid in rec.force if t >= onset and sid != ours), None)
    if fault == "arm_fault":
        return next(
            (m.utime * 1e-6 for m in rec.arm_states if m.utime * 1e-6 >= onset and m.fault), None
        )
    if fault == "arm_state_frozen":
        prev = None
        for m in rec.arm_states:
            t = m.utime * 1e-6
            if prev is not None and t >= onset:
                moving = max(abs(v) for v in prev.tip_velocity_mm_s) > 0
                if moving and list(m.tip_mm) == list(prev.tip_mm):
                    return t
            prev = m
        return None
    return None


def summarise(results: list[RunResult], cfg: WorkflowConfig | None = None) -> list[dict[str, Any]]:
    """One row per fault: runs, all safe, delays (p50, max), peak force, what bounds it."""
    cfg = cfg or WorkflowConfig()
    rows = []
    for fault in dict.fromkeys(r.fault for r in results):
        rs = [r for r in results if r.fault == fault]
        delays = [r.delay_s for r in rs if r.delay_s is not None]
        onset_delays = [r.onset_delay_s for r in rs if r.onset_delay_s is not None]
        press_peak = max((r.true_peak_n for r in rs if r.phase in PRESS_PHASES), default=0.0)
        rows.append(
            {
                "fault": fault,
                "runs": len(rs),
                "safe": int(sum(bool(r.safe(cfg)) for r in rs)),
                "tripped": int(sum(r.tripped for r in rs)),
                "detectable": DETECTABLE.get(fault, ""),
                "delay_p50_ms": _ms(np.median(delays)) if delays else None,
                "delay_max_ms": _ms(max(delays)) if delays else None,
                "onset_to_stop_p50_ms": _ms(np.median(onset_delays)) if onset_delays else None,
                "onset_to_stop_max_ms": _ms(max(onset_delays)) if onset_delays else None,
                "peak_n_max": round(float(max(r.true_peak_n for r in rs)), 3),
                "press_peak_n_max": round(float(press_peak), 3),
            }
        )
    return rows


def _ms(s: float) -> float:
    return round(float(s) * 1e3, 1)


def append_result(path: Path, result: RunResult) -> None:
    """One run's result as a line of JSON at the end of ``path`` (the matrix's record: a killed
    matrix loses no finished run)."""
    with path.open("a", encoding="utf-8") as f:
        f.write(json.dumps(result.to_dict()) + "\n")


def load_results(path: Path) -> list[RunResult]:
    """The runs recorded in ``path`` by append_result (none if it does not exist)."""
    if not path.exists():
        return []
    names = {f.name for f in fields(RunResult)}
    out = []
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.strip():
            d = json.loads(line)
            out.append(RunResult(**{k: v for k, v in d.items() if k in names}))
    return out
