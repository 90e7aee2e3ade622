"""Hardware-in-loop: the sampler as its own process, publishing over udpm LCM on loopback, read
here; against the emulated ADS1115 (``--source sim``) and against the emulated CAN node (another
process on a python-can udp_multicast group) running the firmware's C logic.

Exactly-once is checked against the emulator's own record of the conversions it produced and
how often each was read. A conversion can only be lost when the sampler process itself was not
scheduled for longer than a conversion period (a loaded or preempted machine, or a hypervisor
that stops the VM): the sampler measures those stalls. A run without such a stall must have
missed nothing; a run with one that lost conversions must have counted every loss, and is
repeated; if every attempt was spoiled so, the test is skipped with the figures, never passed."""

from __future__ import annotations

import itertools
import json
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import pytest
from ards import channels
from ards.auth import Authenticator, write_key_file
from ards.lcm_bus import Bus

from sim_devices.devices.force_waveform import staircase_force_n, step_boundaries

pytestmark = pytest.mark.hil

LSB_N = 4.096 / 32768 / 0.5


# The key every sampler here and its listener share (authentication on, as on the rig).
KEY_FILE = write_key_file(Path(tempfile.mkdtemp(prefix="ards-hil-")) / "rig.key")


class Listener:
    def __init__(self, url: str, suffix: str) -> None:
        self.bus = Bus(
            url, suffix, clock=time.monotonic, auth=Authenticator.from_key_file(KEY_FILE)
        )
        self.force: list[Any] = []
        self.status: list[Any] = []
        self.bus.subscribe(channels.FORCE, self._on_force)
        self.bus.subscribe(channels.SAMPLER_STATUS, self.status.append)
        self.latency_ms: list[float] = []

    def _on_force(self, msg: Any) -> None:
        self.latency_ms.append((time.monotonic() - msg.utime_sample / 1e6) * 1e3)
        self.force.append(msg)

    def follow(self, proc: subprocess.Popen[str], timeout: float) -> tuple[str, str]:
        deadline = time.monotonic() + timeout
        while proc.poll() is None and time.monotonic() < deadline:
            self.bus.handle(0.05)
        out, err = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))
        time.sleep(0.05)
        self.bus.drain()
        assert proc.returncode == 0, err
        return out, err


def start_sampler(url: str, suffix: str, *args: str) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "ards", "sampler", "--lcm-url", url, "--channel-suffix", suffix]
    cmd += ["--json", "--realtime-priority", "10", "--key-file", str(KEY_FILE), *args]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def measured_rate(force: list[Any]) -> float:
    first, last = force[0], force[-1]
    return (last.seq - first.seq) / ((last.utime_sample - first.utime_sample) / 1e6)


def check_force_equals_input(force: list[Any], window_s: float, period: float) -> int:
    """Each value is the staircase at its time within one count; near a step, one of the two
    levels. Returns the number of samples near a step."""
    near = 0
    for m in force:
        t = m.utime_sample / 1e6
        if step_boundaries(t - window_s - period, t):
            near += 1
            levels = [staircase_force_n(t - window_s - period), staircase_force_n(t)]
            assert min(abs(m.force_n - lv) for lv in levels) <= LSB_N, (t, m.force_n, levels)
        else:
            assert abs(m.force_n - staircase_force_n(t)) <= LSB_N, (t, m.force_n)
    return near


def lost_conversions(summary: dict[str, Any]) -> int:
    """The conversions the emulator produced and nobody read, up to the last one read: those
    before the first read (a stall during the start) and those missed between reads."""
    emu = summary["emulator"]
    return emu["first_read"] + emu["missed"]


def check_losses(summary: dict[str, Any], force: list[Any]) -> None:
    """Nothing read twice; every lost conversion counted and visible in seq (a gap, or the
    first sample's seq above 0); and a loss only where the sampler saw the host stall it for
    longer than a conversion period."""
    emu = summary["emulator"]
    assert emu["duplicate_reads"] == 0, "a conversion was read twice"
    assert force[0].seq == emu["first_read"], "seq counts the conversions before the first read"
    gaps = sum(b.seq - a.seq - 1 for a, b in itertools.pairwise(force))
    assert gaps == emu["missed"], "seq gaps are exactly the lost conversions"
    lost = lost_conversions(summary)
    assert summary["drops_total"] == lost, "every lost conversion is counted"
    period_ms = 1e3 / emu["true_rate_hz"]
    if lost:
        assert summary["loop_stall_max_ms"] >= period_ms, (
            f"{lost} conversions lost, but the longest host stall was "
            f"{summary['loop_stall_max_ms']:.2f} ms, shorter than a conversion ({period_ms:.2f} ms)"
        )
        assert lost <= summary["loop_stall_budget"], "more lost than the stalls explain"


def stall_figures(summary: dict[str, Any]) -> str:
    return (
        f"{lost_conversions(summary)} lost in {summary['loop_stalls']} stalls, longest "
        f"{summary['loop_stall_max_ms']:.1f} ms"
    )


SIM_CHIP_ATTEMPTS = 3  # runs a host stall spoiled are repeated, up to this many in all


def test_sim_chip_every_conversion_once(udpm_url: str, suffix: str) -> None:
    osc_error = 0.08  # a fast chip: a sleep-based reader would miss; -10..+10 % is unit-tested
    true_rate = 128 * (1 + osc_error)
    spoiled: list[str] = []
    for attempt in range(SIM_CHIP_ATTEMPTS):
        listener = Listener(udpm_url, f"{suffix}a{attempt}")
        proc = start_sampler(
            udpm_url, f"{suffix}a{attempt}", "--source", "sim", "--sim-osc-error", str(osc_error),
            "--duration", "3",
        )  # fmt: skip
        out, _ = listener.follow(proc, timeout=20)
        summary = json.loads(out)
        force = listener.force
        assert len(force) == summary["samples_total"] > 300, "every FORCE message arrived"
        check_losses(summary, force)
        emu = summary["emulator"]
        last_unread = emu["produced"] - 1 - emu["last_read"]  # the one in flight at the stop
        assert len(force) == emu["produced"] - lost_conversions(summary) - last_unread
        assert emu["true_rate_hz"] == pytest.approx(true_rate)
        assert measured_rate(force) == pytest.approx(true_rate, rel=0.01)
        running = [s for s in listener.status if s.state == 1 and s.samples_total > 128]
        assert running and running[-1].rate_measured_hz == pytest.approx(true_rate, rel=0.01)
        check_force_equals_input(force, window_s=0.5 / true_rate + 0.005, period=1 / true_rate)
        assert listener.status[-1].state == 4  # STOPPED at the end of --duration
        if lost_conversions(summary) == 0:
            # Zero missed, zero duplicated (check_losses), contiguous seq: shown.
            assert [m.seq for m in force] == list(range(len(force))), "contiguous seq from 0"
            return
        spoiled.append(f"run {attempt + 1}: {stall_figures(summary)}")
    pytest.skip(
        f"exactly-once not shown: in all {SIM_CHIP_ATTEMPTS} runs the host stalled the sampler "
        f"longer than a conversion period ({1e3 / true_rate:.2f} ms) and conversions were lost "
        f"(each counted): {'; '.join(spoiled)}"
    )


def test_sim_chip_faults_and_recovery(udpm_url: str, suffix: str) -> None:
    listener = Listener(udpm_url, suffix)
    proc = start_sampler(
        udpm_url, suffix, "--source", "sim", "--duration", "5.3", "--stuck-seconds", "0.4",
        "--sim-faults", "nack@0.5+0.3,stuck@1.2+0.8,lockup@2.4,reset@3.2",
    )  # fmt: skip
    out, _ = listener.follow(proc, timeout=30)
    summary = json.loads(out)
    force = listener.force
    assert len(force) == summary["samples_total"]
    emu = summary["emulator"]
    assert emu["duplicate_reads"] == 0
    messages = " | ".join(s.message for s in listener.status)
    for expect in ("Remote I/O error", "stuck?", "general call reset", "chip reset"):
        assert expect in messages, f"{expect!r} not reported: {messages}"
    states = [s.state for s in listener.status]
    assert 2 in states  # degraded while recovering
    assert listener.status[-2].state == 1, "running again after the last fault"
    assert summary["errors_total"] >= 4
    # The NACK's losses are counted exactly, the lock-up's estimated; no value is invented:
    # every sample not marked degraded equals the input.
    good = [m for m in force if not m.status & 2]
    check_force_equals_input(good, window_s=0.01, period=1 / 128)
    t_first = force[0].utime_sample / 1e6
    assert force[-1].utime_sample / 1e6 - t_first > 4.9, "converting at the end"
    assert all(b.seq > a.seq for a, b in itertools.pairwise(force))


def can_group() -> str:
    return f"239.255.{random.randint(100, 250)}.{random.randint(1, 250)}"


def start_node(group: str, *args: str) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "sim_devices.devices.can_node", "--interface", "udp_multicast"]
    cmd += ["--channel", group, "--json", "--realtime-priority", "10", *args]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def run_can(udpm_url: str, suffix: str, node_args: list[str], seconds: float) -> tuple:
    group = can_group()
    port = str(random.randint(30000, 39999))  # a port of its own: other emulated buses stay away
    node = start_node(
        group, "--port", port, "--clock-error", "0.004", "--duration", str(seconds + 2),
        *node_args,
    )  # fmt: skip
    time.sleep(0.3)
    listener = Listener(udpm_url, suffix)
    proc = start_sampler(
        udpm_url, suffix, "--source", "can", "--can-interface", "udp_multicast",
        "--can-channel", group, "--can-port", port, "--duration", str(seconds),
    )  # fmt: skip
    out, _ = listener.follow(proc, timeout=seconds + 20)
    node_out, node_err = node.communicate(timeout=seconds + 20)
    assert node.returncode == 0, node_err
    return listener, json.loads(out), json.loads(node_out)


def test_can_node_every_sample_once(udpm_url: str, suffix: str) -> None:
    listener, summary, node = run_can(udpm_url, suffix, [], 3.0)
    force = listener.force
    assert len(force) == summary["samples_total"] > 300
    seqs = [m.seq for m in force]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), "contiguous seq, nothing lost"
    assert node["samples_before_stop"] == len(force), "every sample the node sent, published"
    assert summary["errors_total"] == 0 and summary["drops_total"] == 0
    assert node["true_rate_hz"] == pytest.approx(128 * 1.004)
    assert measured_rate(force) == pytest.approx(node["true_rate_hz"], rel=0.01)
    # Host timestamps are taken on receipt; the node sampled up to a frame's latency earlier.
    near = check_force_equals_input(force, window_s=0.1, period=1 / 128)
    assert near < len(force) * 0.6


def test_can_node_silence_and_reset(udpm_url: str, suffix: str) -> None:
    listener, summary, node = run_can(
        udpm_url, suffix, ["--faults", "silent@1.5+0.6,reset@3.0+0.3"], 5.5
    )
    force = listener.force
    assert len(force) == summary["samples_total"]
    seqs = [m.seq for m in force]
    assert seqs == sorted(set(seqs)), "no sequence number twice"
    assert node["boots"] == 2 and node["samples_muted"] > 60
    assert summary["drops_total"] >= node["samples_muted"]  # muted (exact) + reset (estimated)
    assert node["samples_before_stop"] == len(force)
    messages = " | ".join(s.message for s in listener.status)
    assert "silent" in messages and "node reset" in messages, messages
    assert 2 in [s.state for s in listener.status]
    assert listener.status[-2].state == 1, "running again at the end"
    gaps = [m for m in force if m.status & 4]
    assert len(gaps) == 2
    check_force_equals_input(force, window_s=0.1, period=1 / 128)
