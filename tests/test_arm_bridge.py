"""The arm bridge's kinematics and controller (no ROS): the bridge and the joint-space robot in
lockstep through the in-memory transport (sim_devices.devices.bridge_rig), every mode of the
contract, the refusals, the singularity, the watchdogs and the arm-side guard."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from ards.bridge.guard import ArmGuardConfig
from ards.bridge.kinematics import Kinematics
from ards.bridge.model import default_model_path, load_model, model_from_mapping
from ards.config import ConfigError
from ards_msgs.enums import ArmCommandMode, ArmStateFault

from sim_devices.devices.bridge_rig import BridgeRig

HOLD, MOVE_TO, VELOCITY, STOP, RETRACT = ArmCommandMode
FAULT_NONE, FAULT_WORKSPACE, FAULT_DRIVE, FAULT_COMMAND_TIMEOUT, _ = ArmStateFault
MOVE_END_UM = 5.0  # the stated accuracy at the end of a MOVE_TO
AXIS_DEG = 0.5  # the tool axis stays this close to vertical


@pytest.fixture(scope="module")
def model():
    return load_model(default_model_path())


def fresh(model):
    return copy.deepcopy(model)


def tilt_deg(rig: BridgeRig) -> float:
    _, a = rig.robot.kin.tip_and_axis(rig.robot.q)
    return math.degrees(math.acos(min(1.0, -a[2])))


def test_the_model_file_loads_and_bad_values_name_their_field(model) -> None:
    assert model.dof == 8 and model.names[:2] == ["rail", "linear"]
    assert model.joints[1].type == "prismatic"
    with pytest.raises(ConfigError, match=r"joints\[2\]\.type = 'spherical'"):
        model_from_mapping({"joints": [{}, {}, {"type": "spherical"}]})
    with pytest.raises(ConfigError, match="home_q"):
        model_from_mapping({"joints": [{"upper": 1.0}], "home_q": [2.0]})


def test_dq_robotics_jacobians_match_finite_differences(model) -> None:
    kin = Kinematics(model)
    q = np.array(model.home_q) + 0.05
    p, a, jt, jl = kin.jacobians(q)
    h = 1e-6
    for k in range(kin.dof):
        dq = np.zeros(kin.dof)
        dq[k] = h
        p2, a2 = kin.tip_and_axis(q + dq)
        np.testing.assert_allclose((p2 - p) / h, jt[:, k], atol=1e-3)
        np.testing.assert_allclose((a2 - a) / h, jl[:, k], atol=1e-5)


def test_move_to_is_a_straight_bounded_line_that_ends_within_5_um(model) -> None:
    rig = BridgeRig(fresh(model))
    start, target = rig.tip(), np.array([3.0, -2.0, -0.5])
    rig.command(MOVE_TO, target=tuple(target), max_speed=4.0)
    tips, tilts = [], []  # the joint targets' tip: the robot's own servo jitter aside
    for _ in range(400):
        rig.step()
        tips.append(rig.robot.kin.tip_mm(rig.ctrl.q_cmd))
        tilts.append(tilt_deg(rig))
    tips_a = np.array(tips)
    s = rig.state
    assert s.fault == FAULT_NONE and not s.moving and s.seq_ack == rig.seq
    assert np.linalg.norm(rig.tip() - target) * 1e3 < MOVE_END_UM
    assert max(tilts) < AXIS_DEG
    u = (target - start) / np.linalg.norm(target - start)
    off_line = tips_a - start - np.outer((tips_a - start) @ u, u)
    assert np.linalg.norm(off_line, axis=1).max() < 0.01  # 10 um of the straight line
    speed = np.linalg.norm(np.diff(tips_a, axis=0), axis=1) / rig.dt
    assert speed.max() < 4.0 * 1.02
    assert np.abs(np.diff(speed)).max() / rig.dt < model.control.max_accel_mm_s2 * 1.5


def test_arm_state_is_the_forward_kinematics_of_the_measured_joints(model) -> None:
    rig = BridgeRig(fresh(model), latency_s=0.03)
    rig.command(MOVE_TO, target=(2.0, 0.0, 3.0), max_speed=5.0)
    rig.step(30)  # in motion: measured joints lag the targets by the servo latency
    measured = rig.robot.kin.tip_mm(rig.robot.q)
    commanded = rig.robot.kin.tip_mm(rig.ctrl.q_cmd)
    assert np.linalg.norm(measured - commanded) > 0.05
    np.testing.assert_allclose(rig.tip(), measured, atol=1e-9)
    assert rig.state.moving


def test_a_target_beyond_a_joint_limit_is_refused_not_clipped(model) -> None:
    m = fresh(model)
    # The rail, linear axis and J1 nearly locked: a target far in y needs J1 to turn.
    for j in m.joints[:3]:
        j.lower, j.upper = (0.0, 0.06) if j.type == "prismatic" else (-0.03, 0.03)
    rig = BridgeRig(m)
    before = rig.tip()
    rig.command(MOVE_TO, target=(0.0, 14.0, 3.0))
    rig.step(50)
    s = rig.state
    assert s.fault == FAULT_WORKSPACE and "limit" in s.fault_message, s.fault_message
    assert np.linalg.norm(rig.tip() - before) < 1e-6  # did not move at all
    rig.command(MOVE_TO, target=(0.0, 1.0, 3.0))  # a reachable one clears the fault
    rig.step(200)
    assert rig.state.fault == FAULT_NONE and np.linalg.norm(rig.tip() - [0, 1, 3]) < 0.005


def test_a_target_outside_the_workspace_box_is_refused(model) -> None:
    rig = BridgeRig(fresh(model))
    rig.command(MOVE_TO, target=(40.0, 0.0, 3.0))
    rig.step(20)
    assert rig.state.fault == FAULT_WORKSPACE and "outside workspace" in rig.state.fault_message
    assert np.linalg.norm(rig.tip() - [0, 0, 5]) < 1e-6


def test_velocity_into_a_joint_limit_stops_before_it(model) -> None:
    m = fresh(model)
    j1 = m.joints[2]
    j1.lower, j1.upper = -0.05, 0.05
    for j in m.joints[:2]:
        j.weight = 1e6  # the base stages kept still
    rig = BridgeRig(m)
    rig.command(VELOCITY, velocity=(0.0, 5.0, 0.0), max_speed=5.0)
    rig.step(400)
    s = rig.state
    assert s.fault == FAULT_WORKSPACE and "j1 would pass" in s.fault_message, s.fault_message
    assert abs(rig.robot.q[2]) <= 0.05 - m.control.joint_margin + 1e-9
    assert not s.moving


def arm_only(model):
    """The 6-DoF arm alone (no rail, no linear axis: no redundancy to escape a singularity
    with), its joint ranges opened so the elbow can straighten, in a large workspace box."""
    m = fresh(model)
    m.joints, m.home_q = m.joints[2:], m.home_q[2:]
    for j in m.joints:
        j.lower, j.upper = -3.1, 3.1
    m.registration.origin_m = (-0.25, 0.0, 0.03)
    m.control.workspace_min_mm, m.control.workspace_max_mm = (-500, -500, -500), (500, 500, 500)
    return m


def test_near_a_singularity_it_slows_down_instead_of_diverging(model) -> None:
    m = arm_only(model)
    rig = BridgeRig(m, start_mm=(120.0, 0.0, 5.0))
    rig.command(VELOCITY, velocity=(10.0, 0.0, 0.0), max_speed=10.0)  # out: the elbow
    speeds, w = [], []  # straightens
    prev = rig.robot.kin.tip_mm(rig.ctrl.q_cmd)
    for _ in range(1000):
        rig.step()
        tip = rig.robot.kin.tip_mm(rig.ctrl.q_cmd)
        speeds.append(np.linalg.norm(tip - prev) / rig.dt)
        prev = tip
        w.append(rig.ctrl.w_rel)
        assert np.all(np.abs(rig.robot.qd) <= rig.robot.kin.max_velocity + 1e-9)
    w_a, v_a = np.array(w), np.array(speeds)
    assert w_a[0] > m.control.slow_below > w_a[-1]  # it went into the slow zone...
    assert w_a[-1] > m.control.fault_below * 0.5  # ...but not through the singularity
    assert np.all(np.diff(w_a[10:]) < 1e-6)  # approaching it monotonically
    assert v_a[25:][w_a[25:] > m.control.slow_below].min() > 9.9  # full speed away from it
    assert v_a[-1] < 10.0 * w_a[-1] / m.control.slow_below * 1.05  # slower the closer
    assert rig.state.fault == FAULT_NONE and tilt_deg(rig) < AXIS_DEG


def test_a_step_deeper_below_the_manipulability_bound_is_a_singular_fault(model) -> None:
    m = arm_only(model)
    m.control.fault_below = 0.2  # reached within seconds from here (the creep is slow)
    rig = BridgeRig(m, start_mm=(120.0, 0.0, 5.0))
    rig.command(VELOCITY, velocity=(10.0, 0.0, 0.0), max_speed=10.0)
    for _ in range(2000):
        rig.step()
        if rig.state.fault:
            break
    s = rig.state
    assert s.fault == FAULT_WORKSPACE and "singular configuration" in s.fault_message
    assert 0.15 < rig.ctrl.w_rel < 0.2
    rig.step(20)
    assert not rig.state.moving
    back = rig.tip() - [20.0, 0.0, 0.0]
    rig.command(MOVE_TO, target=tuple(back), max_speed=5.0)  # away from it: allowed
    rig.step(600)
    assert rig.state.fault == FAULT_NONE and np.linalg.norm(rig.tip() - back) < 0.005


def test_a_target_past_the_reach_is_refused(model) -> None:
    rig = BridgeRig(arm_only(model))
    rig.command(MOVE_TO, target=(0.0, 480.0, 5.0))
    rig.step(10)
    assert rig.state.fault == FAULT_WORKSPACE, rig.state.fault_message
    assert "inverse kinematics" in rig.state.fault_message or "limit" in rig.state.fault_message
    assert np.linalg.norm(rig.tip() - [0, 0, 5]) < 1e-6


def test_the_velocity_watchdog_stops_the_joints(model) -> None:
    rig = BridgeRig(fresh(model))
    rig.command(VELOCITY, velocity=(1.0, 0.0, 0.0), max_speed=2.0)
    rig.step(40, keepalive_s=None)
    assert rig.state.moving
    rig.step(60, keepalive_s=None)  # 1 s after the only command
    assert rig.state.fault == FAULT_COMMAND_TIMEOUT
    q = rig.robot.q.copy()
    rig.step(50, keepalive_s=None)
    np.testing.assert_allclose(rig.robot.q, q, atol=1e-12)
    assert not rig.state.moving


def test_stop_decelerates_at_once_and_retract_rises_to_the_safe_height(model) -> None:
    rig = BridgeRig(fresh(model))
    rig.command(VELOCITY, velocity=(0.0, 5.0, 0.0), max_speed=5.0)
    rig.step(50)
    rig.command(STOP)
    rig.step(int(5.0 / model.control.max_accel_mm_s2 / rig.dt) + 5)  # v / a plus the latency
    stopped = rig.tip()
    rig.step(20)
    assert np.linalg.norm(rig.tip() - stopped) < 1e-6 and not rig.state.moving
    rig.command(MOVE_TO, target=(1.0, 1.0, 0.5), max_speed=5.0)
    rig.step(150)
    rig.command(RETRACT)
    rig.step(300)
    np.testing.assert_allclose(rig.tip(), [1.0, 1.0, model.control.safe_height_mm], atol=0.005)
    assert rig.state.mode == RETRACT and not rig.state.moving and tilt_deg(rig) < AXIS_DEG


def test_hold_keeps_the_tip_within_5_um_and_the_spindle_follows_the_command(model) -> None:
    rig = BridgeRig(fresh(model))
    rig.command(HOLD, spindle=True)
    rig.step(100)
    assert np.linalg.norm(rig.tip() - [0, 0, 5]) * 1e3 < MOVE_END_UM
    assert rig.state.spindle_on and rig.robot.spindle_cmd and rig.robot.spindle > 0.9
    rig.command(HOLD, spindle=False)
    rig.step(5)
    assert not rig.robot.spindle_cmd


def test_the_guard_stops_on_silent_force_while_the_spindle_runs(model) -> None:
    rig = BridgeRig(fresh(model))
    rig.command(VELOCITY, velocity=(1.0, 0.0, 0.0), spindle=True)
    rig.step(30)
    assert rig.state.fault == FAULT_NONE
    rig.force_n = None  # the sampler dies
    rig.step(4)
    s = rig.state
    assert s.fault == FAULT_DRIVE and "arm guard" in s.fault_message and not s.spindle_on
    assert not rig.robot.spindle_cmd
    stopped = rig.robot.q.copy()
    rig.command(VELOCITY, velocity=(1.0, 0.0, 0.0), spindle=True)  # ignored while latched
    rig.step(50)
    assert not rig.robot.spindle_cmd
    assert np.abs(rig.robot.q - stopped).max() < 1e-3  # braked within the servo's latency
    rig.force_n = 0.0  # FORCE comes back: a fresh command moves again
    rig.step(5)
    rig.command(VELOCITY, velocity=(1.0, 0.0, 0.0), spindle=True)
    rig.step(30)
    assert rig.state.fault == FAULT_NONE and rig.robot.spindle_cmd and rig.state.moving


def test_the_guard_stops_on_force_over_the_limit_while_moving_down(model) -> None:
    rig = BridgeRig(fresh(model), guard=ArmGuardConfig(hard_limit_n=2.0))
    rig.command(VELOCITY, velocity=(0.0, 0.0, -1.0))
    rig.step(30)
    rig.force_n = 2.5
    rig.step(3)
    z = rig.tip()[2]
    rig.step(30)
    s = rig.state
    assert s.fault == FAULT_DRIVE and "limit" in s.fault_message
    assert z - rig.tip()[2] < 0.02  # no further descent than the servo's latency


def test_the_guard_stops_when_commands_stop_below_the_safe_height(model) -> None:
    rig = BridgeRig(fresh(model))
    rig.command(MOVE_TO, target=(0.0, 0.0, 0.5), max_speed=5.0)
    rig.step(150)
    assert rig.state.fault == FAULT_NONE
    rig.step(80, keepalive_s=None)  # 0.8 s without ARM_COMMAND at z = 0.5 mm
    assert rig.state.fault == FAULT_COMMAND_TIMEOUT and "safe height" in rig.state.fault_message


def test_a_silent_driver_is_a_drive_fault_that_clears_when_it_is_back(model) -> None:
    rig = BridgeRig(fresh(model))
    rig.command(MOVE_TO, target=(2.0, 0.0, 5.0), max_speed=2.0)
    rig.step(20)
    rig.robot.set_fault()  # holds and stops publishing joint states
    rig.step(int(model.control.driver_timeout_s / rig.dt) + 3)
    s = rig.state
    assert s.fault == FAULT_DRIVE and "stopped publishing" in s.fault_message
    rig.robot.clear_fault()
    rig.step(3)
    assert rig.state.fault == FAULT_NONE
    np.testing.assert_allclose(rig.ctrl.q_cmd, rig.robot.q, atol=1e-9)  # holds where it is


def test_a_tracking_error_beyond_the_bound_is_a_drive_fault(model) -> None:
    m = fresh(model)
    m.control.tracking_bound_mm = 0.2
    rig = BridgeRig(m, latency_s=0.2)  # a servo far behind its targets
    rig.command(MOVE_TO, target=(5.0, 0.0, 5.0), max_speed=5.0)
    rig.step(60)
    assert rig.state.fault == FAULT_DRIVE and "tracking error" in rig.state.fault_message


def test_rig_toml_with_the_ros_backend_starts_ards_arm_bridge(tmp_path) -> None:
    from ards.cli import build_parser
    from ards.cli.up import rig_specs

    cfg = tmp_path / "rig.toml"
    cfg.write_text('[arm]\nbackend = "ros"\nprefix = "/denso"\nconfig = "bridge.toml"\n')
    args = build_parser().parse_args(["up", "--config", str(cfg), "--no-operator"])
    specs, _, _, _ = rig_specs(str(cfg), tmp_path, args)
    bridge = next(s for s in specs if s.name == "arm-bridge")
    argv = bridge.argv
    assert argv[argv.index("-m") + 2] == "arm-bridge" and bridge.critical
    assert argv[argv.index("--prefix") + 1] == "/denso"
    assert argv[argv.index("--config") + 1] == "bridge.toml"
    cfg.write_text('[arm]\nbackend = "ros2"\n')
    with pytest.raises(ConfigError, match=r"arm\.backend = 'ros2'"):
        rig_specs(str(cfg), tmp_path, args)


def test_arm_bridge_cli_refuses_a_bad_model_in_one_line(tmp_path) -> None:
    from ards.cli import run

    bad = tmp_path / "robot.toml"
    bad.write_text("[[joints]]\nname = 'j1'\nlower = 1.0\nupper = -1.0\n")
    assert run(["arm-bridge", "--robot", str(bad)]) == 2
    assert run(["arm-bridge", "--robot", str(tmp_path / "missing.toml")]) == 2
