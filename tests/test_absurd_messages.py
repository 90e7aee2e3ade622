"""No message can kill a process or move the arm: absurd content on every channel the supervisor
(FORCE, DEFLECTION, ARM_STATE, SUPERVISOR_COMMAND), the sampler (SAMPLER_COMMAND) and the vision
service (VISION_COMMAND) read, over a memq:// Bus to the real objects; and the last resort (a
handler that raises anyway) in each process's real-time loop.

The absurd messages are well formed (they encode and decode): a plausible message of the
channel, taken from the stream itself, with one to three fields replaced by NaN, infinities,
huge or negative numbers, any value of an enum's integer type, or very long strings.
"""

from __future__ import annotations

import copy
import logging
import math
import multiprocessing as mp
import time
import traceback
from collections.abc import Callable
from functools import cache
from typing import Any

import pytest
from ards import channels, validate
from ards.channels import message_class
from ards.lcm_bus import Bus
from ards.rig.supervisor_process import run_supervisor
from ards.rig.vision_process import run_vision
from ards.sampler import Sampler, SamplerConfig
from ards.sampler.factory import SimOptions, build_source
from ards.services.vision import VisionService
from ards.workflow import Phase
from ards.workflow.machine import STOPPED
from fake_clock import FakeClock
from hypothesis import HealthCheck, example, given, note, settings
from hypothesis import strategies as st
from workflow_fakes import ArmCommand, FakeEgg, FakeRig

SupervisorCommand = message_class("supervisor_command_t")
SamplerCommand = message_class("sampler_command_t")
VisionCommand = message_class("vision_command_t")

# Deterministic and quick: a fixed example sequence, no example database.
FEW = settings(
    max_examples=12,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
SOME = settings(FEW, max_examples=20)

SAFE_MODES = {ArmCommand.MODE_STOP, ArmCommand.MODE_RETRACT, ArmCommand.MODE_HOLD}
INT_RANGES = {
    "int8_t": (-(2**7), 2**7 - 1),
    "int16_t": (-(2**15), 2**15 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
}
LONG = 70_000


# --- absurd messages, for any LCM type, from its generated class's field list -----------------
def absurd_value(typename: str) -> st.SearchStrategy[Any]:
    if typename == "double":
        edges = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e12, -1.0]
        return st.one_of(st.sampled_from(edges), st.floats())
    if typename == "float":
        edges = [math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, -1.0]
        return st.one_of(st.sampled_from(edges), st.floats(width=32))
    if typename in INT_RANGES:
        lo, hi = INT_RANGES[typename]
        # the extremes, any value, and small ones: an enum's known values and its neighbours
        edges = st.sampled_from([lo, hi, -1, lo + 1, hi - 1])
        return st.one_of(edges, st.integers(-2, 9), st.integers(lo, hi))
    if typename == "boolean":
        return st.booleans()
    if typename == "byte":
        return st.integers(0, 255)
    if typename == "string":
        long = ["x" * LONG, "\u00e9" * (LONG // 2), "%s%d{}" * 1000, "\n" * LONG]
        return st.one_of(st.sampled_from(long), st.text(max_size=40))
    raise AssertionError(f"no absurd values for LCM type {typename}")


@st.composite
def absurd(draw: st.DrawFn, base: Any) -> Any:
    """``base`` with one or two of its fields (or array elements) made absurd."""
    msg = copy.deepcopy(base)
    cls = type(msg)
    fields = list(zip(cls.__slots__, cls.__typenames__, cls.__dimensions__, strict=True))
    for name, typename, dims in draw(st.lists(st.sampled_from(fields), min_size=1, max_size=2)):
        value = draw(absurd_value(typename))
        if dims is None:
            setattr(msg, name, value)
        else:
            assert all(isinstance(d, int) for d in dims), f"{name}: variable-length array"
            arr = list(getattr(msg, name))  # a decoded message holds tuples
            arr[draw(st.integers(0, len(arr) - 1))] = value
            setattr(msg, name, arr)
    return msg


@st.composite
def anything(draw: st.DrawFn, type_name: str) -> Any:
    """A message of ``type_name`` (its zero values, a command 1) with any of its fields absurd."""
    msg = message_class(type_name)()
    if hasattr(msg, "command"):
        msg.command = 1
    for name, typename, dims in zip(
        msg.__slots__, msg.__typenames__, msg.__dimensions__, strict=True
    ):
        if draw(st.booleans()):
            value = absurd_value(typename)
            setattr(
                msg, name, draw(value) if dims is None else [draw(value) for _ in range(dims[0])]
            )
    return msg


def finite_within(values: Any, bound: float) -> bool:
    return all(math.isfinite(v) and abs(v) <= bound for v in values)


# Per check: the message type, and what an accepted message guarantees its consumer.
ACCEPTED_MEANS = {
    validate.force_sample: (
        "force_sample_t",
        lambda m: (
            finite_within([m.force_n], validate.MAX_ABS_FORCE_N)
            and min(m.seq, m.utime, m.utime_sample) >= 0
            and m.status & ~sum(validate.constants("force_sample_t", "STATUS_")) == 0
        ),
    ),
    validate.arm_state: (
        "arm_state_t",
        lambda m: (
            finite_within(m.tip_mm, validate.MAX_ABS_MM)
            and finite_within(m.tip_velocity_mm_s, validate.MAX_ABS_MM_S)
            and 0 <= m.mode <= 4
            and len(m.fault_message) < 2 * validate.MAX_TEXT
        ),
    ),
    validate.deflection: (
        "deflection_t",
        lambda m: (
            m.state in (0, 1, 2)
            and min(m.frame_seq, m.inner_px, m.outer_px, m.utime_frame) >= 0
            and (m.state == 2 or finite_within([m.d_mean_mm], validate.MAX_ABS_MM))
        ),
    ),
    validate.supervisor_command: (
        "supervisor_command_t",
        lambda m: 1 <= m.command <= 5 and len(m.arg) < 2 * validate.MAX_TEXT,
    ),
    validate.sampler_command: (
        "sampler_command_t",
        lambda m: (
            1 <= m.command <= 5
            and (m.command != 4 or 0 < m.arg < math.inf)
            and (m.command != 5 or m.arg in (0.0, 1.0))
        ),
    ),
    validate.vision_command: ("vision_command_t", lambda m: 1 <= m.command <= 3),
}


@pytest.mark.parametrize("check", ACCEPTED_MEANS, ids=lambda f: f.__name__)
def test_the_checks_never_raise_and_accept_only_what_the_consumers_rely_on(check: Any) -> None:
    type_name, guarantee = ACCEPTED_MEANS[check]

    @settings(FEW, max_examples=40)
    @given(anything(type_name))
    def run(msg: Any) -> None:
        reason = check(msg)
        assert reason is None or (isinstance(reason, str) and len(reason) < 300)
        if reason is None:
            assert guarantee(msg)
        accepted.append(reason is None)

    accepted: list[bool] = []
    run()
    assert any(accepted) and not all(accepted)  # both verdicts were tried


def test_absurd_messages_encode_so_they_reach_the_handlers() -> None:
    """The generator's messages are well formed: each one survives an encode and a decode."""
    base = message_class("arm_state_t")()

    @settings(FEW, max_examples=30)
    @given(absurd(base))
    def check(msg: Any) -> None:
        back = type(msg).decode(msg.encode())
        assert back.fault_message == msg.fault_message and back.mode == msg.mode

    check()


# --- the supervisor -----------------------------------------------------------------------------
class Recorder:
    """The latest message of each stream the supervisor reads: the bases of the absurd ones."""

    def __init__(self, bus: Bus) -> None:
        self.latest: dict[str, Any] = {}
        for ch in (channels.FORCE, channels.ARM_STATE, channels.DEFLECTION):
            bus.subscribe(ch, lambda m, ch=ch: self.latest.__setitem__(ch, m))


def rig_at(state: str) -> tuple[FakeRig, Recorder]:
    """A fake rig whose supervisor is idle (streams flowing), moving the arm at the start of the
    baseline (watchdogs armed), or in the middle of a palpation press (descending)."""
    # 4 ms ticks (FORCE still at 128 Hz): the press comes in half the time.
    rig = FakeRig(egg=FakeEgg(initial_fraction=1.0), dt=0.004)
    rec = Recorder(rig.bus)
    if state == "idle":
        rig.run(0.05)
        return rig, rec
    rig.sup.start()
    if state == "moving":
        rig.run(1.0, until=lambda: rig.sup.safety.armed and rig.arm.moving)
        rig.run(0.02)
    else:
        speed = rig.cfg.palpation.speed_mm_s

        def pressing() -> bool:
            last = rig.sup.arm.last
            return (
                rig.sup.phase is Phase.PALPATION
                and last is not None
                and last.mode == ArmCommand.MODE_MOVE_TO
                and abs(last.max_speed_mm_s - speed) < 1e-12
            )

        rig.run(120.0, until=pressing)
        # In contact and pressing, the flap deflecting (not yet by the 0.12 mm that ends it)
        rig.run(10.0, until=lambda: rig.force_n > 0.06)
        assert pressing() and rig.sup.deflection.state == 0, "not in the middle of a press"
    assert rig.arm.moving, f"{state}: the arm should be moving"
    assert not rig.bus.stats.handler_errors
    return rig, rec


@cache
def snapshot(state: str) -> tuple[FakeRig, Recorder]:
    """``rig_at(state)``, built once: the examples run on forked copies of it (``forked``)."""
    return rig_at(state)


def forked(state: str, example: Callable[[FakeRig, Recorder], None]) -> None:
    """Run ``example`` on a copy of the snapshot ``state`` in a forked child (copy-on-write: the
    rig, its supervisor's running activity and its bus are the same in every example, and cost
    one fork instead of a rig run to that state); its failure is raised here."""
    rig, rec = snapshot(state)
    ctx = mp.get_context("fork")
    answer, reply = ctx.Pipe(duplex=False)

    def child() -> None:
        try:
            example(rig, rec)
            reply.send("")
        except BaseException:
            reply.send(traceback.format_exc())

    proc = ctx.Process(target=child, daemon=True)
    proc.start()
    failure = answer.recv() if answer.poll(120.0) else "the forked example did not answer"
    proc.join()
    if failure:
        raise AssertionError(failure)


def describe(msg: Any) -> str:
    """The fields of a message, long strings shortened (LCM classes have no repr)."""
    parts = []
    for name in type(msg).__slots__:
        v = getattr(msg, name)
        parts.append(f"{name}={v[:20] + '...' if isinstance(v, str) and len(v) > 20 else v!r}")
    return f"{type(msg).__name__}({', '.join(parts)})"


def deliver_to_supervisor(rig: FakeRig, channel: str, msg: Any) -> None:
    """Publish ``msg``, let the supervisor handle it and step, and check that it neither raised
    nor moved the arm, and ended unchanged or stopped; then the rig runs on."""
    before = rig.sup.phase
    seq0 = rig.sup.arm.seq
    n0 = len(rig.arm.commands)
    rig.bus.publish(channel, msg)
    rig.bus.drain()
    rig.sup.step()
    rig.bus.drain()
    assert not rig.bus.stats.handler_errors, "a handler raised"
    new = [c for c in rig.arm.commands[n0:] if c.seq > seq0]  # not the keep-alive re-sends
    starts = (
        channel == channels.SUPERVISOR_COMMAND and msg.command == SupervisorCommand.COMMAND_START
    )
    if starts and before is Phase.IDLE:  # an operator's start, obeyed
        assert rig.sup.phase is Phase.BASELINE
        return
    assert all(c.mode in SAFE_MODES for c in new), [c.mode for c in new]
    after = rig.sup.phase
    assert after is before or after in STOPPED or after is Phase.PAUSED, (before, after)
    if after is not before and before is not Phase.IDLE:  # the arm was the workflow's: retract
        assert new and new[-1].mode == ArmCommand.MODE_RETRACT and not new[-1].spindle_on
    # It goes on: nothing raises later, and a stopped supervisor commands no motion again.
    seq1, n1 = rig.sup.arm.seq, len(rig.arm.commands)
    rig.run(0.05)
    assert not rig.bus.stats.handler_errors
    if rig.sup.phase in STOPPED:
        assert all(c.mode in SAFE_MODES for c in rig.arm.commands[n1:] if c.seq > seq1)


@st.composite
def supervisor_commands(draw: st.DrawFn) -> Any:
    base = SupervisorCommand()
    base.utime = 1_000_000
    base.command = draw(
        st.sampled_from(sorted(validate.constants("supervisor_command_t", "COMMAND_")))
    )
    base.arg = "operator note"
    return draw(absurd(base))


STATES = ["idle", "moving", "press"]
STREAMS = [channels.FORCE, channels.ARM_STATE, channels.DEFLECTION]


@pytest.mark.parametrize("channel", STREAMS)
@pytest.mark.parametrize("state", STATES)
def test_absurd_stream_messages_neither_crash_nor_move_the_arm(state: str, channel: str) -> None:
    base = snapshot(state)[1].latest[channel]  # the stream's latest message at that moment

    @SOME
    @given(absurd(base))
    def check(msg: Any) -> None:
        note(describe(msg))
        forked(state, lambda rig, _rec: deliver_to_supervisor(rig, channel, msg))

    check()


@pytest.mark.parametrize("state", STATES)
def test_absurd_supervisor_commands_neither_crash_nor_move_the_arm(state: str) -> None:
    @SOME
    @given(supervisor_commands())
    def check(msg: Any) -> None:
        note(describe(msg))
        forked(
            state, lambda rig, _rec: deliver_to_supervisor(rig, channels.SUPERVISOR_COMMAND, msg)
        )

    check()


def test_a_refused_force_sample_while_armed_stops_the_arm_and_names_the_field() -> None:
    def case(rig: FakeRig, rec: Recorder) -> None:
        msg = copy.deepcopy(rec.latest[channels.FORCE])
        msg.force_n = math.nan
        deliver_to_supervisor(rig, channels.FORCE, msg)
        assert rig.sup.phase is Phase.ABORTED
        assert "FORCE refused: force_n nan is not finite" in rig.sup.trip_reason
        assert rig.sup.refusals.counts[channels.FORCE] == 1

    forked("press", case)


def test_refused_deflection_frames_are_dropped_and_the_watchdog_sees_the_silence() -> None:
    """During a press only accepted frames feed the DEFLECTION watchdog: absurd ones in place
    of the real ones end the press on that watchdog (no valid DEFLECTION for 0.5 s)."""

    def case(rig: FakeRig, _rec: Recorder) -> None:
        rig.vision_on = False
        frame = message_class("deflection_t")()
        frame.state = 7  # not a state
        frame.d_mean_mm = 0.5
        for _ in range(20):
            rig.bus.publish(channels.DEFLECTION, frame)
            rig.run(0.05)
            if rig.sup.finished:
                break
        assert rig.sup.phase is Phase.ABORTED and "no valid DEFLECTION" in rig.sup.trip_reason
        assert rig.sup.refusals.counts[channels.DEFLECTION] >= 2
        assert not rig.bus.stats.handler_errors

    forked("press", case)


def test_a_long_note_is_clipped_not_refused_so_a_stop_still_stops() -> None:
    def case(rig: FakeRig, _rec: Recorder) -> None:
        cmd = SupervisorCommand()
        cmd.command = SupervisorCommand.COMMAND_STOP
        cmd.arg = "n" * 100_000
        rig.bus.publish(channels.SUPERVISOR_COMMAND, cmd)
        rig.bus.drain()
        assert rig.sup.phase is Phase.ABORTED
        rig.sup.step()
        assert len(rig.published[channels.WORKFLOW][-1].message) < 2 * validate.MAX_TEXT

    forked("moving", case)


def test_a_long_fault_message_trips_but_is_not_republished_whole() -> None:
    """The trip reason goes into every WORKFLOW (10 Hz) and the log: it is clipped."""

    def case(rig: FakeRig, rec: Recorder) -> None:
        state = copy.deepcopy(rec.latest[channels.ARM_STATE])
        state.fault, state.fault_message = 2, "f" * 100_000
        deliver_to_supervisor(rig, channels.ARM_STATE, state)
        assert rig.sup.phase is Phase.ABORTED and rig.sup.trip_reason.startswith("arm fault 2")
        assert len(rig.published[channels.WORKFLOW][-1].message) < 2 * validate.MAX_TEXT

    forked("press", case)


def test_an_impossible_deflection_is_not_taken_as_detachable() -> None:
    """Two frames with |dD| = 1e300 mm (the press needs two detachable frames in a row) were
    judged a detachable point; refused, they decide nothing and the press goes on."""

    def case(rig: FakeRig, rec: Recorder) -> None:
        n0 = len(rig.arm.commands)
        for _ in range(3):  # in a row, no real frame between them
            frame = copy.deepcopy(rec.latest[channels.DEFLECTION])
            frame.utime_frame = int(rig.clock() * 1e6)
            frame.state, frame.d_mean_mm = 1, 1e300
            rig.bus.publish(channels.DEFLECTION, frame)
        rig.bus.drain()
        rig.sup.step()
        rig.bus.drain()
        assert [c.mode for c in rig.arm.commands[n0:]] == [ArmCommand.MODE_MOVE_TO] * (
            len(rig.arm.commands) - n0
        ), "the press was stopped by the absurd frames"
        assert rig.sup.refusals.counts[channels.DEFLECTION] == 3
        rig.run(0.2)
        assert rig.sup.phase is Phase.PALPATION and rig.arm.moving  # still descending

    forked("press", case)


# --- the last resort: a handler that raises anyway ---------------------------------------------
@pytest.mark.handler_errors
def test_a_handler_error_is_logged_counted_and_passed_to_the_hooks(caplog) -> None:
    seen: list[tuple[str, str]] = []
    bus = Bus("memq://", on_handler_error=lambda sub, exc: seen.append((sub.channel, str(exc))))
    got: list[Any] = []

    def handler(msg: Any) -> None:
        got.append(msg)
        if len(got) == 1:
            raise ZeroDivisionError("absurd")

    bus.subscribe(channels.VISION_COMMAND, handler)
    for _ in range(2):
        bus.publish(channels.VISION_COMMAND, VisionCommand())
    with caplog.at_level(logging.ERROR, logger="ards.lcm_bus"):
        assert bus.drain() == 2  # the second message is still handled
    assert len(got) == 2 and seen == [(channels.VISION_COMMAND, "absurd")]
    assert bus.stats.handler_errors[channels.VISION_COMMAND] == 1
    assert any(r.exc_info and r.exc_info[0] is ZeroDivisionError for r in caplog.records)


@pytest.mark.handler_errors
def test_a_supervisor_handler_that_raises_stops_and_retracts_the_arm() -> None:
    forked("press", _raising_force_checks)


def _raising_force_checks(rig: FakeRig, _rec: Recorder) -> None:
    def boom(msg: Any, now: float) -> str | None:
        raise RuntimeError("a bug in the force checks")

    rig.sup.safety.on_force = boom  # type: ignore[method-assign]
    n0, seq0 = len(rig.arm.commands), rig.sup.arm.seq
    rig.run(0.2)  # every FORCE handler now raises: the first one stops the press
    assert rig.sup.phase is Phase.ABORTED
    assert rig.sup.trip_reason == "FORCE handler failed: RuntimeError: a bug in the force checks"
    new = [c for c in rig.arm.commands[n0:] if c.seq > seq0]
    assert new[0].mode == ArmCommand.MODE_RETRACT and all(c.mode in SAFE_MODES for c in new)
    assert rig.bus.stats.handler_errors[channels.FORCE] > 1  # and the rig went on


@pytest.mark.handler_errors
def test_another_owners_handler_error_does_not_trip_the_supervisor() -> None:
    forked("moving", _another_owners_error)


def _another_owners_error(rig: FakeRig, _rec: Recorder) -> None:
    def broken(_msg: Any) -> None:
        raise ValueError("not the supervisor's")

    rig.bus.subscribe(channels.FORCE, broken)
    rig.run(0.05)
    assert rig.bus.stats.handler_errors[channels.FORCE] > 0
    assert rig.sup.phase is Phase.BASELINE and not rig.sup.trip_reason


class SteppedRig:
    """The fake rig as the real-time loop's supervisor: each ``step()`` is one rig tick (the
    devices, the bus, then the supervisor's own step), on the rig's clock."""

    def __init__(self, rig: FakeRig) -> None:
        self.rig = rig

    def __getattr__(self, name: str) -> Any:
        return getattr(self.rig.sup, name)

    def step(self) -> None:
        self.rig.tick()


def run_loop(rig: FakeRig) -> Any:
    # A step period a little shorter than the tick: every pass of the loop is due to step, so
    # the loop never waits on a clock that only its steps move.
    return run_supervisor(
        rig.bus,
        SteppedRig(rig),
        clock=rig.clock,
        step_hz=1.2 / rig.dt,
        linger_s=0.3,
        max_wall_s=30.0,
    )


@pytest.mark.handler_errors
def test_the_supervisor_loop_goes_on_after_a_handler_error_and_the_arm_is_stopped() -> None:
    rig = FakeRig(egg=FakeEgg(initial_fraction=1.0))
    t_boom = rig.clock() + 0.3  # the baseline is under way, the arm moving
    raised: list[float] = []
    real = rig.sup.safety.on_arm_state

    def on_arm_state(msg: Any, now: float) -> str | None:
        if now >= t_boom:
            raised.append(now)
            raise RuntimeError("boom")
        return real(msg, now)

    rig.sup.safety.on_arm_state = on_arm_state  # type: ignore[method-assign]
    result = run_loop(rig)
    assert result.outcome == "aborted"
    assert result.trip_reason == "ARM_STATE handler failed: RuntimeError: boom"
    assert result.handler_errors[channels.ARM_STATE] == len(raised) > 1
    after = [c for c in rig.arm.commands if c.utime >= int(raised[0] * 1e6)]
    assert after[0].mode == ArmCommand.MODE_RETRACT
    assert all(c.mode in SAFE_MODES for c in after)
    # the loop went on: it ran to the end of its linger (0.3 s) after the error, publishing
    assert rig.clock() >= raised[0] + 0.3 - 1e-6
    later = [w for w in rig.published[channels.WORKFLOW] if w.utime > int(raised[0] * 1e6)]
    assert len(later) >= 2 and Phase(later[-1].phase) is Phase.ABORTED


def test_the_supervisor_loop_goes_on_after_its_step_raises() -> None:
    rig = FakeRig(egg=FakeEgg(initial_fraction=1.0))
    t_boom = rig.clock() + 0.3
    real_step = rig.sup.step

    def step() -> None:
        if rig.clock() >= t_boom:
            raise KeyError("absurd")
        real_step()

    rig.sup.step = step  # type: ignore[method-assign]
    result = run_loop(rig)
    assert result.outcome == "aborted" and result.step_errors > 1
    assert result.trip_reason == "supervisor step failed: KeyError: 'absurd'"
    after = [c for c in rig.arm.commands if c.utime >= int(t_boom * 1e6)]
    assert after[0].mode == ArmCommand.MODE_RETRACT
    assert all(c.mode in SAFE_MODES for c in after)


# --- the sampler -----------------------------------------------------------------------------
class SamplerRig:
    """A started sampler on the emulated ADS1115, stepped on a simulated clock over memq://."""

    def __init__(self) -> None:
        self.clock = FakeClock(1000.0)
        self.bus = Bus("memq://", clock=self.clock)
        self.force: list[Any] = []
        self.status: list[Any] = []
        self.bus.subscribe(channels.FORCE, self.force.append)
        self.bus.subscribe(channels.SAMPLER_STATUS, self.status.append)
        config = SamplerConfig(source="sim")
        source, _ = build_source(config, self.clock, SimOptions(), sleep=self._no_sleep)
        self.sampler = Sampler(source, self.bus, config, clock=self.clock)
        self.sampler.start()
        self.run(0.2)

    @staticmethod
    def _no_sleep(_s: float) -> None:
        raise AssertionError("nothing may sleep when stepped")

    def run(self, seconds: float) -> None:
        t_end = self.clock.t + seconds
        while self.clock.t < t_end - 1e-9:
            self.sampler.step_until(min(self.clock.t + 0.005, t_end), self.clock.set)
            self.bus.drain()


@st.composite
def sampler_commands(draw: st.DrawFn) -> Any:
    base = SamplerCommand()
    base.command = draw(
        st.sampled_from(sorted(validate.constants("sampler_command_t", "COMMAND_")))
    )
    base.arg = 128.0
    return draw(absurd(base))


def set_rate(rate: float) -> Any:
    cmd = SamplerCommand()
    cmd.command, cmd.arg = SamplerCommand.COMMAND_SET_RATE, rate
    return cmd


@SOME
@given(sampler_commands())
@example(set_rate(math.inf))  # int(inf) raised OverflowError in the handler, not ValueError
@example(set_rate(-math.inf))
def test_absurd_sampler_commands_never_stop_the_force_stream(msg: Any) -> None:
    rig = SamplerRig()
    n_status = len(rig.status)
    rig.bus.publish(channels.SAMPLER_COMMAND, msg)
    rig.bus.drain()
    assert not rig.bus.stats.handler_errors
    assert len(rig.status) > n_status  # every command is answered on SAMPLER_STATUS
    n_force = len(rig.force)
    rig.run(0.5)  # the slowest rate the chip can be set to (8 /s) still gives samples
    assert not rig.bus.stats.handler_errors
    if msg.command == SamplerCommand.COMMAND_STOP:  # a well-formed stop is obeyed
        assert len(rig.force) == n_force
    else:
        assert len(rig.force) > n_force, rig.status[-1].message


def test_an_infinite_rate_is_refused_with_a_reason() -> None:
    """``int(inf)`` raised OverflowError inside the handler (not the ValueError it catches)."""
    rig = SamplerRig()
    rig.bus.publish(channels.SAMPLER_COMMAND, set_rate(math.inf))
    rig.bus.drain()
    assert "refused" in rig.status[-1].message and "inf" in rig.status[-1].message
    assert rig.sampler.summary()["commands_refused"] == 1


@pytest.mark.handler_errors
def test_the_sampler_loop_keeps_publishing_force_after_a_handler_error() -> None:
    """The real-time loop (``Sampler.run``) on the emulated chip, in real time: a command whose
    handler raises is logged and counted; FORCE goes on."""
    bus = Bus("memq://", clock=time.monotonic)
    force: list[Any] = []
    bus.subscribe(channels.FORCE, force.append)
    config = SamplerConfig(source="sim")
    source, _ = build_source(config, time.monotonic, SimOptions())
    sampler = Sampler(source, bus, config, clock=time.monotonic)

    def set_rate(_rate: float) -> None:
        raise RuntimeError("the driver failed")

    source.set_rate = set_rate  # type: ignore[method-assign]
    sent = {"at": None}

    def should_stop() -> bool:
        if sent["at"] is None and len(force) >= 10:
            cmd = SamplerCommand()
            cmd.command, cmd.arg = SamplerCommand.COMMAND_SET_RATE, 128.0
            bus.publish(channels.SAMPLER_COMMAND, cmd)
            sent["at"] = len(force)
        return sent["at"] is not None and len(force) >= sent["at"] + 20

    sampler.run(duration_s=20.0, should_stop=should_stop)
    assert bus.stats.handler_errors[channels.SAMPLER_COMMAND] == 1
    assert len(force) >= sent["at"] + 20, "FORCE stopped after the handler error"


# --- the vision service ----------------------------------------------------------------------
class Frames:
    """A camera giving a new frame at every read."""

    def __init__(self, clock: Any) -> None:
        self.clock = clock
        self.seq = 0

    def read(self) -> Any:
        self.seq += 1
        utime, img = int(self.clock() * 1e6), [[self.seq % 256]]  # new pixels in every frame
        return type("Frame", (), {"utime": utime, "seq": self.seq, "left": img, "right": img})()


class Detector:
    def __init__(self) -> None:
        self.baselines = 0

    def set_baseline(self, left: Any, right: Any) -> None:
        self.baselines += 1

    def process(self, left: Any, right: Any) -> Any:
        return type(
            "Result",
            (),
            {
                "state": 0,
                "inner_mean_mm": 0.0,
                "outer_mean_mm": 0.0,
                "d_mean_mm": 0.0,
                "threshold_mm": 0.12,
                "inner_px": 10,
                "outer_px": 10,
                "valid_fraction": 1.0,
                "processing_ms": 1.0,
            },
        )()


def vision(clock: Any) -> tuple[Bus, VisionService, list[Any]]:
    bus = Bus("memq://", clock=clock)
    svc = VisionService(bus, Frames(clock), Detector(), clock=clock, rate_hz=20.0)
    got: list[Any] = []
    bus.subscribe(channels.DEFLECTION, got.append)
    return bus, svc, got


@st.composite
def vision_commands(draw: st.DrawFn) -> Any:
    base = VisionCommand()
    base.command = draw(st.sampled_from(sorted(validate.constants("vision_command_t", "COMMAND_"))))
    base.arg = "config.toml"
    return draw(absurd(base))


@SOME
@given(vision_commands())
def test_absurd_vision_commands_never_stop_the_detector(msg: Any) -> None:
    t = FakeClock(0.0)
    bus, svc, got = vision(t)
    svc._want_baseline = True  # as after the supervisor's capture command
    svc.step()
    bus.publish(channels.VISION_COMMAND, msg)
    bus.drain()
    assert not bus.stats.handler_errors
    for _ in range(4):
        t.t += 0.05
        svc.step()
    bus.drain()
    assert not bus.stats.handler_errors
    assert got, "no DEFLECTION after the command"


@pytest.mark.handler_errors
def test_the_vision_loop_goes_on_after_a_handler_error(monkeypatch) -> None:
    import ards.services.vision as vision_module

    real = vision_module.validate.vision_command
    calls = {"n": 0}

    def check(msg: Any) -> str | None:
        calls["n"] += 1
        if calls["n"] == 1:
            raise OSError("absurd")
        return real(msg)

    monkeypatch.setattr(vision_module.validate, "vision_command", check)
    bus, svc, got = vision(time.monotonic)
    for _ in range(2):  # the first one's handler raises, the second captures the baseline
        cmd = VisionCommand()
        cmd.command = VisionCommand.COMMAND_CAPTURE_BASELINE
        bus.publish(channels.VISION_COMMAND, cmd)
    stats = run_vision(bus, svc, duration_s=0.3)
    assert bus.stats.handler_errors[channels.VISION_COMMAND] == 1
    assert stats["has_baseline"] and got
