"""Hardware-in-loop: the whole simulated rig as `ards up --sim` starts it (world with the CAN
node, sampler, vision service, supervisor, lcm-logger, each its own process, over udpm LCM on
loopback), watched from here on the same channels.

The watchdogs are the paper's on a host that wakes processes on time; on one that does not (a
shared VM: ``bench/host_latency.py`` measures wake-ups up to a few hundred ms late here) they are
widened to what the host can hold, and a reaction bound is the watchdog plus the host's slack:
the test still shows that the stop comes from the watchdog, just not the 50 ms figure.

The restarted-sampler test runs in every `make test` (about 30 s). The trial tests take minutes
of real time each; they run when ``ARDS_RIG_HIL=1`` is set (`make test-rig`)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from ards import channels
from ards.lcm_bus import Bus
from ards.realtime import wake_latency

pytestmark = pytest.mark.hil
long_run = pytest.mark.skipif(
    os.environ.get("ARDS_RIG_HIL") != "1", reason="minutes of real time: ARDS_RIG_HIL=1 runs it"
)
Command = channels.message_class("supervisor_command_t")
Workflow = channels.message_class("workflow_state_t")
ArmCommand = channels.message_class("arm_command_t")
FORCE_PERIOD_S = 1 / 128


@pytest.fixture(scope="module")
def host_slack_s() -> float:
    """How late this host woke a real-time process in 3 s (three at once, as on the rig)."""
    return max(max(late) for late in wake_latency(procs=3, seconds=3.0, priority=10))


@pytest.fixture(scope="module")
def watchdogs(host_slack_s: float, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The workflow config for the run, the watchdog that a lost stream (sampler: FORCE,
    vision: DEFLECTION) trips, and how long after it the arm's stop may come."""
    path = tmp_path_factory.mktemp("rig") / "workflow.toml"
    if host_slack_s < 0.010:
        path.write_text("")  # the paper's 3 periods, 0.25 s, 0.5 s
        force_s = 3 * FORCE_PERIOD_S
        timeouts = {"sampler": force_s, "vision": 0.5}
        return {"config": path, "timeout_s": timeouts, "margin_s": 0.050 - force_s}
    return _widened(path, host_slack_s)


@pytest.fixture(scope="module")
def wide_watchdogs(host_slack_s: float, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Watchdogs of at least 1 s whatever the probe saw: for the test in every `make test`,
    which is about picking up a restarted sampler, not about the watchdogs. A 3 s probe can miss
    the stalls this VM has dozens of a minute (CI once got the paper's 23 ms and tripped)."""
    return _widened(tmp_path_factory.mktemp("rig") / "workflow.toml", host_slack_s)


def _widened(path: Path, host_slack_s: float) -> dict[str, Any]:
    wide_s = max(1.0, 4 * host_slack_s)
    path.write_text(
        "# a host that wakes processes late: the watchdogs it can hold\n"
        f"[safety]\nforce_timeout_periods = {wide_s / FORCE_PERIOD_S:.0f}\n"
        f"arm_state_timeout_s = {wide_s}\npalpation_deflection_timeout_s = {wide_s}\n"
        f"arm_ack_timeout_s = {wide_s}\n"
    )
    timeouts = {"sampler": wide_s, "vision": wide_s}
    return {"config": path, "timeout_s": timeouts, "margin_s": max(0.05, 2 * host_slack_s)}


class RigRun:
    """`ards up --sim` in the background and a listener on its channels."""

    def __init__(self, url: str, suffix: str, out: Path, config: Path, *args: str) -> None:
        self.suffix, self.out = suffix, out
        cmd = [sys.executable, "-m", "ards", "up", "--sim", "--lcm-url", url]
        cmd += ["--channel-suffix", suffix, "--out", str(out), "--workflow-config", str(config)]
        cmd += ["--json", "--quiet", *args]
        out.parent.mkdir(parents=True, exist_ok=True)
        self.stderr_path = out.parent / f"{out.name}.stderr"  # a file: a pipe could fill and block
        with self.stderr_path.open("w") as err:
            self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err, text=True)
        self.bus = Bus(url, suffix, clock=time.monotonic)
        self.force: list[tuple[float, Any]] = []
        self.deflection: list[tuple[float, Any]] = []
        self.arm_commands: list[tuple[float, Any]] = []
        self.workflow: list[Any] = []
        self.workflow_t: list[float] = []
        self.bus.subscribe(channels.FORCE, lambda m: self.force.append((time.monotonic(), m)))
        self.bus.subscribe(
            channels.DEFLECTION, lambda m: self.deflection.append((time.monotonic(), m))
        )
        self.bus.subscribe(
            channels.ARM_COMMAND, lambda m: self.arm_commands.append((time.monotonic(), m))
        )
        self.bus.subscribe(channels.WORKFLOW, self._on_workflow)

    def _on_workflow(self, msg: Any) -> None:
        self.workflow.append(msg)
        self.workflow_t.append(time.monotonic())

    def phase_at(self, t: float) -> int | None:
        i = next(
            (k for k in range(len(self.workflow_t) - 1, -1, -1) if self.workflow_t[k] <= t), None
        )
        return None if i is None else self.workflow[i].phase

    def wait(self, what: str, cond: Any, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not cond():
            if self.proc.poll() is not None:
                raise AssertionError(f"ards up ended while waiting for {what}: {self.finish()}")
            if time.monotonic() > deadline:
                raise AssertionError(f"no {what} within {timeout_s:.0f} s")
            self.bus.handle(0.05)

    def phase(self) -> int | None:
        return self.workflow[-1].phase if self.workflow else None

    def command(self, command: int) -> None:
        msg = Command()
        msg.utime = int(time.monotonic() * 1e6)
        msg.command = command
        msg.arg = "test"
        self.bus.publish(channels.SUPERVISOR_COMMAND, msg)

    def pid_of(self, name: str) -> int:
        """The pid of this run's ``ards NAME`` process (read from /proc: no procps needed)."""
        pids = []
        for entry in Path("/proc").iterdir():
            try:
                argv = (entry / "cmdline").read_bytes().split(b"\0")
            except (OSError, ValueError):
                continue
            words = [a.decode(errors="replace") for a in argv]
            ours = "ards" in words and self.suffix in words
            if ours and words[words.index("ards") + 1 :][:1] == [name]:
                pids.append(int(entry.name))
        assert len(pids) == 1, f"{name}: {pids}"
        return pids[0]

    def finish(self, timeout_s: float = 60.0) -> dict[str, Any]:
        if self.proc.poll() is None:
            self.command(Command.COMMAND_STOP)
        try:
            out, _ = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.send_signal(signal.SIGINT)
            out, _ = self.proc.communicate(timeout=30)
        self.bus.drain()
        try:
            return json.loads(out)
        except json.JSONDecodeError:
            return {"stdout": out[-2000:], "stderr": self.stderr_path.read_text()[-2000:]}


def test_a_restarted_sampler_is_picked_up_without_restarting_the_supervisor(
    udpm_url: str, suffix: str, tmp_path: Path, wide_watchdogs: dict[str, Any]
) -> None:
    config = wide_watchdogs["config"]
    run = RigRun(udpm_url, suffix, tmp_path / "run", config, "--wait-for-start")
    try:
        run.wait("FORCE and WORKFLOW", lambda: len(run.force) > 100 and run.workflow, 90)
        supervisor = run.pid_of("supervisor")
        os.kill(run.pid_of("sampler"), signal.SIGKILL)
        killed_at = time.monotonic()
        run.wait("a second", lambda: time.monotonic() > killed_at + 1.0, 5)
        n = len(run.force)
        assert run.force[-1][0] < killed_at + 0.2, "FORCE went on after the sampler died"
        run.wait("FORCE from the restarted sampler", lambda: len(run.force) > n + 100, 30)
        assert run.pid_of("supervisor") == supervisor
        run.command(Command.COMMAND_START)
        run.wait("the trial to start", lambda: run.phase() == Workflow.PHASE_BASELINE, 15)
        t_started = time.monotonic()
        run.wait("5 s of the trial", lambda: time.monotonic() > t_started + 5.0, 30)
        assert run.phase() == Workflow.PHASE_BASELINE, run.workflow[-1].message
    finally:
        result = run.finish()
    assert result.get("supervisor", {}).get("trip_reason", "") == "", result


def _stop_after(run: RigRun, t: float) -> float | None:
    stops = (ArmCommand.MODE_STOP, ArmCommand.MODE_RETRACT)
    return next((ts for ts, m in run.arm_commands if ts > t and m.mode in stops), None)


@long_run
def test_detachable_run_ends_done_and_replays_to_the_same_decisions(
    udpm_url: str, suffix: str, tmp_path: Path, watchdogs: dict[str, Any]
) -> None:
    run = RigRun(
        udpm_url, suffix, tmp_path / "run", watchdogs["config"], "--scenario", "detachable"
    )
    run.wait("the end of the trial", lambda: run.proc.poll() is not None, 600)
    result = run.finish()
    sup = result["supervisor"]
    assert sup["outcome"] == "done" and sup["palpation_rounds"] == 1, result
    assert sup["repeat_drilling_rounds"] == 0
    log = str(tmp_path / "run" / "trial.lcmlog")
    replay_cmd = [sys.executable, "-m", "ards", "replay", log, "--channel-suffix", suffix]
    replay = subprocess.run(
        [*replay_cmd, "--config", str(watchdogs["config"]), "--json"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    report = json.loads(replay.stdout)
    assert report["same_decisions"], report
    assert report["decisions"] >= 5


@long_run
def test_near_complete_attached_press_stops_at_the_force_limit_then_repeat_drills(
    udpm_url: str, suffix: str, tmp_path: Path, watchdogs: dict[str, Any]
) -> None:
    run = RigRun(
        udpm_url, suffix, tmp_path / "run", watchdogs["config"],
        "--scenario", "near-complete-attached", "--seed", "1",
    )  # fmt: skip
    try:
        run.wait("repeat drilling", lambda: run.phase() == Workflow.PHASE_REPEAT_DRILLING, 900)
    finally:
        run.finish()
    results = [m for m in run.workflow if m.phase == Workflow.PHASE_PALPATION]
    last = results[-1]
    assert Workflow.RESULT_NON_DETACHABLE in list(last.palpation_result)
    messages = {m.message for m in run.workflow}
    assert any("force limit" in s for s in messages), sorted(messages)[-10:]
    pressing = [m.force_n for ts, m in run.force if run.phase_at(ts) == Workflow.PHASE_PALPATION]
    assert pressing and max(abs(f) for f in pressing) < 0.40 + 0.05  # + one period's rise


@long_run
@pytest.mark.parametrize("victim", ["sampler", "vision"])
def test_losing_a_stream_during_palpation_stops_the_arm(
    victim: str, udpm_url: str, suffix: str, tmp_path: Path, watchdogs: dict[str, Any]
) -> None:
    run = RigRun(
        udpm_url, suffix, tmp_path / "run", watchdogs["config"], "--scenario", "detachable"
    )
    try:
        run.wait("palpation", lambda: run.phase() == Workflow.PHASE_PALPATION, 400)
        t_palpation = time.monotonic()
        run.wait("the first descent", lambda: time.monotonic() > t_palpation + 3.0, 10)
        os.kill(run.pid_of(victim), signal.SIGKILL)
        stream = run.force if victim == "sampler" else run.deflection
        t_kill = time.monotonic()
        run.wait("the arm stop", lambda: _stop_after(run, t_kill) is not None, 30)
    finally:
        result = run.finish()
    last = max(ts for ts, _ in stream if ts <= t_kill + 0.5)
    reaction = _stop_after(run, t_kill) - last
    print(
        f"\n{victim} killed: arm stop {reaction * 1e3:.0f} ms after its last message; {watchdogs}"
    )
    timeout = watchdogs["timeout_s"][victim]
    assert timeout * 0.5 <= reaction <= timeout + watchdogs["margin_s"], (reaction, watchdogs)
    sup = result.get("supervisor", {})
    assert sup.get("outcome") == "aborted" and sup.get("trip_reason"), result
