"""The pure transition function, over every phase and every event."""

from __future__ import annotations

from dataclasses import replace

import pytest
from ards.workflow.machine import (
    Event,
    EventKind,
    Phase,
    Rules,
    WorkflowState,
    transition,
)

P = Phase
K = EventKind
R = Rules()

# A representative event of each kind (the gate-dependent ones below the gate / below 3 of 4).
EVENTS = {
    K.START: Event(K.START),
    K.BASELINE_DONE: Event(K.BASELINE_DONE),
    K.CYCLE_DONE: Event(K.CYCLE_DONE, average=0.5),
    K.PALPATION_DONE: Event(K.PALPATION_DONE, detachable=1),
    K.SIGNIFICANT_DEFLECTION: Event(K.SIGNIFICANT_DEFLECTION, reason="crack"),
    K.SAFETY_TRIP: Event(K.SAFETY_TRIP, reason="no FORCE sample for 23 ms"),
    K.LIMIT: Event(K.LIMIT, reason="trial time cap"),
    K.PAUSE: Event(K.PAUSE),
    K.RESUME: Event(K.RESUME),
    K.STOP: Event(K.STOP),
    K.ACKNOWLEDGE: Event(K.ACKNOWLEDGE),
}

# Expected next phase for every (phase, event); None = unchanged state.
A, X = P.ABORTED, None
EXPECTED: dict[Phase, dict[EventKind, Phase | None]] = {
    P.IDLE: {K.START: P.BASELINE, K.STOP: A},
    P.BASELINE: {
        K.BASELINE_DONE: P.DRILLING,
        K.SAFETY_TRIP: A,
        K.LIMIT: A,
        K.PAUSE: P.PAUSED,
        K.STOP: A,
    },
    P.DRILLING: {
        K.CYCLE_DONE: P.DRILLING,
        K.SIGNIFICANT_DEFLECTION: P.EXCEPTION,
        K.SAFETY_TRIP: A,
        K.LIMIT: A,
        K.PAUSE: P.PAUSED,
        K.STOP: A,
    },
    P.PALPATION: {
        K.PALPATION_DONE: P.REPEAT_DRILLING,
        K.SAFETY_TRIP: A,
        K.LIMIT: A,
        K.PAUSE: P.PAUSED,
        K.STOP: A,
    },
    P.REPEAT_DRILLING: {
        K.CYCLE_DONE: P.REPEAT_DRILLING,
        K.SIGNIFICANT_DEFLECTION: P.EXCEPTION,
        K.SAFETY_TRIP: A,
        K.LIMIT: A,
        K.PAUSE: P.PAUSED,
        K.STOP: A,
    },
    P.DONE: {},
    P.EXCEPTION: {K.ACKNOWLEDGE: P.DRILLING},
    P.ABORTED: {},
    P.PAUSED: {K.RESUME: P.DRILLING, K.SAFETY_TRIP: A, K.LIMIT: A, K.STOP: A},
}


def state_in(phase: Phase) -> WorkflowState:
    s = WorkflowState(phase=phase, cycle=3, average=0.5, palpation_round=1, repeat_left=5)
    if phase in (P.PAUSED, P.EXCEPTION):
        s = replace(s, resume_to=P.DRILLING)
    return s


@pytest.mark.parametrize("phase", list(P))
@pytest.mark.parametrize("kind", list(K))
def test_every_phase_and_event(phase: Phase, kind: EventKind) -> None:
    assert set(EXPECTED) == set(P)
    s = state_in(phase)
    out = transition(s, EVENTS[kind], R)
    want = EXPECTED[phase].get(kind, X)
    if want is None:
        assert out == s, f"{phase.name} + {kind.name} should be ignored"
    else:
        assert out.phase is want
    # pure: the same inputs give the same output, and the input is untouched
    assert transition(s, EVENTS[kind], R) == out
    assert s == state_in(phase)


def test_gate_sends_drilling_to_palpation_at_or_above_80_percent() -> None:
    s = WorkflowState(phase=P.DRILLING)
    below = transition(s, Event(K.CYCLE_DONE, average=0.799), R)
    assert below.phase is P.DRILLING and below.cycle == 1 and below.average == 0.799
    at = transition(s, Event(K.CYCLE_DONE, average=0.80), R)
    assert at.phase is P.PALPATION and at.palpation_round == 1
    assert transition(s, Event(K.CYCLE_DONE, average=0.81), Rules(completion_gate=0.9)).phase is (
        P.DRILLING
    )


def test_baseline_goes_to_palpation_when_rated_complete_before_drilling() -> None:
    s = WorkflowState(phase=P.BASELINE)
    assert transition(s, Event(K.BASELINE_DONE), R).phase is P.DRILLING
    low = transition(s, Event(K.BASELINE_DONE, average=0.1), R)
    assert low.phase is P.DRILLING and low.average == 0.1
    pre = transition(s, Event(K.BASELINE_DONE, average=0.86), R)
    assert pre.phase is P.PALPATION and pre.palpation_round == 1 and pre.cycle == 0


def test_three_of_four_detachable_is_done_otherwise_ten_repeat_cycles() -> None:
    s = WorkflowState(phase=P.PALPATION, palpation_round=1)
    done = transition(s, Event(K.PALPATION_DONE, detachable=3), R)
    assert done.phase is P.DONE and done.outcome == "done" and done.last_detachable == 3
    again = transition(s, Event(K.PALPATION_DONE, detachable=2), R)
    assert again.phase is P.REPEAT_DRILLING and again.repeat_left == 10 and again.repeat_round == 1
    # ten cycles, recognition suspended (the average is not touched), then palpation again
    cur = replace(again, average=0.83)
    for i in range(10):
        assert cur.phase is P.REPEAT_DRILLING, i
        cur = transition(cur, Event(K.CYCLE_DONE, average=None), R)
    assert cur.phase is P.PALPATION and cur.palpation_round == 2 and cur.average == 0.83
    assert cur.cycle == 10


def test_caps_abort() -> None:
    r = Rules(max_drilling_cycles=5, max_palpation_rounds=2)
    s = WorkflowState(phase=P.DRILLING, cycle=4)
    capped = transition(s, Event(K.CYCLE_DONE, average=0.3), r)
    assert capped.phase is P.ABORTED and "cycle cap" in capped.message
    s = WorkflowState(phase=P.PALPATION, palpation_round=2)
    out = transition(s, Event(K.PALPATION_DONE, detachable=0), r)
    assert out.phase is P.ABORTED and out.outcome == "aborted"
    rep = WorkflowState(phase=P.REPEAT_DRILLING, cycle=4, repeat_left=3)
    assert transition(rep, Event(K.CYCLE_DONE), r).phase is P.ABORTED


def test_exception_and_pause_return_to_the_interrupted_phase() -> None:
    s = WorkflowState(phase=P.REPEAT_DRILLING, repeat_left=4)
    exc = transition(s, Event(K.SIGNIFICANT_DEFLECTION, reason="dD 0.3 mm"), R)
    assert exc.phase is P.EXCEPTION and exc.outcome == "stopped_for_manual_check"
    assert exc.message == "dD 0.3 mm"
    assert transition(exc, Event(K.STOP), R) == exc  # already stopped for the check
    assert transition(exc, Event(K.ACKNOWLEDGE), R).phase is P.REPEAT_DRILLING
    paused = transition(WorkflowState(phase=P.PALPATION), Event(K.PAUSE), R)
    assert paused.phase is P.PAUSED and paused.resume_to is P.PALPATION
    assert transition(paused, Event(K.RESUME), R).phase is P.PALPATION
    assert transition(paused, Event(K.PAUSE), R) == paused


def test_abort_carries_the_reason() -> None:
    s = WorkflowState(phase=P.PALPATION)
    out = transition(s, Event(K.SAFETY_TRIP, reason="arm fault 2: drive"), R)
    assert out.phase is P.ABORTED and out.message == "arm fault 2: drive"
