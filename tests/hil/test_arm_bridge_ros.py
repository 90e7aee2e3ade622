"""The arm bridge over ROS 1, hardware-in-loop: a ROS master of the test's own, the joint-space
simulated robot behind SmartArmStack's topics (`ards sim arm --arm ros`), `ards arm-bridge`
between ROS and LCM, each its own process; and a whole `ards up --sim --arm ros` trial.

They need Debian's ROS 1 packages (`ARDS_SETUP_EXTRAS=ros bash scripts/setup.sh`) and minutes of
real time: `make test-ros` runs them (ARDS_ARM_BRIDGE_LONG=1)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ards import channels
from ards.auth import Authenticator, write_key_file
from ards.bridge.ros1 import local_master
from ards.lcm_bus import Bus
from test_rig_hil import RigRun, _widened  # the rig HIL's harness, same directory

pytestmark = [
    pytest.mark.hil,
    pytest.mark.ros,
    pytest.mark.skipif(
        os.environ.get("ARDS_ARM_BRIDGE_LONG") != "1" or shutil.which("rosmaster") is None,
        reason="needs ROS 1 and minutes of real time: `make test-ros`",
    ),
]
ArmCommand = channels.message_class("arm_command_t")
ArmState = channels.message_class("arm_state_t")
Force = channels.message_class("force_sample_t")
BRIDGE_CONFIG = Path(__file__).parents[2] / "deploy" / "rig" / "arm-bridge-slow-host.toml"


class RosRig:
    """rosmaster + the simulated robot + the bridge, and an LCM listener/commander."""

    def __init__(self, url: str, suffix: str, out: Path) -> None:
        out.mkdir(parents=True, exist_ok=True)
        master, ros_env = local_master(out / "ros")
        env = os.environ | ros_env
        key = write_key_file(out / "rig.key", force=True)  # the rig's own key, for this run
        lcm = ["--lcm-url", url, "--channel-suffix", suffix, "--key-file", str(key)]
        ards = [sys.executable, "-m", "ards"]
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs = out
        self._start("rosmaster", master, env)
        time.sleep(1.0)
        self._start("world", [*ards, "sim", "arm", "--arm", "ros", *lcm], env)
        self._start("bridge", [*ards, "arm-bridge", *lcm, "--config", str(BRIDGE_CONFIG)], env)
        self.bus = Bus(url, suffix, clock=time.monotonic, auth=Authenticator.from_key_file(key))
        self.states: list[Any] = []
        self.bus.subscribe(channels.ARM_STATE, self.states.append)
        self.seq = 0

    def _start(self, name: str, argv: list[str], env: dict[str, str]) -> None:
        with (self.logs / f"{name}.log").open("wb") as log:
            self.procs[name] = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=env)

    def pump(self, seconds: float, command: Any = None) -> None:
        """Feed FORCE at 128 Hz (the arm-side guard wants it) and re-send ``command`` at 5 Hz."""
        end, next_cmd = time.monotonic() + seconds, 0.0
        while time.monotonic() < end:
            f = Force()
            f.utime = int(time.monotonic() * 1e6)
            self.bus.publish(channels.FORCE, f)
            if command is not None and time.monotonic() >= next_cmd:
                command.utime = int(time.monotonic() * 1e6)
                self.bus.publish(channels.ARM_COMMAND, command)
                next_cmd = time.monotonic() + 0.2
            self.bus.handle(1 / 128)
            self.bus.drain()

    def command(self, mode: int, **kw: Any) -> Any:
        self.seq += 1
        m = ArmCommand()
        m.seq, m.mode = self.seq, mode
        m.target_mm = list(kw.get("target", (0.0, 0.0, 0.0)))
        m.velocity_mm_s = [0.0, 0.0, 0.0]
        m.max_speed_mm_s = kw.get("max_speed", 0.0)
        m.spindle_on = kw.get("spindle", False)
        return m

    def close(self) -> None:
        for name in ("bridge", "world", "rosmaster"):
            p = self.procs[name]
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()


def test_the_bridge_drives_the_simulated_robot_over_ros(
    udpm_url: str, suffix: str, tmp_path: Path
) -> None:
    rig = RosRig(udpm_url, suffix, tmp_path)
    try:
        rig.pump(20.0)  # rospy and the world start (slowly on a loaded host)
        assert rig.states, (tmp_path / "bridge.log").read_text()[-2000:]
        np.testing.assert_allclose(rig.states[-1].tip_mm, [0.0, 0.0, 5.0], atol=1e-3)
        move = rig.command(ArmCommand.MODE_MOVE_TO, target=(2.0, -1.0, 2.0), max_speed=4.0)
        rig.pump(4.0, move)
        s = rig.states[-1]
        assert s.seq_ack == move.seq and not s.moving and s.fault == 0, s.fault_message
        assert np.linalg.norm(np.subtract(s.tip_mm, [2.0, -1.0, 2.0])) * 1e3 < 5.0
        spin = rig.command(ArmCommand.MODE_HOLD, spindle=True)
        rig.pump(1.0, spin)
        assert rig.states[-1].spindle_on
        rig.procs["world"].kill()  # the robot driver dies
        rig.procs["world"].wait()
        n = len(rig.states)
        rig.pump(3.0, spin)
        after = rig.states[n:]
        assert after, "the bridge stopped publishing ARM_STATE with its driver"
        last = after[-1]
        assert last.fault == ArmState.FAULT_DRIVE and "joint states" in last.fault_message
        assert not last.spindle_on
    finally:
        rig.close()


def test_a_detachable_trial_over_ros_ends_done(udpm_url: str, suffix: str, tmp_path: Path) -> None:
    from ards.realtime import wake_latency

    # The watchdogs of streams other than the arm's (FORCE, DEFLECTION) are not what this test is
    # about: widened to at least 10 s, so the cameras' rendering on a loaded host (which starved
    # DEFLECTION for 1 s, then 3 s, during presses here at loads of 16-30 on 2 cores) does not
    # end the trial. The arm's own faults and the bridge's guard still end it.
    slack = max(max(late) for late in wake_latency(procs=3, seconds=3.0, priority=10))
    workflow = _widened(tmp_path / "workflow.toml", max(slack, 2.5))["config"]
    with workflow.open("a") as f:  # still [safety]: the vision baseline's first frame, too
        f.write("startup_timeout_s = 30.0\n")
    run = RigRun(
        udpm_url, suffix, tmp_path / "run", workflow,
        "--scenario", "detachable", "--arm", "ros", "--arm-config", str(BRIDGE_CONFIG),
    )  # fmt: skip
    run.wait("the end of the trial", lambda: run.proc.poll() is not None, 900)
    result = run.finish()
    sup = result["supervisor"]
    assert sup["outcome"] == "done", result
    assert sup["palpation_rounds"] >= 1 and not sup.get("trip_reason"), result
