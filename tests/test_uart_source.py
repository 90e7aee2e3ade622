"""The UART path in one process: the emulated node (the firmware's C logic via ctypes) at the
master end of a pty speaking Transport 2, ``UartSource`` (pyserial) on its slave end, stepped
on a simulated clock; and the link's own faults: broken packets, a node of another version."""

from __future__ import annotations

import itertools
import os
import select
from collections.abc import Iterator
from typing import Any

import pytest
from ards import channels, proto
from ards.lcm_bus import Bus
from ards.sampler import Sampler, SamplerConfig
from ards.sampler.uart_source import UartSource
from ards_msgs.enums import SamplerStatusState as State
from fake_clock import FakeClock

from sim_devices.devices.can_node import CanSensorNode
from sim_devices.devices.force_waveform import staircase_force_n
from sim_devices.devices.loadcell import LoadCell
from sim_devices.devices.uart_bus import UartStreamBus

pytest.importorskip("serial")


class UartRig:
    def __init__(self, with_node: bool = True) -> None:
        self.clock = FakeClock(1000.0)
        self.master, self.slave = os.openpty()
        self.bus = UartStreamBus(self.master)
        self.node = (
            CanSensorNode(self.bus, LoadCell(staircase_force_n).volts, self.clock)
            if with_node
            else None
        )
        self.lcm = Bus("memq://", clock=self.clock)
        self.force: list[Any] = []
        self.lcm.subscribe(channels.FORCE, self.force.append)
        self.source = UartSource(os.ttyname(self.slave), clock=self.clock)
        self.sampler = Sampler(self.source, self.lcm, SamplerConfig(source="uart"), self.clock)

    def settle(self, fd: int) -> None:
        """A pty hands bytes over asynchronously: wait until the far end can read them."""
        select.select([fd], [], [], 0.2)

    def run(self, seconds: float, tick: float = 0.004) -> None:
        t_end = self.clock.t + seconds
        while self.clock.t < t_end - 1e-9:
            t = min(self.clock.t + tick, t_end)
            if self.node is not None:
                written = self.bus.bytes_written
                self.node.step_until(t, self.clock.set)
                if self.bus.bytes_written != written:
                    self.settle(self.slave)
            sent = self.source.link.bytes_sent
            self.sampler.step_until(t, self.clock.set)
            if self.source.link.bytes_sent != sent:
                self.settle(self.master)
            self.lcm.drain()

    def close(self) -> None:
        self.sampler.close()
        self.bus.shutdown()
        os.close(self.master)
        os.close(self.slave)


@pytest.fixture
def rig() -> Iterator[UartRig]:
    r = UartRig()
    yield r
    r.close()


def test_every_node_sample_published_once(rig: UartRig) -> None:
    rig.sampler.start()
    rig.run(3.0)
    assert rig.node is not None
    seqs = [m.seq for m in rig.force]
    assert len(seqs) > 300 and seqs == list(range(len(seqs)))
    assert len(rig.force) == rig.node.stats.samples_sent
    assert rig.sampler.state()[0] == State.RUNNING and rig.source.errors == 0
    assert rig.bus.packet_errors == 0, "the node decoded every command the source sent"


def test_broken_packets_are_counted_and_skipped(rig: UartRig) -> None:
    rig.sampler.start()
    rig.run(1.0)
    good = proto.uart_encode(*proto.encode(proto.Sample(1, 60000, 5, 100, 0)))
    bad_crc = good[:-3] + bytes([good[-3] ^ 0x55]) + good[-2:]
    os.write(rig.master, bad_crc + b"\x07\x01\x00" + bytes(20) + b"\x00")  # CRC; COBS; length
    rig.settle(rig.slave)
    rig.run(1.0)
    assert rig.source.decode_errors >= 2
    assert 60000 not in {m.seq for m in rig.force}, "a broken packet is never published"
    seqs = [m.seq for m in rig.force]
    assert all(b == a + 1 for a, b in itertools.pairwise(seqs)), "the stream resynchronised"


def test_a_node_of_another_version_is_refused() -> None:
    rig = UartRig(with_node=False)
    try:
        rig.sampler.start()
        hb = proto.Heartbeat(1, 2, 0x10, proto.State.RUNNING, 0, 0, 128, 3)
        sample = proto.Sample(1, 1, 1000, 123, 0)
        for msg in (hb, sample, sample):
            os.write(rig.master, proto.uart_encode(*proto.encode(msg)))
        rig.settle(rig.slave)
        rig.run(0.1)
        state, why = rig.sampler.state()
        assert state == State.FAULT and "protocol v2" in why
        assert rig.force == [] and rig.source.ignored_samples == 2
    finally:
        rig.close()
