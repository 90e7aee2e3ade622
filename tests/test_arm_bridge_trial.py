"""A whole detachable trial through the arm bridge, in the lockstep runtime: the world's arm is
the joint-space CVR038 robot driven by ``ArmBridge`` (sim_devices.devices.bridge_rig.BridgedArm) on
the trial's bus, so the supervisor's ARM_COMMANDs go through the controller and the joint servos and
its ARM_STATE is the forward kinematics of the measured joints. The trial must end as it does
with the task-space arm (test_trial_scenarios.py): done after one palpation round, detachable,
the press within the force limit plus one control period. No ROS (the in-memory transport)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from ards.bridge.model import default_model_path, load_model
from ards.runtime.lockstep import LockstepConfig
from ards.runtime.trial import run_trial
from test_trial_scenarios import ONE_CONTROL_PERIOD_OVERSHOOT_N, lean_config

from sim_devices.devices.bridge_rig import BridgedArm
from sim_devices.world import World

# Minutes of CPU (the controller steps at every 10 ms of a ~10-minute simulated trial): it runs
# with the bridge's other long tests in `make test-ros`, not in `make test`.
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        os.environ.get("ARDS_ARM_BRIDGE_LONG") != "1",
        reason="minutes: `make test-ros` runs it (ARDS_ARM_BRIDGE_LONG=1)",
    ),
]


def test_a_detachable_trial_through_the_bridge_ends_done_after_one_palpation(
    tmp_path: Path,
) -> None:
    world = World("detachable", 2)
    world.arm = BridgedArm(
        load_model(default_model_path()), world.clock, world.config.arm.start_mm, seed=2
    )
    r = run_trial(
        "detachable",
        2,
        tmp_path,
        config=lean_config(),
        runtime=LockstepConfig(max_sim_time_s=3000.0),
        plots=False,
        world=world,
    )
    assert r["outcome"] == "done", r
    assert r["palpation_rounds"] == 1 and r["repeat_drilling_rounds"] == 0
    assert r["detachable"] is True and r["successful"] is True
    assert r["max_palpation_force_n"] <= 0.40 + ONE_CONTROL_PERIOD_OVERSHOOT_N
    bridge = world.arm.bridge
    assert bridge.targets_sent > 0.9 * r["sim_time_s"] * 100  # a target every driver period
    assert bridge.ctrl.ref.fault == 0, bridge.ctrl.ref.fault_message
