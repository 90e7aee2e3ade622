"""Hardware-in-loop: the whole simulated rig as `ards up --sim` starts it (world with the CAN
node, sampler, vision service, supervisor, lcm-logger, each its own process, over udpm LCM on
loopback), watched from here on the same channels.

The watchdogs are the paper's on a host that wakes processes on time; on one that does not (a
shared VM: ``bench/host_latency.py`` measures wake-ups up to a few hundred ms late here) they are
widened to what the host can hold, and a reaction bound is the watchdog plus the host's slack:
the test still shows that the stop comes from the watchdog, just not the 50 ms figure.

The restarted-sampler test runs in every `make test` (about 30 s). The trial tests take minutes
of real time each; they run when ``ARDS_RIG_HIL=1`` is set (`make test-rig`): among them, the
supervisor or the sampler killed (SIGKILL) or frozen (SIGSTOP) in the middle of a press, and the
sim arm's own guard stopping the arm within its window."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from ards import channels
from ards.auth import Authenticator, read_log, write_key_file
from ards.lcm_bus import Bus
from ards.realtime import wake_latency
from ards.workflow import WorkflowConfig

pytestmark = pytest.mark.hil
long_run = pytest.mark.skipif(
    os.environ.get("ARDS_RIG_HIL") != "1", reason="minutes of real time: ARDS_RIG_HIL=1 runs it"
)
Command = channels.message_class("supervisor_command_t")
Workflow = channels.message_class("workflow_state_t")
ArmCommand = channels.message_class("arm_command_t")
ArmState = channels.message_class("arm_state_t")
FORCE_PERIOD_S = 1 / 128


@pytest.fixture(scope="module")
def host_slack_s() -> float:
    """How late this host woke a real-time process in 3 s (three at once, as on the rig)."""
    return max(max(late) for late in wake_latency(procs=3, seconds=3.0, priority=10))


@pytest.fixture(scope="module")
def watchdogs(host_slack_s: float, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The workflow config for the run, the watchdog that a lost stream (sampler: FORCE,
    vision: DEFLECTION) trips, and how long after it the arm's stop may come; the world config
    with the sim arm's own guard (FORCE silence, command timeout) to match."""
    path = tmp_path_factory.mktemp("rig") / "workflow.toml"
    if host_slack_s < 0.010:
        path.write_text("")  # the defaults: 2.5 periods, 0.25 s, 0.5 s
        path.with_name("world.toml").write_text("")  # the guard's 3 periods and 0.5 s
        force_s = WorkflowConfig().safety.force_timeout_s
        timeouts = {"sampler": force_s, "vision": 0.5}
        return {
            "config": path,
            "world_config": path.with_name("world.toml"),
            "timeout_s": timeouts,
            "guard_s": {"force": force_s, "command": 0.5},
            "margin_s": 0.050 - force_s,
        }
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
    world = path.with_name("world.toml")
    world.write_text(
        f"[arm.guard]\nforce_silence_periods = {wide_s / FORCE_PERIOD_S:.0f}\n"
        f"command_timeout_s = {wide_s}\n"
    )
    timeouts = {"sampler": wide_s, "vision": wide_s}
    return {
        "config": path,
        "world_config": world,
        "timeout_s": timeouts,
        "guard_s": {"force": round(wide_s / FORCE_PERIOD_S) * FORCE_PERIOD_S, "command": wide_s},
        "margin_s": max(0.05, 2 * host_slack_s),
    }


class RigRun:
    """`ards up --sim` in the background and a listener on its channels."""

    def __init__(
        self, url: str, suffix: str, out: Path, config: Path, *args: str, world_config: Path
    ) -> None:
        self.suffix, self.out = suffix, out
        out.parent.mkdir(parents=True, exist_ok=True)
        # The rig's key, shared with this listener (authentication is on, as on a real rig).
        self.key_file = write_key_file(out.parent / f"{out.name}.key", force=True)
        cmd = [sys.executable, "-m", "ards", "up", "--sim", "--lcm-url", url]
        cmd += ["--channel-suffix", suffix, "--out", str(out), "--workflow-config", str(config)]
        cmd += ["--key-file", str(self.key_file), "--world-config", str(world_config)]
        cmd += ["--json", "--quiet", *args]
        self.stderr_path = out.parent / f"{out.name}.stderr"  # a file: a pipe could fill and block
        with self.stderr_path.open("w") as err:
            self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err, text=True)
        auth = Authenticator.from_key_file(self.key_file)
        self.bus = Bus(url, suffix, clock=time.monotonic, auth=auth)
        self.force: list[tuple[float, Any]] = []
        self.deflection: list[tuple[float, Any]] = []
        self.arm_commands: list[tuple[float, Any]] = []
        self.arm_states: list[tuple[float, Any]] = []
        self.workflow: list[Any] = []
        self.workflow_t: list[float] = []
        self.bus.subscribe(channels.FORCE, lambda m: self.force.append((time.monotonic(), m)))
        self.bus.subscribe(
            channels.DEFLECTION, lambda m: self.deflection.append((time.monotonic(), m))
        )
        self.bus.subscribe(
            channels.ARM_COMMAND, lambda m: self.arm_commands.append((time.monotonic(), m))
        )
        self.bus.subscribe(
            channels.ARM_STATE, lambda m: self.arm_states.append((time.monotonic(), m))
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
    config, world = wide_watchdogs["config"], wide_watchdogs["world_config"]
    run = RigRun(udpm_url, suffix, tmp_path / "run", config, "--wait-for-start", world_config=world)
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
        udpm_url, suffix, tmp_path / "run", watchdogs["config"], "--scenario", "detachable",
        "--record-frames", world_config=watchdogs["world_config"],
    )  # fmt: skip
    run.wait("the end of the trial", lambda: run.proc.poll() is not None, 600)
    result = run.finish()
    sup = result["supervisor"]
    assert sup["outcome"] == "done" and sup["palpation_rounds"] == 1, result
    assert sup["repeat_drilling_rounds"] == 0
    log = str(tmp_path / "run" / "trial.lcmlog")
    replay_cmd = [sys.executable, "-m", "ards", "replay", log, "--channel-suffix", suffix]
    # With the frames `ards vision --record` saved: a fresh detector on them gives the logged dD.
    replay_cmd += ["--frames", str(tmp_path / "run" / "frames")]
    replay = subprocess.run(
        [*replay_cmd, "--config", str(watchdogs["config"]), "--json"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    report = json.loads(replay.stdout)
    assert report["same_decisions"], report
    assert report["decisions"] >= 5
    assert report["detector_frames"] >= 3 and report["detector_state_mismatches"] == 0, report
    assert report["detector_max_diff_mm"] is not None and report["detector_max_diff_mm"] < 1e-6
    # The frames `ards vision --record` saved go through a fresh detector to the logged dD.
    frames = subprocess.run(
        [*replay_cmd, "--frames", str(tmp_path / "run" / "frames"), "--json"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    detector = json.loads(frames.stdout)
    assert detector["detector_frames"] >= 3, detector
    assert detector["detector_state_mismatches"] == 0, detector
    assert detector["detector_max_diff_mm"] is not None and detector["detector_max_diff_mm"] < 1e-6


@long_run
def test_near_complete_attached_press_stops_at_the_force_limit_then_repeat_drills(
    udpm_url: str, suffix: str, tmp_path: Path, watchdogs: dict[str, Any]
) -> None:
    run = RigRun(
        udpm_url, suffix, tmp_path / "run", watchdogs["config"],
        "--scenario", "near-complete-attached", "--seed", "1",
        world_config=watchdogs["world_config"],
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
        udpm_url, suffix, tmp_path / "run", watchdogs["config"], "--scenario", "detachable",
        world_config=watchdogs["world_config"],
    )  # fmt: skip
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


def _wait_all(runs: list[RigRun], what: str, cond: Any, timeout_s: float) -> None:
    """Handle every run's listener until ``cond()``; a run that ends meanwhile is a failure
    unless ``cond`` allows it."""
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"no {what} within {timeout_s:.0f} s")
        for r in runs:
            r.bus.handle(0.01)


@long_run
def test_two_rigs_with_different_keys_on_one_group_and_channel_names_do_not_cross_talk(
    udpm_url: str, suffix: str, tmp_path: Path, wide_watchdogs: dict[str, Any]
) -> None:
    """Two simulated rigs side by side on the same multicast group with the same channel names
    (a second rig in the lab left on the defaults), each with its own key. Rig A's operator
    starts A: B stays idle; B is started; A's operator stops A: B runs on; B's stops B. Each rig
    ends its own trial on its own command, no watchdog trips, and each counts the other's
    messages as refused instead of acting on them. The watchdogs are the wide ones (this is about
    cross-talk, not reaction times: two rigs are twice the load on this 2-core host), and so are
    the vision path's start-up and crack-monitor timeouts (four cameras rendered)."""
    text = wide_watchdogs["config"].read_text()
    if "[safety]" not in text:
        text += "[safety]\n"
    config = tmp_path / "workflow.toml"
    config.write_text(text + "startup_timeout_s = 60.0\ndrilling_deflection_timeout_s = 30.0\n")
    idle, stopped = Workflow.PHASE_IDLE, Workflow.PHASE_ABORTED
    world = wide_watchdogs["world_config"]
    a = RigRun(udpm_url, suffix, tmp_path / "a", config, "--scenario", "detachable",
               "--wait-for-start", world_config=world)  # fmt: skip
    b = RigRun(udpm_url, suffix, tmp_path / "b", config, "--scenario", "detachable",
               "--seed", "2", "--wait-for-start", world_config=world)  # fmt: skip
    runs = [a, b]
    try:
        _wait_all(runs, "WORKFLOW from both rigs", lambda: bool(a.workflow and b.workflow), 300)
        a.command(Command.COMMAND_START)
        _wait_all(runs, "rig A's start", lambda: a.phase() not in (None, idle), 60)
        t = time.monotonic()
        _wait_all(runs, "3 s", lambda: time.monotonic() > t + 3.0, 10)
        assert b.phase() == idle, "rig A's START started rig B"
        assert {m.phase for m in b.workflow} == {idle}  # B's listener never saw A's phases
        b.command(Command.COMMAND_START)
        _wait_all(runs, "rig B's start", lambda: b.phase() not in (None, idle), 60)
        t = time.monotonic()
        _wait_all(runs, "10 s of both trials", lambda: time.monotonic() > t + 10.0, 30)
        a.command(Command.COMMAND_STOP)
        _wait_all(runs, "rig A's end", lambda: a.proc.poll() is not None, 120)
        assert b.proc.poll() is None and b.phase() != stopped, "rig A's STOP stopped rig B"
        b.command(Command.COMMAND_STOP)
        _wait_all(runs, "rig B's end", lambda: b.proc.poll() is not None, 120)
    finally:
        results = [a.finish(), b.finish()]
    for run, result in zip(runs, results):
        sup = result["supervisor"]
        assert (sup["outcome"], sup["trip_reason"]) == ("aborted", ""), (sup, run.out)
        assert run.workflow[-1].message == "stopped by the operator"
        # The other rig's FORCE and ARM_STATE reached this rig's supervisor and were refused.
        refused = sup["auth"]["refused"]
        assert refused.get("FORCE/bad_tag", 0) > 100 and refused.get("ARM_STATE/bad_tag", 0) > 100
        assert not any(k.endswith("/untagged") for k in refused), refused
        # It took FORCE from one sender, its own rig's sampler (two if that one was restarted).
        senders = {k for k in sup["auth"]["accepted_by_sender"] if k.startswith("FORCE/")}
        assert 1 <= len(senders) <= 2, senders
        assert run.bus.stats.refused[channels.WORKFLOW, "bad_tag"] > 0  # the listener's view too
        # The run's report holds its own trial only: the logger recorded both rigs' WORKFLOW.
        summary = json.loads((run.out / "report" / "summary.json").read_text())
        reported = summary["extra"]["log_events"]["WORKFLOW"]
        logged = sum(ch == "WORKFLOW" for _, ch, _ in read_log(run.out / "trial.lcmlog", suffix))
        assert 0 < reported < logged, (reported, logged)


# --- the arm's own guard (issue 14): the arm stops by itself when what commands it, or what
# tells it the force, is gone in the middle of a press.


def _guard_run(
    udpm_url: str, suffix: str, tmp_path: Path, watchdogs: dict[str, Any], *args: str
) -> RigRun:
    """A detachable trial with a short touch-off (8 points), whose supervisor watches FORCE for
    twice as long as the sim arm's guard does: so the guard, not the supervisor, is what stops
    the arm when FORCE goes."""
    t, g = watchdogs["timeout_s"], watchdogs["guard_s"]
    config = tmp_path / "workflow-guard.toml"
    config.write_text(
        "[touch_off]\nring_points = 4\n[safety]\n"
        f"force_timeout_periods = {2 * g['force'] / FORCE_PERIOD_S:.0f}\n"
        f"arm_state_timeout_s = {max(0.25, t['vision'])}\n"
        # The vision service is not under test here, and a loaded host starves it of CPU.
        f"palpation_deflection_timeout_s = {max(5.0, 2 * t['vision'])}\n"
    )
    out = tmp_path / "run"
    return RigRun(
        udpm_url, suffix, out, config, "--scenario", "detachable", *args,
        world_config=watchdogs["world_config"],
    )  # fmt: skip


def _press_under_way(run: RigRun) -> float:
    """Wait until the first press of the palpation round descends; its start time."""
    run.wait("palpation", lambda: run.phase() == Workflow.PHASE_PALPATION, 400)

    def press_start() -> float | None:  # the press: a move_to at the palpation speed
        return next(
            (ts for ts, m in run.arm_commands
             if m.mode == ArmCommand.MODE_MOVE_TO and 0 < m.max_speed_mm_s <= 0.05 + 1e-9),
            None,
        )  # fmt: skip

    run.wait("a press", lambda: press_start() is not None, 120)
    t_press = press_start()
    assert t_press is not None
    run.wait("the press's descent", lambda: time.monotonic() > t_press + 0.5, 5)
    assert run.arm_states[-1][1].tip_velocity_mm_s[2] < 0, "the press is not descending"
    return t_press


def _guard_stop(run: RigRun, after: float, bound_s: float) -> tuple[float, Any]:
    def first() -> tuple[float, Any] | None:
        return next(
            ((ts, m) for ts, m in run.arm_states if ts > after and m.fault == ArmState.FAULT_GUARD),
            None,
        )

    run.wait("the arm guard's stop", lambda: first() is not None, bound_s + 10)
    stop = first()
    assert stop is not None
    run.wait("a while after it", lambda: time.monotonic() > stop[0] + 0.5, 5)
    return stop


def _assert_stopped_a_descent(run: RigRun, t_fault: float, fault: Any) -> None:
    before = [m for ts, m in run.arm_states if ts < t_fault]
    assert before and before[-1].tip_velocity_mm_s[2] < 0, "the arm was not descending"
    after = [m for ts, m in run.arm_states if ts >= t_fault]
    # A controlled stop from 0.05 mm/s: it never goes lower than where the fault found it.
    assert min(m.tip_mm[2] for m in after) >= fault.tip_mm[2] - 0.01
    assert not fault.spindle_on


# How late this shared VM woke a process at worst (deploy/rig/README.md: up to 230 ms), which a
# 3 s probe misses: the world process may read the victim's last message that late, and the
# guard's window starts when it reads it.
HOST_STALL_S = 0.25


def _bound(watchdogs: dict[str, Any], timeout_s: float) -> float:
    # The guard's window, the host's slack, one physics step (the check) and one ARM_STATE
    # period (the report) after it.
    return timeout_s + max(watchdogs["margin_s"], HOST_STALL_S) + 0.02


# What the guard watches when each victim goes: its window, the stream whose last message starts
# it, and what its reason says.
GUARD_CASES = {
    "supervisor": ("command", "arm_commands", r"no ARM_COMMAND for ([0-9.]+) s"),
    "sampler": ("force", "force", r"no FORCE sample for ([0-9]+) ms"),
}


@long_run
@pytest.mark.parametrize("how", ["SIGKILL", "SIGSTOP"])
@pytest.mark.parametrize("victim", ["supervisor", "sampler"])
def test_the_arm_stops_by_itself_when_the_supervisor_or_the_sampler_goes_in_a_press(
    victim: str, how: str, udpm_url: str, suffix: str, tmp_path: Path, wide_watchdogs: dict
) -> None:
    # At least 1 s whatever the 3 s probe saw: a stall it missed would trip the guard at the
    # paper's 23 ms before the press (the stop must come from the victim's silence).
    watchdogs = wide_watchdogs
    window, stream_name, says = GUARD_CASES[victim]
    timeout = watchdogs["guard_s"][window]
    run = _guard_run(udpm_url, suffix, tmp_path, watchdogs)
    frozen: list[int] = []
    try:
        _press_under_way(run)
        pid = run.pid_of(victim)
        if victim == "supervisor" and how == "SIGKILL":
            # `ards up` ends the whole rig when its supervisor exits: freeze the launcher, as if
            # the rig ran under systemd, so the arm is left alone with nobody commanding it.
            os.kill(run.proc.pid, signal.SIGSTOP)
            frozen.append(run.proc.pid)
        os.kill(pid, getattr(signal, how))
        if how == "SIGSTOP":
            frozen.append(pid)
        t_kill = time.monotonic()
        t_fault, fault = _guard_stop(run, t_kill, _bound(watchdogs, timeout))
    finally:
        for frozen_pid in frozen:  # woken (a SIGKILLed one is gone), whatever happened
            with contextlib.suppress(ProcessLookupError):
                os.kill(frozen_pid, signal.SIGCONT)
        result = run.finish()
    # On the messages' own clocks (one host: every utime is its time.monotonic()), not this
    # listener's arrival times, which a loaded host delays by more than the margin.
    stream: list[tuple[float, Any]] = getattr(run, stream_name)
    reaction = (fault.utime - max(m.utime for _, m in stream if m.utime < fault.utime)) * 1e-6
    heard = t_fault - max(ts for ts, _ in stream if ts < t_fault)
    print(
        f"\n{victim} {how}: arm guard stop {reaction * 1e3:.0f} ms after its last message "
        f"({heard * 1e3:.0f} ms as heard here); {watchdogs}"
    )
    assert 0.5 * timeout <= reaction <= _bound(watchdogs, timeout), (reaction, watchdogs)
    # The silence the guard itself measured when it stopped the arm: its window, to within its
    # check at every 10 ms physics step.
    said = re.search(says, fault.fault_message)
    assert said, fault.fault_message
    silence_s = float(said.group(1)) * (1e-3 if window == "force" else 1.0)
    assert timeout <= silence_s <= timeout + 0.02, (fault.fault_message, timeout)
    _assert_stopped_a_descent(run, t_fault, fault)
    sup = result.get("supervisor", {})
    if victim == "sampler":  # it watches FORCE for twice as long: the guard's stop tripped it
        assert sup.get("trip_reason", "").startswith("arm fault 4: arm guard stop"), result
    if how == "SIGSTOP" or victim == "sampler":  # the supervisor, alive, then ends the trial
        assert sup.get("outcome") == "aborted" and sup.get("trip_reason"), result
