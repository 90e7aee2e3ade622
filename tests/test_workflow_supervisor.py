"""The supervisor core on a memq:// Bus with a fake clock and a fake rig (tests/workflow_fakes)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ards import channels
from ards.channels import message_class
from ards.workflow import Phase
from workflow_fakes import ArmCommand, FakeEgg, FakeRig, fast_config

SupervisorCommand = message_class("supervisor_command_t")
WorkflowMsg = message_class("workflow_state_t")


def phases_seen(rig: FakeRig) -> list[Phase]:
    out: list[Phase] = []
    for m in rig.published.get(channels.WORKFLOW, []):
        p = Phase(m.phase)
        if not out or out[-1] is not p:
            out.append(p)
    return out


def run_until_phase(rig: FakeRig, phase: Phase, max_s: float = 200.0) -> None:
    rig.sup.start()
    rig.run(max_s, until=lambda: rig.sup.phase is phase or rig.sup.finished)
    assert rig.sup.phase is phase, f"never reached {phase.name}: {rig.sup.state}"


def test_detachable_specimen_ends_done_after_one_palpation() -> None:
    rig = FakeRig(egg=FakeEgg(initial_fraction=1.0))
    assert rig.run_trial(200) == "done"
    s = rig.sup.state
    assert s.palpation_round == 1 and s.repeat_round == 0 and s.last_detachable == 4
    assert phases_seen(rig) == [Phase.BASELINE, Phase.PALPATION, Phase.DONE]
    assert all(p.result == WorkflowMsg.RESULT_DETACHABLE for p in rig.sup.presses)
    # judged detachable before the force limit, by deflection
    assert all(abs(p.force_n) < 0.40 and abs(p.d_mean_mm) > 0.12 for p in rig.sup.presses)
    last = rig.published[channels.WORKFLOW][-1]
    assert list(last.palpation_result) == [WorkflowMsg.RESULT_DETACHABLE] * 4
    # the arm ends retracted with the spindle off
    assert rig.arm.commands[-1].mode == ArmCommand.MODE_RETRACT
    assert not rig.arm.commands[-1].spindle_on


@pytest.mark.slow
def test_attached_flap_is_palpated_repeat_drilled_and_ends_done() -> None:
    rig = FakeRig(egg=FakeEgg(thickness_mm=0.3, residual_after_pass=0.85))
    assert rig.run_trial(600) == "done"
    assert phases_seen(rig) == [
        Phase.BASELINE,
        Phase.DRILLING,
        Phase.PALPATION,
        Phase.REPEAT_DRILLING,
        Phase.PALPATION,
        Phase.DONE,
    ]
    s = rig.sup.state
    first = [p for p in rig.sup.presses if p.round == 1]
    second = [p for p in rig.sup.presses if p.round == 2]
    assert all(p.result == WorkflowMsg.RESULT_NON_DETACHABLE for p in first)
    assert all("force limit" in p.reason for p in first)
    assert all(p.result == WorkflowMsg.RESULT_DETACHABLE for p in second)
    # ten repeat cycles on the latest path, recognition suspended (no COMPLETION for them)
    rated = [m.cycle for m in rig.published[channels.COMPLETION]]
    drilled = s.cycle
    assert drilled == rated[-1] + 10
    trajs = rig.published[channels.TRAJECTORY]
    repeat = [m for m in trajs if m.cycle > rated[-1]]
    assert len(repeat) == 10
    # the damper went on (recognition suspended): the path only ever went down
    zr = np.array([m.z_mm for m in repeat])
    assert np.all(np.diff(zr, axis=0) <= 1e-12)
    # the gate: palpation began at the first rated cycle at or above 80 %
    avgs = [m.average for m in rig.published[channels.COMPLETION] if m.cycle > 0]
    assert avgs[-1] >= 0.8 and all(a < 0.8 for a in avgs[:-1])
    # the path went down cycle by cycle, never up, while drilling
    z = np.array([m.z_mm for m in trajs[: len(avgs)]])
    assert np.all(np.diff(z, axis=0) <= 1e-12)
    # the force limit held in palpation: at most one force-sample period of overshoot
    overshoot = rig.egg.k_contact * 0.05 / 128
    assert rig.max_palpation_force <= 0.40 + overshoot + 1e-3


def test_the_papers_repeat_drilling_keeps_the_latest_path_unchanged() -> None:
    cfg = fast_config(drilling={"repeat_descends": False})
    rig = FakeRig(cfg=cfg, egg=FakeEgg(initial_fraction=0.9))
    run_until_phase(rig, Phase.REPEAT_DRILLING)
    rig.run(300, until=lambda: rig.sup.phase is not Phase.REPEAT_DRILLING)
    trajs = rig.published[channels.TRAJECTORY]
    assert len(trajs) == 10 and all(m.z_mm == trajs[0].z_mm for m in trajs)
    assert rig.sup.phase is Phase.PALPATION and rig.sup.state.palpation_round == 2


@pytest.mark.parametrize("lead_s", [0.0, 0.03])
def test_press_stops_on_the_force_sample_that_reaches_the_limit(lead_s: float) -> None:
    # an attached flap, stiff (60 N/mm contact), and an arm that takes 20 ms to act on a command
    cfg = fast_config(palpation={"stop_lead_s": lead_s})
    egg = FakeEgg(initial_fraction=0.9, k_contact=60.0, k_attached=300.0)
    rig = FakeRig(cfg=cfg, egg=egg, arm_latency_s=0.02)
    forces: list[tuple[int, float]] = []
    rig.bus.subscribe(channels.FORCE, lambda m: forces.append((m.utime, m.force_n)))
    run_until_phase(rig, Phase.REPEAT_DRILLING)
    limited = [p for p in rig.sup.presses if "force limit" in p.reason]
    assert len(limited) == 4
    t_palp = next(m.utime for m in rig.published[channels.WORKFLOW] if m.phase == Phase.PALPATION)
    stops = [
        c.utime for c in rig.arm.commands if c.mode == ArmCommand.MODE_STOP and c.utime >= t_palp
    ]
    assert len(stops) == 4
    rate = 1 / (1 / 60.0 + 1 / 300.0) * 0.05  # N/s while pressing
    for t_stop in stops:
        before = [f for t, f in forces if t <= t_stop]
        peak = max(f for t, f in forces if t_stop < t <= t_stop + 200_000)
        # the stop went out with the sample it was decided on (the zero is ~0 in the air)
        if lead_s == 0:
            assert before[-1] >= 0.40 > before[-2]  # the first sample at the limit
            # ... and the force rose on through the arm's 20 ms latency
            assert peak == pytest.approx(before[-1] + rate * 0.02, abs=0.006)
        else:
            predicted = [f + rate * lead_s for f in before[-2:]]
            assert predicted[1] >= 0.40 - 0.003 and predicted[0] < 0.40 + 0.003
            assert peak <= 0.40 + 0.003  # the lead covered the latency


def test_bursty_force_delivery_does_not_fake_a_rising_force() -> None:
    """A loaded host delivers FORCE in bursts: the slope behind the predictive stop is taken over
    the samples' own times, so noise in a burst does not look like a steep rise."""
    cfg = fast_config(safety={"force_timeout_periods": 20.0})  # the bursts are 60 ms apart
    rig = FakeRig(
        cfg=cfg, egg=FakeEgg(initial_fraction=1.0), force_noise_sd=0.003, force_burst_s=0.06
    )
    assert rig.run_trial(200) == "done", [p.reason for p in rig.sup.presses]
    assert all(p.result == WorkflowMsg.RESULT_DETACHABLE for p in rig.sup.presses)


def test_crack_while_drilling_stops_for_a_manual_check() -> None:
    rig = FakeRig(egg=FakeEgg(crack_at=100.0 + 20.0))  # fresh egg, crack mid-drilling
    assert rig.run_trial(200) == "stopped_for_manual_check"
    s = rig.sup.state
    assert s.phase is Phase.EXCEPTION and "significant deflection" in s.message
    assert s.resume_to is Phase.DRILLING
    retract = rig.arm.commands[-1]
    assert retract.mode == ArmCommand.MODE_RETRACT and not retract.spindle_on
    # three frames at 20 Hz after the crack, then the stop
    assert 0.1 <= retract.utime / 1e6 - 120.0 <= 0.2
    # an operator's acknowledgement resumes drilling
    cmd = SupervisorCommand()
    cmd.utime = 0
    cmd.command = SupervisorCommand.COMMAND_ACKNOWLEDGE
    cmd.arg = "checked"
    rig.egg.crack_at = None
    rig.bus.publish(channels.SUPERVISOR_COMMAND, cmd)
    rig.run(1.0)
    assert rig.sup.phase is Phase.DRILLING


def test_touch_off_finds_the_surface_without_being_told() -> None:
    rig = FakeRig()
    run_until_phase(rig, Phase.DRILLING)
    planner = rig.sup.planner
    truth = np.array([rig.egg.surface(x, y) for x, y in zip(planner.x, planner.y)])
    # the contact threshold (0.05 N on the fake's soft 8 N/mm shell) biases the touches low by
    # ~6 um, and the rings lie outside the circle, so the fit extrapolates inward a little
    err = planner.surface - truth
    assert np.all(np.abs(err) < 0.015), err
    assert np.all(planner.floor == pytest.approx(planner.surface - 0.45))
    # the egg's tilt and curvature are in the fit, not assumed
    assert np.ptp(planner.surface) > 0.1


def test_no_target_below_the_floor_is_ever_sent() -> None:
    rig = FakeRig(egg=FakeEgg(initial_fraction=0.9))
    run_until_phase(rig, Phase.REPEAT_DRILLING)
    rig.run(20.0)
    planner = rig.sup.planner
    moves = [c for c in rig.arm.commands if c.mode == ArmCommand.MODE_MOVE_TO]
    assert len(moves) > 100
    for c in moves:
        x, y, z = c.target_mm
        if math.hypot(x, y) < 6.0:  # inside the work area, after the surface is known
            assert z >= min(planner.floor_at(x, y), -2.5) - 1e-9
    drilled = [c for c in moves if c.spindle_on]
    assert drilled and all(
        c.target_mm[2] >= planner.floor_at(c.target_mm[0], c.target_mm[1]) - 1e-9 for c in drilled
    )


def test_workflow_is_published_at_10_hz_and_on_change() -> None:
    rig = FakeRig(egg=FakeEgg(initial_fraction=1.0))
    rig.run_trial(200)
    msgs = rig.published[channels.WORKFLOW]
    t = np.array([m.utime for m in msgs]) / 1e6
    gaps = np.diff(t)
    assert gaps.max() <= 0.1 + rig.dt + 1e-9
    # every phase change has a message at the moment of the change
    changes = [i for i in range(1, len(msgs)) if msgs[i].phase != msgs[i - 1].phase]
    assert len(changes) == 2


def test_pause_and_resume_restart_the_cycle() -> None:
    rig = FakeRig()
    run_until_phase(rig, Phase.DRILLING)
    rig.run(3.0)
    cmd = SupervisorCommand()
    cmd.utime = 0
    cmd.arg = ""
    cmd.command = SupervisorCommand.COMMAND_PAUSE
    rig.bus.publish(channels.SUPERVISOR_COMMAND, cmd)
    rig.run(1.0)
    assert rig.sup.phase is Phase.PAUSED
    assert rig.arm.commands[-1].mode == ArmCommand.MODE_RETRACT
    assert rig.arm.tip[2] > 1.0  # retracted, and the watchdogs still hold while paused
    cycle = rig.sup.state.cycle
    cmd.command = SupervisorCommand.COMMAND_RESUME
    rig.bus.publish(channels.SUPERVISOR_COMMAND, cmd)
    rig.run(1.0)
    assert rig.sup.phase is Phase.DRILLING and rig.sup.state.cycle == cycle
    rig.run(60.0, until=lambda: rig.sup.state.cycle > cycle)
    assert rig.sup.state.cycle == cycle + 1


def test_time_cap_aborts() -> None:
    cfg = fast_config(limits={"max_trial_time_s": 20.0})
    rig = FakeRig(cfg=cfg)
    assert rig.run_trial(60) == "aborted"
    assert "time cap" in rig.sup.state.message
    assert rig.clock.t - 100.0 == pytest.approx(20.0, abs=0.05)


def test_rater_output_is_checked() -> None:
    rig = FakeRig()
    rig.rate = lambda: [0.5] * 7  # type: ignore[method-assign]
    rig.sup.rate_fn = rig.rate
    assert rig.run_trial(60) == "aborted"
    assert "completion rater gave (7,)" in rig.sup.state.message


def test_feed_slows_in_proportion_when_the_thrust_is_over_its_target() -> None:
    rig = FakeRig(egg=FakeEgg(thrust_n=1.6))  # twice the 0.8 N target whenever it cuts
    run_until_phase(rig, Phase.DRILLING)
    rig.run(2.0)
    feed = rig.cfg.drilling.feed_mm_s
    cutting = [
        c.max_speed_mm_s
        for c in rig.arm.commands[-20:]
        if c.mode == ArmCommand.MODE_MOVE_TO and c.spindle_on
    ]
    assert cutting and all(v == pytest.approx(feed * 0.8 / 1.6, rel=0.05) for v in cutting)


def test_a_required_gain_check_without_a_shunt_line_stops_before_the_first_touch() -> None:
    # The fake rig's sampler reports no shunt-calibration line (no SAMPLER_STATUS at all).
    cfg = fast_config()
    cfg.safety.gain_check = "required"
    rig = FakeRig(cfg=cfg, egg=FakeEgg(initial_fraction=1.0))
    assert rig.run_trial(60) == "aborted"
    assert 'gain_check = "required"' in rig.sup.trip_reason
    assert "touch-off" in rig.sup.trip_reason
    assert not rig.sup.touch_stiffness  # no touch was made
    # "auto" (the default) goes on without one: the existing trials above.
