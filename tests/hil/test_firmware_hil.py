"""Hardware-in-loop with the real firmware: the sensor-node image (firmware_proto/board/mps2_an385,
the node logic and protocol library compiled unchanged for a Cortex-M3) runs in QEMU with its
UART on a pty; the host talks Transport 2 to it, first directly (every command and its ACK),
then through ``ards sampler --source uart`` publishing FORCE over udpm LCM, across a reset of the
emulated board from QEMU's monitor.

What is checked comes from the node's own frames (QEMU logs what the board's UART sent) and its
statistics UART, never from the host's clock: rates from the node's sample timestamps (emulated
time), losses from its sequence numbers. The emulated board keeps real time while it sleeps, so
a host that schedules QEMU late makes the board wake late; the node then loses the slot and says
so (GAP_BEFORE), as its reference logic prescribes. Such losses are the emulator's, not the
link's, and are told apart: every gap the host saw must be one the node declared, and every
node-declared gap needs a late wake-up in the firmware's statistics.

Skipped, with the reason, where gcc-arm-none-eabi or qemu-system-arm is missing
(``ARDS_SETUP_EXTRAS=firmware bash scripts/setup.sh`` installs both). ``make test-firmware``.
"""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from ards import channels, proto
from ards.auth import Authenticator, write_key_file
from ards.lcm_bus import Bus

from sim_devices.devices import qemu_node
from sim_devices.devices.qemu_node import NodeClient, NodeFrame, QemuNode

pytestmark = [pytest.mark.firmware, pytest.mark.hil]

RATE_TOL = 0.005  # the rate within 0.5 % of the emulated clock
STEP_US, OFFSET_UV, UV_PER_CENTI_N = 250_000, 200_000, 5_000  # common/waveform.h


@pytest.fixture(scope="module")
def image() -> Path:
    why = qemu_node.missing_tools()
    if why:
        pytest.skip(f"firmware HIL needs the ARM toolchain and QEMU: {why}")
    return qemu_node.build_image()


@pytest.fixture
def node(image: Path, tmp_path: Path) -> Iterator[QemuNode]:
    with QemuNode(image, tmp_path / "qemu", realtime_priority=10) as q:
        yield q


def waveform_counts(t_us: int) -> int:
    """common/waveform.c, in Python: the test input the firmware reads at node time t_us."""
    level = ((t_us // STEP_US) * 37) % 101
    uv = OFFSET_UV + UV_PER_CENTI_N * level
    return (uv * 32768 + 4_096_000 // 2) // 4_096_000


def samples_of(frames: list[NodeFrame]) -> list[tuple[int, proto.Sample]]:
    return [(f.index, f.message) for f in frames if isinstance(f.message, proto.Sample)]


def unwrapped_us(samples: list[proto.Sample]) -> list[int]:
    t = [samples[0].t_us]
    for s in samples[1:]:
        t.append(proto.extend(t[-1], s.t_us, 24))
    return t


def node_rate(samples: list[proto.Sample]) -> float:
    """Slots per second of emulated time, from the node's own seq and timestamps."""
    t = unwrapped_us(samples)
    slots = proto.extend(samples[0].seq, samples[-1].seq, 16) - samples[0].seq
    return slots / ((t[-1] - t[0]) / 1e6)


def check_gaps_explained(samples: list[proto.Sample], period_us: float, node: QemuNode) -> int:
    """Consecutive seq, or a gap the node flagged (GAP_BEFORE) after a wake-up later than a
    slot (the emulator's host stalled it). Returns the slots the node lost."""
    lost = 0
    for a, b in itertools.pairwise(samples):
        step = (b.seq - a.seq) % 65536
        if step != 1:
            assert b.flags & proto.SAMPLE_GAP_BEFORE, f"seq {a.seq} -> {b.seq} without GAP_BEFORE"
            lost += step - 1
    if lost:
        late = max(s["irq_max"] for s in node.stats()) / qemu_node.SYSCLK_HZ * 1e6
        assert late > period_us, f"{lost} slots lost, yet no wake-up was later than a slot"
    return lost


def test_commands_rate_and_waveform(node: QemuNode) -> None:
    client = NodeClient(node.pty)
    try:
        ping = client.command(proto.Command.PING)
        assert ping.result == proto.Result.OK and ping.proto_version == proto.PROTO_VERSION
        assert 0 < ping.value < 60e6, "PING answers with the node clock, us since boot"
        tare = client.command(proto.Command.TARE)
        assert tare.result == proto.Result.BAD_STATE, "no reading yet to tare on"
        bad = client.command(proto.Command.SET_RATE, 0)
        assert bad.result == proto.Result.BAD_ARG
        assert client.command(proto.Command.START, 128).value == 128
        client.drain(2.0)
        tare = client.command(proto.Command.TARE)
        assert tare.result == proto.Result.OK
        wrong = client.command(proto.Command.STOP, version=proto.PROTO_VERSION + 1)
        assert wrong.result == proto.Result.BAD_VERSION, "a command of another version"
        set_rate = client.command(proto.Command.SET_RATE, 250)
        assert set_rate.result == proto.Result.OK and set_rate.value == 250
        client.drain(1.5)
        stop = client.command(proto.Command.STOP)
        assert stop.result == proto.Result.OK
        client.drain(0.3)
    finally:
        client.close()
    frames = node.frames()
    acks = {
        (f.message.command, f.message.token): f.index
        for f in frames
        if isinstance(f.message, proto.Ack)
    }
    samples = samples_of(frames)
    i_tare, i_rate = (
        acks[(proto.Command.TARE, tare.token)],
        acks[(proto.Command.SET_RATE, set_rate.token)],
    )
    i_stop = acks[(proto.Command.STOP, stop.token)]
    at_128 = [s for i, s in samples if i < i_rate]
    at_250 = [s for i, s in samples if i_rate < i < i_stop]
    assert not [s for i, s in samples if i > i_stop], "no sample after the STOP's ACK"
    assert len(at_128) > 200 and len(at_250) > 300
    assert at_128[0].flags & proto.SAMPLE_FIRST and at_250[0].flags & proto.SAMPLE_FIRST
    # The wrong-version STOP was ignored: sampling went on until SET_RATE.
    assert any(i > acks[(proto.Command.STOP, wrong.token)] for i, _ in samples)

    assert node_rate(at_128) == pytest.approx(128, rel=RATE_TOL)
    assert node_rate(at_250) == pytest.approx(250, rel=RATE_TOL)
    check_gaps_explained(at_128, 1e6 / 128, node)
    check_gaps_explained(at_250, 1e6 / 250, node)
    # The node's microsecond clock is the board's 25 MHz SYSCLK (the emulated clock) / 25 (the
    # node's time is that of its last poll, a few cycles before the line's cycle count).
    stats = node.stats()
    assert stats[-1]["cycles"] - stats[0]["cycles"] >= 2 * qemu_node.SYSCLK_HZ
    d_cycles, d_us = (
        stats[-1]["cycles"] - stats[0]["cycles"],
        stats[-1]["node_us"] - stats[0]["node_us"],
    )
    assert d_us == pytest.approx(d_cycles / qemu_node.SYSCLK_HZ * 1e6, abs=200)

    # TARE: the mean of the last 8 readings before it, rounded half away from zero.
    last8 = [s.raw for i, s in samples if i < i_tare][-8:]
    assert tare.value == (sum(last8) + 4) // 8
    # Each reading is the test waveform at its slot: read after the slot, before the next one.
    for s, t in zip(at_128, unwrapped_us(at_128)):
        assert s.raw in {waveform_counts(t), waveform_counts(t + 7812)}, (t, s.raw)


class Listener:
    def __init__(self, url: str, suffix: str, key: Path) -> None:
        self.bus = Bus(url, suffix, clock=time.monotonic, auth=Authenticator.from_key_file(key))
        self.force: list[Any] = []
        self.status: list[Any] = []
        self.bus.subscribe(channels.FORCE, self.force.append)
        self.bus.subscribe(channels.SAMPLER_STATUS, self.status.append)


def test_sampler_streams_force_across_a_board_reset(
    node: QemuNode, udpm_url: str, suffix: str, tmp_path: Path
) -> None:
    key = write_key_file(tmp_path / "rig.key")  # the rig's key: FORCE goes out signed
    listener = Listener(udpm_url, suffix, key)
    cmd = [sys.executable, "-m", "ards", "sampler", "--source", "uart", "--serial", node.pty]
    cmd += ["--rate", "128", "--lcm-url", udpm_url, "--channel-suffix", suffix, "--json"]
    cmd += ["--key-file", str(key)]
    cmd += ["--duration", "8", "--realtime-priority", "10"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    reset_at_seq = None
    deadline = time.monotonic() + 40
    while proc.poll() is None and time.monotonic() < deadline:
        listener.bus.handle(0.05)
        if reset_at_seq is None and len(listener.force) > 2 * 128:
            node.system_reset()
            reset_at_seq = listener.force[-1].seq
    out, err = proc.communicate(timeout=10)
    time.sleep(0.1)
    listener.bus.drain()
    assert proc.returncode == 0, err
    assert reset_at_seq is not None, f"the sampler published too little to reset in time: {err}"
    summary = json.loads(out)
    force = listener.force
    assert len(force) == summary["samples_total"], "every FORCE message arrived"
    # QEMU writes the board's debug UART to a file as it likes: on a loaded host the second
    # boot's line can land a while after the sampler has seen the reset (over 5 s at a load of
    # 15 on 2 cores).
    deadline = time.monotonic() + 30
    while node.boots() < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert summary["node"]["resets"] == 1 and node.boots() == 2
    assert "node reset" in " ".join(s.message for s in listener.status)

    frames = node.frames()
    boot_at = [f.index for f in frames if isinstance(f.message, proto.Heartbeat)
               and f.message.flags & proto.HB_BOOTED]  # fmt: skip
    assert len(boot_at) == 2
    before = [s for i, s in samples_of(frames) if i < boot_at[1]]
    after = [s for i, s in samples_of(frames) if i > boot_at[1]]
    assert len(before) > 256 and len(after) > 128, "sampling before and again after the reset"
    for segment in (before, after):
        assert node_rate(segment) == pytest.approx(128, rel=RATE_TOL)
        check_gaps_explained(segment, 1e6 / 128, node)
    # The sampler published every sample the node sent, in order; its seq steps as the node's
    # did (a gap only where the node itself lost a slot), plus the estimated gap of the reset.
    assert len(force) == len(before) + len(after)
    seq = [m.seq for m in force]
    node_steps = [(b.seq - a.seq) % 65536 for a, b in itertools.pairwise(before)]
    assert [b - a for a, b in itertools.pairwise(seq[: len(before)])] == node_steps
    node_steps = [(b.seq - a.seq) % 65536 for a, b in itertools.pairwise(after)]
    assert [b - a for a, b in itertools.pairwise(seq[len(before) :])] == node_steps
    assert seq[len(before)] > seq[len(before) - 1], "the reset's gap is a gap, never a repeat"
    # The sampler's commands were all acknowledged: PING, START (at boot and after the reset), STOP.
    acks = [f.message for f in frames if isinstance(f.message, proto.Ack)]
    assert all(a.result == proto.Result.OK for a in acks)
    kinds = [a.command for a in acks]
    assert kinds.count(proto.Command.START) >= 2 and proto.Command.STOP in kinds
    assert proto.Command.PING in kinds


def test_watchdog_resets_a_hung_board(image: Path, tmp_path: Path) -> None:
    """A test image whose main loop hangs 1 s after boot (FW_TEST_HANG_AFTER_S; interrupts
    still run): the watchdog's first time-out (the NMI) is not answered, its second resets the
    board, which boots again and says so (a BOOTED heartbeat), as after a power cycle."""
    hang = qemu_node.build_image(tmp_path / "hang-image", extra_cflags="-DFW_TEST_HANG_AFTER_S=1")
    with QemuNode(hang, tmp_path / "qemu") as q:
        deadline = time.monotonic() + 30
        while q.boots() < 2 and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(0.2)
        assert q.boots() >= 2, "the watchdog did not reset the hung board"
        booted = [f for f in q.frames() if isinstance(f.message, proto.Heartbeat)
                  and f.message.flags & proto.HB_BOOTED]  # fmt: skip
        assert len(booted) >= 2
