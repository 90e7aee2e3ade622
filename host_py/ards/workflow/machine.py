"""The workflow's phases and its pure transition function.

``transition(state, event, rules) -> state`` has no side effects and reads no clock: the
supervisor turns messages into events, feeds them here, and acts on the phase it gets back
(entering a phase starts that phase's activity; leaving an active phase for a stopped one
retracts the arm). An event that does not apply in a phase leaves the state unchanged.

    IDLE --start--> BASELINE --baseline_done--> DRILLING --cycle_done(avg >= gate)--> PALPATION
    BASELINE --baseline_done(rated >= gate before drilling: a pre-drilled specimen)--> PALPATION
    DRILLING --cycle_done(avg < gate)--> DRILLING (next cycle, re-planned)
    PALPATION --palpation_done(>= min detachable)--> DONE
    PALPATION --palpation_done(fewer)--> REPEAT_DRILLING (repeat_cycles cycles) --> PALPATION
    DRILLING | REPEAT_DRILLING --significant_deflection--> EXCEPTION (stopped for a manual check)
    EXCEPTION --acknowledge--> the drilling phase it interrupted
    any active phase --pause--> PAUSED --resume--> that phase (its activity restarts)
    any active or paused phase --safety_trip | limit | stop--> ABORTED
    cycle or palpation-round cap reached --> ABORTED
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import Enum

# workflow_state_t.PHASE_*, generated from lcm_types/workflow_state_t.lcm at build time.
from ards_msgs.enums import WorkflowStatePhase as Phase

__all__ = [
    "ACTIVE",
    "DRILLING_PHASES",
    "OUTCOME",
    "STOPPED",
    "Event",
    "EventKind",
    "Phase",
    "Rules",
    "WorkflowState",
    "transition",
]


ACTIVE = frozenset({Phase.BASELINE, Phase.DRILLING, Phase.PALPATION, Phase.REPEAT_DRILLING})
DRILLING_PHASES = frozenset({Phase.DRILLING, Phase.REPEAT_DRILLING})
# Phases in which a trial has ended (EXCEPTION can be resumed by an operator's acknowledgement).
STOPPED = frozenset({Phase.DONE, Phase.EXCEPTION, Phase.ABORTED})

OUTCOME = {
    Phase.DONE: "done",
    Phase.EXCEPTION: "stopped_for_manual_check",
    Phase.ABORTED: "aborted",
}


class EventKind(Enum):
    START = "start"
    BASELINE_DONE = "baseline_done"  # average: the specimen's rating before drilling, if any
    CYCLE_DONE = "cycle_done"  # average: the completion after a rated cycle
    PALPATION_DONE = "palpation_done"  # detachable: points judged detachable this round
    SIGNIFICANT_DEFLECTION = "significant_deflection"
    SAFETY_TRIP = "safety_trip"  # reason
    LIMIT = "limit"  # the trial's time cap; reason
    PAUSE = "pause"
    RESUME = "resume"
    STOP = "stop"
    ACKNOWLEDGE = "acknowledge"


@dataclass(frozen=True)
class Event:
    kind: EventKind
    average: float | None = None  # CYCLE_DONE, BASELINE_DONE: None when nothing was rated
    detachable: int = 0
    reason: str = ""


@dataclass(frozen=True)
class Rules:
    completion_gate: float = 0.80
    repeat_cycles: int = 10
    num_palpation_points: int = 4
    min_detachable: int = 3
    max_drilling_cycles: int = 200
    max_palpation_rounds: int = 8


@dataclass(frozen=True)
class WorkflowState:
    phase: Phase = Phase.IDLE
    cycle: int = 0  # drilling cycles done (repeat cycles included)
    average: float = 0.0  # latest average completion
    palpation_round: int = 0  # rounds started
    repeat_round: int = 0  # repeat-drilling rounds started
    repeat_left: int = 0  # cycles left in the current repeat round
    last_detachable: int = -1  # detachable points in the last finished round (-1: none yet)
    resume_to: Phase | None = None  # PAUSED / EXCEPTION: the phase to go back to
    message: str = ""

    @property
    def outcome(self) -> str | None:
        return OUTCOME.get(self.phase)


def _abort(s: WorkflowState, why: str) -> WorkflowState:
    return replace(s, phase=Phase.ABORTED, resume_to=None, message=why)


def _to_palpation(s: WorkflowState, why: str) -> WorkflowState:
    return replace(s, phase=Phase.PALPATION, palpation_round=s.palpation_round + 1, message=why)


def _cycle_done(s: WorkflowState, e: Event, r: Rules) -> WorkflowState:
    cycle = s.cycle + 1
    if s.phase is Phase.DRILLING:
        avg = s.average if e.average is None else e.average
        s = replace(s, cycle=cycle, average=avg)
        if avg >= r.completion_gate:
            return _to_palpation(
                s, f"cycle {cycle}: average completion {avg:.0%} >= {r.completion_gate:.0%}"
            )
        if cycle >= r.max_drilling_cycles:
            return _abort(s, f"cycle cap reached ({r.max_drilling_cycles} cycles)")
        return replace(s, message=f"cycle {cycle}: average completion {avg:.0%}, drilling on")
    left = s.repeat_left - 1
    s = replace(s, cycle=cycle, repeat_left=left)
    if left <= 0:
        return _to_palpation(s, f"repeat drilling round {s.repeat_round} finished")
    if cycle >= r.max_drilling_cycles:
        return _abort(s, f"cycle cap reached ({r.max_drilling_cycles} cycles)")
    return replace(s, message=f"repeat drilling: {left} cycle(s) left")


def _palpation_done(s: WorkflowState, e: Event, r: Rules) -> WorkflowState:
    n = e.detachable
    s = replace(s, last_detachable=n)
    verdict = f"{n} of {r.num_palpation_points} points detachable"
    if n >= r.min_detachable:
        return replace(s, phase=Phase.DONE, message=f"{verdict}: the flap is detachable")
    if s.palpation_round >= r.max_palpation_rounds:
        return _abort(s, f"{verdict}; palpation round cap reached ({r.max_palpation_rounds})")
    return replace(
        s,
        phase=Phase.REPEAT_DRILLING,
        repeat_round=s.repeat_round + 1,
        repeat_left=r.repeat_cycles,
        message=f"{verdict}: repeat drilling {r.repeat_cycles} cycles",
    )


def transition(s: WorkflowState, e: Event, r: Rules) -> WorkflowState:
    """The next state. Pure: the same (state, event, rules) always gives the same state."""
    k = e.kind
    p = s.phase
    if p in (Phase.DONE, Phase.ABORTED):
        return s
    if p is Phase.EXCEPTION:
        if k is EventKind.ACKNOWLEDGE and s.resume_to is not None:
            return replace(s, phase=s.resume_to, resume_to=None, message="acknowledged: resuming")
        return s
    if p is Phase.IDLE:
        if k is EventKind.START:
            return replace(s, phase=Phase.BASELINE, message="baseline: vision and surface")
        if k is EventKind.STOP:
            return _abort(s, "stopped by the operator before the start")
        return s
    if p is Phase.PAUSED:
        if k is EventKind.RESUME and s.resume_to is not None:
            return replace(s, phase=s.resume_to, resume_to=None, message="resumed")
        if k in (EventKind.SAFETY_TRIP, EventKind.LIMIT):
            return _abort(s, e.reason)
        if k is EventKind.STOP:
            return _abort(s, "stopped by the operator")
        return s
    # An active phase.
    if k in (EventKind.SAFETY_TRIP, EventKind.LIMIT):
        return _abort(s, e.reason)
    if k is EventKind.STOP:
        return _abort(s, "stopped by the operator")
    if k is EventKind.PAUSE:
        return replace(s, phase=Phase.PAUSED, resume_to=p, message="paused by the operator")
    if p is Phase.BASELINE and k is EventKind.BASELINE_DONE:
        if e.average is not None:  # the specimen was rated before the first cycle
            s = replace(s, average=e.average)
            if e.average >= r.completion_gate:
                return _to_palpation(
                    s, f"rated {e.average:.0%} before drilling (>= {r.completion_gate:.0%})"
                )
        return replace(s, phase=Phase.DRILLING, message="drilling")
    if p in DRILLING_PHASES:
        if k is EventKind.CYCLE_DONE:
            return _cycle_done(s, e, r)
        if k is EventKind.SIGNIFICANT_DEFLECTION:
            return replace(
                s,
                phase=Phase.EXCEPTION,
                resume_to=p,
                message=e.reason or "significant deflection while drilling: manual check",
            )
    if p is Phase.PALPATION and k is EventKind.PALPATION_DONE:
        return _palpation_done(s, e, r)
    return s
