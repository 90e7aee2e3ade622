"""The rig launcher: starts processes, ends the run on the right exit, stops whole process
groups (a wrapper's own child too), and the health monitor's rates."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest
from ards import channels
from ards.lcm_bus import Bus
from ards.rig.health import HealthMonitor
from ards.rig.launcher import Launcher, ProcSpec
from fake_clock import FakeClock

PY = sys.executable


def sleeper(name: str, seconds: float, **kw) -> ProcSpec:
    return ProcSpec(name, [PY, "-c", f"import time; time.sleep({seconds})"], **kw)


def test_run_ends_when_the_supervisor_exits_and_stops_the_rest(tmp_path: Path) -> None:
    la = Launcher([sleeper("world", 60), sleeper("supervisor", 0.5, ends_run=True)], tmp_path)
    t0 = time.monotonic()
    reason = la.run(poll_s=0.05)
    assert reason == "supervisor ended (exit 0)"
    assert time.monotonic() - t0 < 10
    assert all(not c.alive for c in la.children)
    assert (tmp_path / "world.log").exists()


def test_a_critical_death_ends_the_run(tmp_path: Path) -> None:
    crash = ProcSpec("world", [PY, "-c", "import sys; sys.exit(3)"], critical=True)
    la = Launcher([crash, sleeper("supervisor", 60, ends_run=True)], tmp_path)
    reason = la.run(poll_s=0.05)
    assert reason.startswith("world died (exit 3)")


def test_a_process_with_restart_is_started_again_after_its_delay(tmp_path: Path) -> None:
    code = "import time; print('up', flush=True); time.sleep(0.3)"  # dies after 0.3 s each time
    flaky = ProcSpec("sampler", [PY, "-c", code], restart_after_s=0.2)
    la = Launcher([flaky, sleeper("supervisor", 2.0, ends_run=True)], tmp_path)
    assert la.run(poll_s=0.02) == "supervisor ended (exit 0)"
    restarts = la.child("sampler").restarts
    assert 2 <= restarts <= 5  # 0.3 s up + 0.2 s down: about 4 in 2 s
    assert (tmp_path / "sampler.log").read_text().count("up") == restarts + 1  # one log, appended


def test_stop_reaches_a_grandchild(tmp_path: Path) -> None:
    pidfile = tmp_path / "grandchild.pid"
    # A wrapper that starts its own long-running child (as the lcm wheel's console scripts do).
    code = (
        "import subprocess, sys, time; "
        f"p = subprocess.Popen([{PY!r}, '-c', 'import time; time.sleep(60)']); "
        f"open({str(pidfile)!r}, 'w').write(str(p.pid)); time.sleep(60)"
    )
    la = Launcher(
        [ProcSpec("wrapper", [PY, "-c", code]), sleeper("supervisor", 1.5, ends_run=True)], tmp_path
    )
    la.run(poll_s=0.05)
    pid = int(pidfile.read_text())
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    else:
        pytest.fail("the wrapper's child outlived the launcher's stop")


def test_a_gate_holds_a_process_back_until_ready(tmp_path: Path) -> None:
    ready = {"t": time.monotonic() + 0.5}
    la = Launcher(
        [sleeper("supervisor", 0.1, ends_run=True, gate=lambda: time.monotonic() > ready["t"])],
        tmp_path,
    )
    t0 = time.monotonic()
    la.run(poll_s=0.05)
    assert time.monotonic() - t0 >= 0.5
    la2 = Launcher([sleeper("supervisor", 0.1, gate=lambda: False, gate_timeout_s=0.2)], tmp_path)
    assert "did not become ready" in la2.run(poll_s=0.05)


def test_health_rates_and_steady_streams() -> None:
    t = FakeClock(0.0)
    bus = Bus("memq://", clock=t)
    health = HealthMonitor(bus, t, window_s=1.0)
    force = channels.message_class("force_sample_t")()
    arm = channels.message_class("arm_state_t")()
    for i in range(256):  # 2 s of FORCE at 128 Hz, ARM_STATE at 100 Hz
        t.t = i / 128
        bus.publish(channels.FORCE, force)
        if i % 128 < 100:
            bus.publish(channels.ARM_STATE, arm)
        bus.drain()
    assert health.rate_hz(channels.FORCE) == pytest.approx(128, abs=2)
    assert health.streams_steady()
    t.t += 2.0  # silence
    assert health.rate_hz(channels.FORCE) == 0 and not health.streams_steady()
    assert "force" in health.line() and "workflow: waiting" in health.line()
