"""What a trial did, from its record: the phase timeline, the paper's Table-1 figures, and the
``--json`` summary object."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ards.report.record import TrialRecord
from ards.workflow.machine import OUTCOME, STOPPED, Phase

RESULT_NAMES = {0: "pending", 1: "detachable", 2: "non_detachable"}
# What the summary keeps of each press (presses.json in the report has the samples too).
PRESS_KEYS = (
    "round",
    "point",
    "angle_deg",
    "result",
    "rule",
    "reason",
    "peak_force_n",
    "k_tip_n_mm",
    "k_tip_sd_n_mm",
    "c_flap_mm_n",
    "c_flap_sd_mm_n",
    "confidence",
    "stiffness_state",
    "decided_by",
    "decision",
)


def press_summary(press: dict[str, Any]) -> dict[str, Any]:
    return {k: press[k] for k in PRESS_KEYS if k in press}


@dataclass
class PhaseSpan:
    phase: str
    start_s: float  # from the trial's start
    end_s: float
    message: str

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


@dataclass
class PalpationRound:
    round: int
    start_s: float
    results: list[str]  # per strategic point

    @property
    def detachable(self) -> int:
        return sum(r == "detachable" for r in self.results)


@dataclass
class TrialSummary:
    scenario: str
    seed: int
    outcome: str  # done, stopped_for_manual_check, aborted (or "unfinished")
    successful: bool | None  # the scorer's verdict (None without one)
    detachable: bool | None
    total_time_s: float
    palpation_time_s: float
    palpation_share: float
    palpation_rounds: int
    repeat_drilling_rounds: int
    drilling_cycles: int
    average_completion: float
    max_force_n: float
    max_palpation_force_n: float
    wall_time_s: float
    message: str
    case: int | None = None
    # The highest reading in the baseline, where the tip touches the shell only to find it.
    max_touch_force_n: float = 0.0
    timeline: list[PhaseSpan] = field(default_factory=list)
    palpation: list[PalpationRound] = field(default_factory=list)
    # Per press (the supervisor's record, without its samples): round, point, result, the rule
    # that decided, the peak force and the fitted stiffness (PRESS_KEYS).
    presses: list[dict[str, Any]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["timeline"] = [{**asdict(s), "duration_s": round(s.duration_s, 3)} for s in self.timeline]
        d["palpation"] = [{**asdict(r), "detachable": r.detachable} for r in self.palpation]
        return d


def timeline(rec: TrialRecord) -> tuple[list[PhaseSpan], float, float]:
    """Phase spans from the WORKFLOW messages; returns (spans, t_start, t_end) in log time.

    The trial starts at the first message out of IDLE and ends when it first reaches a stopped
    phase (done, exception, aborted); a log that ends earlier ends the last span there."""
    msgs = [m for m in rec.workflow if m.phase != Phase.IDLE]
    if not msgs:
        return [], 0.0, 0.0
    t0 = msgs[0].utime / 1e6
    spans: list[PhaseSpan] = []
    cur = None
    t_end = msgs[-1].utime / 1e6
    for m in msgs:
        t = m.utime / 1e6
        if cur is None or m.phase != cur[0]:
            if cur is not None:
                spans.append(PhaseSpan(Phase(cur[0]).name.lower(), cur[1] - t0, t - t0, cur[2]))
            cur = (m.phase, t, m.message)
            if Phase(m.phase) in STOPPED:
                t_end = t
                break
    assert cur is not None
    spans.append(PhaseSpan(Phase(cur[0]).name.lower(), cur[1] - t0, t_end - t0, cur[2]))
    return spans, t0, t_end


def palpation_rounds(rec: TrialRecord, t0: float) -> list[PalpationRound]:
    rounds: dict[int, PalpationRound] = {}
    for m in rec.workflow:
        if m.phase == Phase.PALPATION and m.palpation_round > 0:
            r = rounds.setdefault(
                m.palpation_round, PalpationRound(m.palpation_round, m.utime / 1e6 - t0, [])
            )
            r.results = [RESULT_NAMES.get(int(v), str(v)) for v in m.palpation_result]
    return [rounds[k] for k in sorted(rounds)]


def summarise(
    rec: TrialRecord,
    *,
    scenario: str = "",
    seed: int = 0,
    verdict: dict[str, Any] | None = None,
    wall_time_s: float = 0.0,
    extra: dict[str, Any] | None = None,
    presses: list[dict[str, Any]] | None = None,
) -> TrialSummary:
    spans, t0, t1 = timeline(rec)
    last = rec.workflow[-1] if rec.workflow else None
    phase = Phase(last.phase) if last is not None else Phase.IDLE
    stopped = [s for s in spans if Phase[s.phase.upper()] in STOPPED]
    outcome = OUTCOME[Phase[stopped[0].phase.upper()]] if stopped else "unfinished"
    palp = sum(s.duration_s for s in spans if s.phase == "palpation")
    total = t1 - t0
    in_trial = (rec.force_t >= t0) & (rec.force_t <= t1) if total > 0 else rec.force_t >= 0
    f = np.abs(rec.force_n[in_trial])
    in_palp = np.zeros(rec.force_t.shape, dtype=bool)
    for s in spans:
        if s.phase == "palpation":
            in_palp |= (rec.force_t >= t0 + s.start_s) & (rec.force_t < t0 + s.end_s)
    fp = np.abs(rec.force_n[in_palp])
    in_base = np.zeros(rec.force_t.shape, dtype=bool)
    for s in spans:
        if s.phase == "baseline":
            in_base |= (rec.force_t >= t0 + s.start_s) & (rec.force_t < t0 + s.end_s)
    fb = np.abs(rec.force_n[in_base])
    v = verdict or {}
    end_msg = stopped[0].message if stopped else (last.message if last is not None else "")
    return TrialSummary(
        scenario=scenario,
        seed=seed,
        outcome=outcome,
        successful=v.get("successful"),
        detachable=v.get("detachable"),
        case=v.get("case"),
        total_time_s=round(total, 3),
        palpation_time_s=round(palp, 3),
        palpation_share=round(palp / total, 4) if total > 0 else 0.0,
        palpation_rounds=max((m.palpation_round for m in rec.workflow), default=0),
        repeat_drilling_rounds=max((m.repeat_round for m in rec.workflow), default=0),
        drilling_cycles=max((m.cycle for m in rec.workflow), default=0),
        average_completion=float(last.average_completion) if last is not None else 0.0,
        max_force_n=round(float(f.max()), 4) if f.size else 0.0,
        max_palpation_force_n=round(float(fp.max()), 4) if fp.size else 0.0,
        max_touch_force_n=round(float(fb.max()), 4) if fb.size else 0.0,
        wall_time_s=round(wall_time_s, 3),
        message=end_msg if phase is not None else "",
        timeline=spans,
        palpation=palpation_rounds(rec, t0),
        presses=[press_summary(p) for p in presses or []],
        extra=dict(extra or {}),
    )


def _strategy(d: dict[str, Any]) -> str | None:
    """The palpation rule of a trial's ``--json`` object or its summary.json."""
    v = d.get("strategy") or (d.get("extra") or {}).get("strategy")
    return str(v) if v else None


def summary_from_dict(d: dict[str, Any]) -> TrialSummary:
    """A TrialSummary back from its ``to_dict()`` or a trial's ``--json`` object (the fields a
    campaign table needs; the timeline and palpation rounds are kept if present)."""
    return TrialSummary(
        scenario=d.get("scenario", ""),
        seed=int(d.get("seed", 0)),
        outcome=d.get("outcome") or "unfinished",
        successful=d.get("successful"),
        detachable=d.get("detachable"),
        total_time_s=float(d.get("total_time_s", 0.0)),
        palpation_time_s=float(d.get("palpation_time_s", 0.0)),
        palpation_share=float(d.get("palpation_share", 0.0)),
        palpation_rounds=int(d.get("palpation_rounds", 0)),
        repeat_drilling_rounds=int(d.get("repeat_drilling_rounds", 0)),
        drilling_cycles=int(d.get("drilling_cycles", 0)),
        average_completion=float(d.get("average_completion", 0.0)),
        max_force_n=float(d.get("max_force_n", 0.0)),
        max_palpation_force_n=float(d.get("max_palpation_force_n", 0.0)),
        max_touch_force_n=float(d.get("max_touch_force_n", 0.0)),
        wall_time_s=float(d.get("wall_time_s", 0.0)),
        message=d.get("message", ""),
        case=d.get("case"),
        presses=[press_summary(p) for p in d.get("presses") or []],
        extra={"strategy": strategy} if (strategy := _strategy(d)) else {},
    )
