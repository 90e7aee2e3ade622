"""Safety: every condition stops the arm and retracts it at once, in every phase; the floor guard
refuses targets below the floor."""

from __future__ import annotations

import math

import pytest
from ards import channels
from ards.channels import message_class
from ards.lcm_bus import Bus
from ards.workflow import Phase
from ards.workflow.arm import ArmLink, FloorViolation
from ards.workflow.config import SafetyConfig
from ards.workflow.safety import SafetyMonitor
from fake_clock import FakeClock
from workflow_fakes import ArmCommand, FakeEgg, FakeRig

SupervisorCommand = message_class("supervisor_command_t")
Force = message_class("force_sample_t")
ArmState = message_class("arm_state_t")


def rig_in(phase: Phase) -> FakeRig:
    """A fake trial brought to ``phase`` (a pre-drilled attached egg reaches them all fast)."""
    egg = FakeEgg(initial_fraction=0.0 if phase in (Phase.DRILLING, Phase.PAUSED) else 0.9)
    rig = FakeRig(egg=egg)
    rig.sup.start()
    target = Phase.DRILLING if phase is Phase.PAUSED else phase
    rig.run(200, until=lambda: rig.sup.phase is target or rig.sup.finished)
    assert rig.sup.phase is target
    rig.run(1.5 if phase is not Phase.BASELINE else 1.0)  # well into the phase's activity
    if phase is Phase.PAUSED:
        cmd = SupervisorCommand()
        cmd.utime, cmd.command, cmd.arg = 0, SupervisorCommand.COMMAND_PAUSE, ""
        rig.bus.publish(channels.SUPERVISOR_COMMAND, cmd)
        rig.run(0.5)
    assert rig.sup.phase is phase
    return rig


def first_retract_after(rig: FakeRig, t: float) -> float:
    """When the first new retract command (not a keep-alive repeat) went out at or after t."""
    old = max((c.seq for c in rig.arm.commands if c.utime / 1e6 < t - 1e-9), default=0)
    times = [
        c.utime / 1e6
        for c in rig.arm.commands
        if c.mode == ArmCommand.MODE_RETRACT and c.seq > old and c.utime / 1e6 >= t - 1e-9
    ]
    assert times, "no retract was commanded"
    return times[0]


PHASES = [Phase.BASELINE, Phase.DRILLING, Phase.PALPATION, Phase.REPEAT_DRILLING, Phase.PAUSED]


@pytest.mark.parametrize("phase", PHASES)
def test_force_dropout_retracts_within_three_sample_periods(phase: Phase) -> None:
    rig = rig_in(phase)
    last = []
    rig.bus.subscribe(channels.FORCE, lambda m: last.append(m.utime / 1e6))
    rig.run(0.1)
    rig.force_on = False
    t_last = last[-1]
    rig.run(0.5, until=lambda: rig.sup.finished)
    assert rig.sup.phase is Phase.ABORTED
    assert "no FORCE sample" in rig.sup.state.message
    delay = first_retract_after(rig, t_last) - t_last
    # After the watchdog's timeout, and within 3 periods of the first sample that did not come
    # (issue 14's bound: one period after the last one, plus three).
    assert (
        rig.sup.cfg.safety.force_timeout_s
        < delay
        <= rig.sup.cfg.safety.force_timeout_s + rig.dt + 1e-9
    )
    assert delay <= 4 / 128 + 1e-9


@pytest.mark.parametrize("phase", PHASES)
def test_force_over_the_hard_limit_retracts_on_that_sample(phase: Phase) -> None:
    rig = rig_in(phase)
    seen = []
    rig.bus.subscribe(channels.FORCE, lambda m: seen.append((m.utime / 1e6, m.force_n)))
    rig.force_offset = 2.5
    rig.run(0.5, until=lambda: rig.sup.finished)
    assert rig.sup.phase is Phase.ABORTED and "hard limit" in rig.sup.state.message
    t_hit = next(t for t, f in seen if abs(f) > 2.0)
    assert first_retract_after(rig, t_hit) == pytest.approx(t_hit, abs=1e-6)


@pytest.mark.parametrize("phase", PHASES)
def test_arm_fault_retracts_at_once(phase: Phase) -> None:
    rig = rig_in(phase)
    t0 = rig.clock.t
    rig.arm.fault = ArmState.FAULT_DRIVE
    rig.run(0.5, until=lambda: rig.sup.finished)
    assert rig.sup.phase is Phase.ABORTED
    assert rig.sup.state.message.startswith("arm fault 2: drive fault")
    assert first_retract_after(rig, t0) - t0 <= 0.01 + rig.dt  # the next ARM_STATE


@pytest.mark.parametrize("phase", PHASES)
def test_saturated_force_sample_retracts(phase: Phase) -> None:
    rig = rig_in(phase)
    t0 = rig.clock.t
    orig = rig.publish_force

    def saturated(value: float) -> None:
        m = Force()
        m.utime = m.utime_sample = int(rig.clock() * 1e6)
        rig.force_seq += 1
        m.seq, m.raw, m.volts, m.force_n = rig.force_seq, 32767, 4.096, value
        m.status = Force.STATUS_SATURATED
        rig.bus.publish(channels.FORCE, m)

    rig.publish_force = saturated  # type: ignore[method-assign]
    rig.run(0.5, until=lambda: rig.sup.finished)
    rig.publish_force = orig  # type: ignore[method-assign]
    assert rig.sup.phase is Phase.ABORTED and "saturated" in rig.sup.state.message
    assert first_retract_after(rig, t0) - t0 <= 1 / 128 + rig.dt


def test_no_deflection_during_palpation_retracts_after_the_timeout() -> None:
    rig = rig_in(Phase.PALPATION)
    frames = []
    rig.bus.subscribe(channels.DEFLECTION, lambda m: frames.append(m.utime / 1e6))
    rig.run(0.2)
    rig.vision_on = False
    t_last = frames[-1]
    rig.run(2.0, until=lambda: rig.sup.finished)
    assert rig.sup.phase is Phase.ABORTED and "DEFLECTION" in rig.sup.state.message
    delay = first_retract_after(rig, t_last) - t_last
    assert 0.5 < delay <= 0.5 + rig.dt + 1e-9


def test_no_deflection_while_drilling_retracts_after_its_longer_timeout() -> None:
    rig = rig_in(Phase.DRILLING)
    rig.vision_on = False
    t0 = rig.clock.t
    rig.run(10.0, until=lambda: rig.sup.finished)
    assert rig.sup.phase is Phase.ABORTED and "DEFLECTION" in rig.sup.state.message
    assert 4.9 < first_retract_after(rig, t0) - t0 <= 5.0 + 1e-6


def test_a_target_below_the_floor_is_refused_and_never_sent() -> None:
    rig = rig_in(Phase.DRILLING)
    planner = rig.sup.planner
    planner.floor = planner.floor + 0.6  # the path is now below the floor everywhere
    before = rig.arm.commands[-1].seq
    rig.run(5.0, until=lambda: rig.sup.finished)
    assert rig.sup.phase is Phase.ABORTED and "below the floor" in rig.sup.state.message
    for c in rig.arm.commands:
        if c.mode == ArmCommand.MODE_MOVE_TO and c.seq > before:
            x, y, z = c.target_mm
            assert z >= planner.floor_at(x, y) - 1e-9


# --- the parts on their own ---------------------------------------------------------------


def test_arm_link_guard() -> None:
    clock = FakeClock(100.0)
    bus = Bus("memq://", "", clock=clock)
    sent = []
    bus.subscribe(channels.ARM_COMMAND, sent.append)
    link = ArmLink(bus, clock, floor=lambda x, y: -0.4 - 0.01 * x)
    link.move_to((0.0, 0.0, -0.4), 1.0)
    link.move_to((10.0, 0.0, -0.5), 1.0)  # the floor is lower there
    with pytest.raises(FloorViolation, match=r"below the floor -0\.400"):
        link.move_to((0.0, 0.0, -0.401), 1.0)
    with pytest.raises(FloorViolation, match="not finite"):
        link.move_to((0.0, math.nan, 0.0), 1.0)
    with pytest.raises(FloorViolation, match="not finite"):
        link.move_to((0.0, 0.0, 0.0), 0.0)
    bus.drain()
    assert [m.seq for m in sent] == [1, 2]
    # keep-alive re-sends the same command (same seq) after keepalive_s
    clock.t += 0.25
    link.keepalive()
    bus.drain()
    assert [m.seq for m in sent] == [1, 2, 2]


class _Samples:
    """FORCE samples as one sampler sends them: its identity, a sequence that goes up."""

    def __init__(self, source_id: int = 7) -> None:
        self.source_id, self.seq = source_id, 0

    def __call__(self, force_n: float, status: int = 0) -> object:
        f = Force()
        self.seq += 1
        f.force_n, f.status, f.seq, f.source_id = force_n, status, self.seq, self.source_id
        return f


def test_safety_monitor_decisions() -> None:
    cfg = SafetyConfig()
    mon = SafetyMonitor(cfg)
    sample = _Samples()
    assert mon.on_force(sample(3.0), 0.0) is None  # not armed before the devices appeared
    mon.arm_watchdogs()
    assert "hard limit" in (mon.on_force(sample(3.0), 0.0) or "")
    assert "stuck" in (mon.on_force(sample(0.1, Force.STATUS_STUCK), 0.0) or "")
    f = sample(0.1)
    assert mon.on_force(f, 0.0) is None
    a = ArmState()
    a.fault, a.fault_message = 0, ""
    assert mon.on_arm_state(a, 0.0) is None
    mon.enter(Phase.PALPATION, 0.0)
    mon.on_deflection(0.0)
    timeout = mon.cfg.force_timeout_s  # 2.5 periods at 128 Hz
    assert mon.check(timeout - 1e-4) is None
    assert "no FORCE" in (mon.check(timeout + 1e-4) or "")
    mon.on_force(sample(0.1), 0.2)
    a2 = ArmState()
    a2.fault, a2.fault_message = 0, ""
    mon.on_arm_state(a2, 0.2)
    assert mon.check(0.2) is None
    mon.on_force(sample(0.1), 0.51)
    mon.on_arm_state(a2, 0.51)
    assert "DEFLECTION" in (mon.check(0.51) or "")
    # a new phase gives the camera a fresh grace period (it may change rate)
    mon.enter(Phase.DRILLING, 0.51)
    assert mon.check(0.51) is None


def test_a_second_force_source_or_a_backward_sequence_trips_and_a_restart_does_not() -> None:
    cfg = SafetyConfig()
    mon = SafetyMonitor(cfg)
    ours, theirs = _Samples(1), _Samples(2)
    assert mon.on_force(ours(0.0), 0.00) is None
    # Idle: another source is noted (a trial that starts while it lasts is stopped at once) ...
    assert mon.on_force(theirs(0.0), 0.01) is None
    mon.arm_watchdogs()
    assert "second FORCE source" in mon.sources.live_conflict(0.02)
    assert mon.on_force(ours(0.0), 0.02) is None
    # ... and while armed it trips on its first sample; its samples never feed the watchdog.
    assert "second FORCE source" in (mon.on_force(theirs(0.0), 0.03) or "")
    assert mon.last_force == 0.02
    assert mon.sources.live_conflict(0.03 + cfg.source_quiet_s + 0.01) == ""
    # A replay of our own samples: the sequence goes backwards.
    old = Force()
    old.seq, old.source_id, old.force_n, old.status = 1, 1, 0.0, 0
    assert "backwards" in (mon.on_force(old, 0.04) or "")
    # Our sampler restarted (a new identity after it fell silent): taken over, no trip.
    restarted = _Samples(3)
    assert mon.on_force(restarted(0.0), 0.04 + cfg.source_quiet_s + 0.1) is None
    assert mon.sources.source_id == 3


def test_a_frozen_arm_state_trips_only_while_it_reports_motion() -> None:
    mon = SafetyMonitor(SafetyConfig())
    mon.arm_watchdogs()

    def state(t: float, x: float, vx: float) -> object:
        a = ArmState()
        a.utime, a.fault, a.fault_message = int(t * 1e6), 0, ""
        a.tip_mm, a.tip_velocity_mm_s = [x, 0.0, 1.0], [vx, 0.0, 0.0]
        return a

    assert mon.on_arm_state(state(0.00, 0.0, 0.0), 0.00) is None
    assert mon.on_arm_state(state(0.01, 0.0, 0.0), 0.01) is None  # at rest: the same tip
    assert mon.on_arm_state(state(0.02, 0.0, 0.05), 0.02) is None  # starts moving
    assert mon.on_arm_state(state(0.03, 0.0005, 0.05), 0.03) is None
    assert mon.on_arm_state(state(0.04, 0.0005, 0.05), 0.04) is None  # one repeat: not yet
    assert "ARM_STATE frozen" in (mon.on_arm_state(state(0.05, 0.0005, 0.05), 0.05) or "")
