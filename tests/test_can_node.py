"""The CAN path in one process (python-can virtual bus, simulated clock): the emulated node runs
the firmware's C logic (libards_fw via ctypes), the sampler's CAN source reads it."""

from __future__ import annotations

import itertools
import uuid
from typing import Any

import can
import pytest
from ards import channels, proto
from ards.lcm_bus import Bus
from ards.sampler import CanSource, Sampler, SamplerConfig
from ards_msgs.enums import SamplerStatusState as State
from fake_clock import FakeClock

from sim_devices.devices.can_node import CanSensorNode, load_firmware
from sim_devices.devices.force_waveform import staircase_force_n
from sim_devices.devices.loadcell import LoadCell

LSB_N = 4.096 / 32768 / 0.5


class CanRig:
    def __init__(self, clock_error: float = 0.0, node_id: int = 1) -> None:
        self.clock = FakeClock(2000.0)
        channel = f"can_{uuid.uuid4().hex[:8]}"
        self.node_bus = can.Bus(interface="virtual", channel=channel)
        self.host_bus = can.Bus(interface="virtual", channel=channel)
        cell = LoadCell(staircase_force_n)
        self.node = CanSensorNode(
            self.node_bus, cell.volts, self.clock, node_id=node_id, clock_error=clock_error
        )
        self.lcm = Bus("memq://", clock=self.clock)
        self.force: list[Any] = []
        self.status: list[Any] = []
        self.lcm.subscribe(channels.FORCE, self.force.append)
        self.lcm.subscribe(channels.SAMPLER_STATUS, self.status.append)
        self.source = CanSource(self.host_bus, node_id=node_id, clock=self.clock)
        self.sampler = Sampler(self.source, self.lcm, SamplerConfig(source="can"), self.clock)

    def run(self, seconds: float, tick: float = 0.002) -> None:
        t_end = self.clock.t + seconds
        while self.clock.t < t_end - 1e-9:
            t = min(self.clock.t + tick, t_end)
            self.node.step_until(t, self.clock.set)
            self.sampler.step_until(t, self.clock.set)
            self.lcm.drain()

    def close(self) -> None:
        self.node_bus.shutdown()
        self.host_bus.shutdown()


@pytest.fixture
def rig() -> Any:
    r = CanRig(clock_error=0.003)
    yield r
    r.close()


def test_every_node_sample_published_once(rig: CanRig) -> None:
    rig.sampler.start()
    rig.run(4.0)
    seqs = [m.seq for m in rig.force]
    assert seqs == list(range(len(seqs)))
    assert len(rig.force) == rig.node.stats.samples_sent
    assert rig.sampler.rate_measured_hz() == pytest.approx(rig.node.true_rate_hz, rel=2e-3)
    for m in rig.force:  # the node samples at its slot; the host stamps on receipt (<= 2 ms)
        t = m.utime_sample / 1e6
        levels = {staircase_force_n(t), staircase_force_n(t - 0.004)}
        assert min(abs(m.force_n - lv) for lv in levels) <= LSB_N
    assert rig.status[-1].state == State.RUNNING and rig.source.errors == 0


def test_silent_node_degrades_faults_and_recovers(rig: CanRig) -> None:
    rig.sampler.start()
    rig.run(1.0)
    rig.node.inject("silent", duration=1.6)
    rig.run(1.5)
    assert rig.sampler.state()[0] == State.FAULT
    assert "no frames" in rig.sampler.state()[1]
    rig.run(2.5)
    assert rig.sampler.state()[0] == State.RUNNING
    muted = rig.node.stats.samples_muted
    assert muted == pytest.approx(1.6 * 128, abs=2)
    assert rig.sampler.counters.drops_total == muted  # the node's seq tells exactly
    assert len(rig.force) == rig.node.stats.samples_sent
    assert any(s.state == State.DEGRADED for s in rig.status)


def test_node_reset_is_resynchronised(rig: CanRig) -> None:
    rig.sampler.start()
    rig.run(1.0)
    rig.node.inject("reset", duration=0.3)
    rig.run(2.0)
    assert rig.node.stats.boots == 2 and rig.source.node_resets == 1
    seqs = [m.seq for m in rig.force]
    assert seqs == sorted(set(seqs)), "never a sequence number twice"
    assert len(rig.force) == rig.node.stats.samples_sent
    gap = [b - a - 1 for a, b in itertools.pairwise(seqs) if b - a != 1]
    assert len(gap) == 1 and gap[0] == pytest.approx(0.3 * 128, abs=15)  # estimated
    assert rig.force[-1].utime_sample / 1e6 > rig.clock.t - 0.01
    assert "node reset" in " ".join(s.message for s in rig.status)


def test_adc_errors_on_the_node(rig: CanRig) -> None:
    rig.sampler.start()
    rig.run(1.0)
    rig.node.inject("adc", duration=0.2)
    rig.run(1.5)
    lost = rig.node.summary()["slots_lost"]
    assert lost == pytest.approx(0.2 * 128, abs=2)
    assert rig.sampler.counters.drops_total == lost
    assert rig.source.errors >= lost  # the node's error counter, through its heartbeat


def test_version_mismatch_is_a_fault_and_no_sample_is_taken() -> None:
    clock = FakeClock(2000.0)
    channel = f"can_{uuid.uuid4().hex[:8]}"
    node_bus = can.Bus(interface="virtual", channel=channel)
    host_bus = can.Bus(interface="virtual", channel=channel)
    source = CanSource(host_bus, clock=clock)
    source.start()

    def send(msg: proto.Message) -> None:
        ident, data = proto.encode(msg)
        node_bus.send(can.Message(arbitration_id=ident, data=data, is_extended_id=False))

    send(proto.Heartbeat(1, 2, 0x20, proto.State.RUNNING, 0, 0, 128, 5))
    for i in range(10):
        send(proto.Sample(1, i, i * 7812, 100))
    assert source.poll() == []
    assert source.health()[0] == State.FAULT and "protocol v2" in source.health()[1]
    # Undecodable frames are counted, never raised.
    node_bus.send(can.Message(arbitration_id=0x181, data=b"\x01\x02", is_extended_id=False))
    source.poll()
    assert source.decode_errors == 1
    node_bus.shutdown()
    host_bus.shutdown()


def test_duplicate_frames_are_not_published_twice(rig: CanRig) -> None:
    rig.sampler.start()
    rig.run(0.5)
    last = rig.force[-1].seq
    ident, data = proto.encode(proto.Sample(1, last & 0xFFFF, 0, 5))
    rig.node_bus.send(can.Message(arbitration_id=ident, data=data, is_extended_id=False))
    rig.run(0.5)
    seqs = [m.seq for m in rig.force]
    assert len(seqs) == len(set(seqs)) and rig.source.ignored_samples == 1


def test_a_frame_read_after_a_preemption_is_not_stamped_early(rig: CanRig) -> None:
    """The sampler is preempted halfway through draining the bus while the node keeps sending:
    no sample may be stamped before the node actually took it."""
    sampled_at: dict[int, float] = {}  # seq -> host time of the node's sample slot
    inner_recv = rig.host_bus.recv

    def preempted_recv(timeout: float | None = None) -> can.Message | None:
        msg = inner_recv(timeout)
        if msg is not None and msg.arbitration_id >> 7 == proto.Function.SAMPLE:
            frame = proto.decode(msg.arbitration_id, bytes(msg.data))
            sampled_at[frame.seq] = rig.node._host_time(frame.t_us)  # < 16 s: no wrap
            rig.node.step_until(rig.clock.t + 0.012, rig.clock.set)  # 12 ms away, node runs on
        return msg

    rig.host_bus.recv = preempted_recv  # type: ignore[method-assign]
    rig.sampler.start()
    rig.run(1.0)
    assert len(rig.force) > 100
    early = [m.seq for m in rig.force if m.utime_sample / 1e6 < sampled_at[m.seq & 0xFFFF] - 1e-5]
    assert not early, f"stamped before the sample was taken: {early[:5]}"


def test_set_rate_reaches_the_node(rig: CanRig) -> None:
    rig.sampler.start()
    rig.run(0.5)
    msg = channels.channel(channels.SAMPLER_COMMAND).msg_class()
    msg.command, msg.arg = 4, 250.0  # COMMAND_SET_RATE
    rig.lcm.publish(channels.SAMPLER_COMMAND, msg)
    rig.lcm.drain()
    rig.run(2.0)
    assert rig.node.lib.ards_node_rate_hz(rig.node._ctx) == 250
    assert rig.sampler.rate_measured_hz() == pytest.approx(250 * 1.003, rel=3e-3)
    with pytest.raises(ValueError):
        rig.source.set_rate(5000)


def test_two_nodes_in_one_process_do_not_share_state() -> None:
    lib = load_firmware()
    clock = FakeClock(2000.0)
    channel = f"can_{uuid.uuid4().hex[:8]}"
    buses = [can.Bus(interface="virtual", channel=channel) for _ in range(3)]
    a = CanSensorNode(buses[0], lambda t: 0.1, clock, node_id=1, rate=100, lib=lib)
    b = CanSensorNode(buses[1], lambda t: 0.2, clock, node_id=2, rate=200, lib=lib)
    for node_id in (1, 2):
        ident, data = proto.encode(proto.CommandFrame(node_id, proto.Command.START, 1))
        buses[2].send(can.Message(arbitration_id=ident, data=data, is_extended_id=False))
    t_end = clock.t + 1.0
    while clock.t < t_end:
        t = clock.t + 0.001
        a.step_until(t, clock.set)
        b.step_until(t, clock.set)
    assert a.stats.samples_sent == pytest.approx(100, abs=1)
    assert b.stats.samples_sent == pytest.approx(200, abs=1)
    raws = {}
    for _ in range(1000):
        msg = buses[2].recv(0)
        if msg is None:
            break
        frame = proto.decode(msg.arbitration_id, bytes(msg.data))
        if isinstance(frame, proto.Sample):
            raws.setdefault(frame.node_id, set()).add(frame.raw)
    assert raws == {1: {800}, 2: {1600}}
    for bus in buses:
        bus.shutdown()


def test_bus_errors_are_counted_and_the_bus_reopened() -> None:
    clock = FakeClock(2000.0)
    channel = f"can_{uuid.uuid4().hex[:8]}"
    node_bus = can.Bus(interface="virtual", channel=channel)
    node = CanSensorNode(node_bus, LoadCell(staircase_force_n).volts, clock)
    broken = {"on": False, "opened": 0}

    class FlakyBus(can.BusABC):  # a virtual bus that fails while broken["on"]
        def __init__(self) -> None:
            self._inner = can.Bus(interface="virtual", channel=channel)
            broken["opened"] += 1
            super().__init__(channel=channel)

        def send(self, msg: can.Message, timeout: float | None = None) -> None:
            if broken["on"]:
                raise can.CanOperationError("bus-off")
            self._inner.send(msg, timeout)

        def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
            if broken["on"]:
                raise can.CanOperationError("bus-off")
            return self._inner.recv(timeout), False

        def shutdown(self) -> None:
            self._inner.shutdown()
            super().shutdown()

    lcm = Bus("memq://", clock=clock)
    force: list[Any] = []
    lcm.subscribe(channels.FORCE, force.append)
    source = CanSource(FlakyBus, clock=clock)
    sampler = Sampler(source, lcm, SamplerConfig(source="can"), clock)
    sampler.start()

    def run(seconds: float) -> None:
        t_end = clock.t + seconds
        while clock.t < t_end - 1e-9:
            t = min(clock.t + 0.002, t_end)
            node.step_until(t, clock.set)
            sampler.step_until(t, clock.set)
            lcm.drain()

    run(1.0)
    n = len(force)
    broken["on"] = True
    run(0.5)
    assert source.errors >= 1 and len(force) == n
    broken["on"] = False
    run(1.5)
    assert broken["opened"] >= 2, "the bus was reopened"
    assert len(force) > n + 150 and sampler.state()[0] == State.RUNNING
    seqs = [m.seq for m in force]
    assert seqs == sorted(set(seqs))
    node_bus.shutdown()


def test_udp_multicast_groups_are_isolated() -> None:
    """Linux hands a socket every group joined on its port unless told not to; two emulated
    buses on different groups must not hear each other."""
    from ards.sampler.can_bus import open_can_bus

    tag = uuid.uuid4().int
    g1, g2 = f"239.255.{tag % 200 + 20}.{tag % 97 + 1}", f"239.255.{tag % 200 + 20}.{tag % 97 + 2}"
    tx, rx_same, rx_other = (open_can_bus("udp_multicast", g) for g in (g1, g1, g2))
    try:
        tx.send(can.Message(arbitration_id=0x181, data=b"\x00" * 8, is_extended_id=False))
        assert rx_same.recv(1.0) is not None
        assert rx_other.recv(0.2) is None
    finally:
        for bus in (tx, rx_same, rx_other):
            bus.shutdown()
