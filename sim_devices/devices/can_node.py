"""Emulated CAN load-cell sensor node that runs the reference firmware logic itself.

The node logic is firmware_proto's C code (``src/node.c``), loaded from the shared library that
CMake installs as the package ``ards_fw``; this module only provides its HAL (ADC, CAN
transmit, microsecond clock), so the sampler reads in simulation exactly the bytes the firmware
would send. A python-can bus carries the frames: ``virtual`` in one process, ``udp_multicast``
on a 239.255.x.y group across processes.

The emulated microcontroller keeps its own time: its microsecond clock runs ``clock_error`` fast
(or slow) against the host clock, and when the host process is late the emulator catches up slot
by slot (the firmware's timer would not have been late), so a stalled host makes frames late,
never lost. Faults (``inject``): ``"silent"`` (nothing is transmitted), ``"reset"`` (the node
reboots: offline for the duration, then boots with its sequence restarting), ``"adc"`` (ADC
read errors).

Run it as a process: ``python -m sim_devices.devices.can_node --interface udp_multicast --channel
239.255.1.2 --duration 5 --json`` (``--help`` for the rest).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import can
from ards.sampler.can_bus import open_can_bus

from sim_devices.devices.force_waveform import staircase_force_n
from sim_devices.devices.loadcell import LoadCell

FAULT_KINDS = ("silent", "reset", "adc")


class CanFrame(ctypes.Structure):
    _fields_ = (("id", ctypes.c_uint16), ("dlc", ctypes.c_uint8), ("data", ctypes.c_uint8 * 8))


READ_ADC = ctypes.CFUNCTYPE(
    ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(ctypes.c_int16), ctypes.POINTER(ctypes.c_int)
)
SEND_FRAME = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(CanFrame))
MICROS = ctypes.CFUNCTYPE(ctypes.c_uint32, ctypes.c_void_p)


class NodeHal(ctypes.Structure):
    _fields_ = (
        ("read_adc", READ_ADC),
        ("send_frame", SEND_FRAME),
        ("micros", MICROS),
        ("user", ctypes.c_void_p),
    )


def load_firmware() -> ctypes.CDLL:
    """The firmware_proto shared library (built by ``make build``)."""
    try:
        import ards_fw
    except ImportError as exc:
        raise RuntimeError("the ards_fw package is missing: run `make build`") from exc
    lib = ctypes.CDLL(str(ards_fw.library_path()))
    lib.ards_node_sizeof.restype = ctypes.c_size_t
    lib.ards_node_init.argtypes = (
        ctypes.c_void_p, ctypes.POINTER(NodeHal), ctypes.c_uint8, ctypes.c_uint16,
    )  # fmt: skip
    lib.ards_node_init.restype = None
    lib.ards_node_poll.argtypes = (ctypes.c_void_p,)
    lib.ards_node_poll.restype = None
    lib.ards_node_receive.argtypes = (ctypes.c_void_p, ctypes.POINTER(CanFrame))
    lib.ards_node_receive.restype = None
    lib.ards_node_next_event_us.argtypes = (ctypes.c_void_p,)
    lib.ards_node_next_event_us.restype = ctypes.c_uint64
    for name, restype in (
        ("ards_node_samples_sent", ctypes.c_uint32),
        ("ards_node_slots_lost", ctypes.c_uint32),
        ("ards_node_state", ctypes.c_uint8),
        ("ards_node_rate_hz", ctypes.c_uint16),
    ):
        fn = getattr(lib, name)
        fn.argtypes = (ctypes.c_void_p,)
        fn.restype = restype
    return lib


@dataclass
class NodeStats:
    boots: int = 0
    frames_sent: int = 0  # frames put on the bus
    samples_sent: int = 0  # SAMPLE frames put on the bus
    samples_muted: int = 0  # SAMPLE frames the node made while silent (never transmitted)
    slots_lost: int = 0  # slots the firmware could not sample (ADC errors), all boots
    tx_errors: int = 0
    samples_before_stop: int | None = None  # samples_sent when the node acknowledged a STOP


class CanSensorNode:
    def __init__(
        self,
        bus: can.BusABC,
        input_volts: Callable[[float], float],
        clock: Callable[[], float] = time.monotonic,
        *,
        node_id: int = 1,
        rate: int = 128,
        gain: float = 4.096,
        clock_error: float = 0.0,
        lib: ctypes.CDLL | None = None,
    ) -> None:
        """``input_volts(t)``: the load-cell voltage at host time t. ``clock_error``: how much
        faster the node's crystal runs than the host clock (fraction; MCU crystals: ~1e-4)."""
        self.bus = bus
        self.input_volts = input_volts
        self.clock = clock
        self.node_id = node_id
        self.rate = rate
        self.gain = gain
        self.clock_error = clock_error
        self.lib = lib or load_firmware()
        self.stats = NodeStats()
        self._ctx = ctypes.create_string_buffer(self.lib.ards_node_sizeof())
        # Keep the callbacks alive as long as the C side may call them.
        self._hal = NodeHal(READ_ADC(self._read_adc), SEND_FRAME(self._send), MICROS(self._micros))
        self._faults: list[tuple[float, str, bool, float | None]] = []
        self._silent = False
        self._adc_error = False
        self._offline_until: float | None = None
        self._node_us = 0
        self._boot(clock())

    @property
    def true_rate_hz(self) -> float:
        return self.lib.ards_node_rate_hz(self._ctx) * (1.0 + self.clock_error)

    @property
    def state(self) -> int:
        return int(self.lib.ards_node_state(self._ctx))

    def inject(self, kind: str, at: float | None = None, duration: float | None = None) -> None:
        if kind not in FAULT_KINDS:
            raise ValueError(f"fault {kind!r}: one of {', '.join(FAULT_KINDS)}")
        t = self.clock() if at is None else at
        self._faults.append((t, kind, True, duration))
        if duration is not None and kind != "reset":
            self._faults.append((t + duration, kind, False, None))
        self._faults.sort(key=lambda f: f[0])

    # ---- HAL ------------------------------------------------------------------------------

    def _host_time(self, node_us: float) -> float:
        return self._t_boot + node_us / 1e6 / (1.0 + self.clock_error)

    def _node_time_us(self, host_t: float) -> int:
        return int((host_t - self._t_boot) * 1e6 * (1.0 + self.clock_error))

    def _micros(self, _user: Any) -> int:
        return self._node_us & 0xFFFFFFFF

    def _read_adc(self, _user: Any, raw: Any, saturated: Any) -> int:
        if self._adc_error:
            return -1
        volts = self.input_volts(self._host_time(self._node_us))
        code = math.floor(volts / (self.gain / 32768.0) + 0.5)
        clamped = max(-32768, min(32767, code))
        raw[0] = clamped
        saturated[0] = int(clamped != code or clamped in (-32768, 32767))
        return 0

    def _send(self, _user: Any, frame_p: Any) -> int:
        frame = frame_p.contents
        is_sample = frame.id >> 7 == 0x3
        if self._silent:
            self.stats.samples_muted += is_sample
            return 0  # the transceiver is dead: the firmware does not know
        msg = can.Message(
            arbitration_id=frame.id, data=bytes(frame.data[: frame.dlc]), is_extended_id=False
        )
        try:
            self.bus.send(msg)
        except can.CanError:
            self.stats.tx_errors += 1
            return -1
        self.stats.frames_sent += 1
        self.stats.samples_sent += is_sample
        if frame.id >> 7 == 0xB and frame.data[0] == 3:  # the ACK of a STOP
            self.stats.samples_before_stop = self.stats.samples_sent
        return 0

    # ---- running ---------------------------------------------------------------------------

    def _boot(self, host_t: float) -> None:
        if self.stats.boots:
            self.stats.slots_lost += self.lib.ards_node_slots_lost(self._ctx)
        self._t_boot = host_t
        self._node_us = 0
        self.lib.ards_node_init(self._ctx, ctypes.byref(self._hal), self.node_id, self.rate)
        self.stats.boots += 1

    def _apply_faults(self, now: float) -> None:
        while self._faults and self._faults[0][0] <= now:
            t, kind, on, duration = self._faults.pop(0)
            if kind == "silent":
                self._silent = on
            elif kind == "adc":
                self._adc_error = on
            elif kind == "reset":
                self._offline_until = t + (duration or 0.0)

    def _catch_up(self, host_t: float) -> None:
        """Run the firmware up to host time ``host_t``, event by event."""
        target = self._node_time_us(host_t)
        for _ in range(100_000):
            nxt = int(self.lib.ards_node_next_event_us(self._ctx))
            if nxt > target:
                break
            self._node_us = max(self._node_us, nxt)
            self.lib.ards_node_poll(self._ctx)
        self._node_us = max(self._node_us, target)
        self.lib.ards_node_poll(self._ctx)

    def _receive(self, msg: can.Message) -> None:
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id or msg.dlc > 8:
            return
        frame = CanFrame(msg.arbitration_id, msg.dlc)
        frame.data[: msg.dlc] = list(msg.data[: msg.dlc])
        self.lib.ards_node_receive(self._ctx, ctypes.byref(frame))

    def step(self, received: list[can.Message] | None = None) -> None:
        """Advance the node to the clock's now and handle the frames received meanwhile (read
        from the bus when ``received`` is None)."""
        now = self.clock()
        self._apply_faults(now)
        if self._offline_until is not None:
            if now < self._offline_until:
                self._drain_bus()  # a node that is off hears nothing
                return
            self._boot(self._offline_until)
            self._offline_until = None
        self._catch_up(now)
        frames = received if received is not None else self._drain_bus()
        for msg in frames:
            self._receive(msg)
        if frames:
            self.lib.ards_node_poll(self._ctx)  # a heartbeat due after a state change

    def _drain_bus(self) -> list[can.Message]:
        out = []
        for _ in range(10_000):
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                break
            out.append(msg)
        return out

    def next_event_time(self) -> float:
        if self._offline_until is not None:
            return self._offline_until
        t = self._host_time(int(self.lib.ards_node_next_event_us(self._ctx)))
        if self._faults:
            t = min(t, self._faults[0][0])
        return t

    def step_until(self, t_end: float, set_clock: Callable[[float], None]) -> None:
        """Lockstep: step event by event up to ``t_end`` through the simulated clock."""
        while True:
            t = max(self.next_event_time(), self.clock())
            if t > t_end:
                break
            set_clock(t)
            self.step()
            if self.next_event_time() <= t:  # guard against a stuck schedule
                set_clock(t + 1e-6)
        set_clock(t_end)
        self.step()

    def run(self, duration_s: float | None = None, should_stop: Callable[[], bool] = lambda: False):
        """Real time: wait for frames or the next event, then step."""
        t_end = math.inf if duration_s is None else self.clock() + duration_s
        while not should_stop() and self.clock() < t_end:
            timeout = min(self.next_event_time(), t_end) - self.clock()
            msgs = []
            if timeout > 0:
                msg = self.bus.recv(timeout=min(timeout, 0.05))
                if msg is not None:
                    msgs.append(msg)
            self.step(msgs + self._drain_bus())

    def summary(self) -> dict[str, Any]:
        return {
            "node_id": self.node_id,
            "true_rate_hz": self.true_rate_hz,
            "state": self.state,
            "boots": self.stats.boots,
            "frames_sent": self.stats.frames_sent,
            "samples_sent": self.stats.samples_sent,
            "samples_muted": self.stats.samples_muted,
            "slots_lost": self.stats.slots_lost + self.lib.ards_node_slots_lost(self._ctx),
            "tx_errors": self.stats.tx_errors,
            "samples_before_stop": self.stats.samples_before_stop,
        }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m sim_devices.devices.can_node",
        description="Emulated CAN load-cell node running the firmware_proto node logic; its "
        "input is the staircase of sim_devices.devices.force_waveform through a load cell.",
    )
    p.add_argument("--interface", default="udp_multicast", help="python-can interface")
    p.add_argument("--channel", default="239.255.42.1", help="python-can channel / group")
    p.add_argument("--port", type=int, default=0, help="udp_multicast UDP port (0: default)")
    p.add_argument("--node", type=int, default=1, help="node id 1..127")
    p.add_argument("--rate", type=int, default=128, help="sample rate until told otherwise")
    p.add_argument("--gain", type=float, default=4.096, help="ADC full scale, V")
    p.add_argument("--clock-error", type=float, default=0.0, help="crystal error, fraction")
    p.add_argument("--sensitivity", type=float, default=0.5, help="load cell, V/N")
    p.add_argument("--offset", type=float, default=0.2, help="load cell at 0 N, V")
    p.add_argument("--step", type=float, default=0.25, help="staircase step, s")
    p.add_argument("--max-force", type=float, default=1.0, help="staircase top, N")
    p.add_argument("--faults", default="", help="KIND@S[+DURATION],... kinds: silent, reset, adc")
    p.add_argument("--duration", type=float, help="seconds to run (default: until SIGTERM)")
    p.add_argument("--json", action="store_true", help="print a JSON summary at the end")
    p.add_argument(
        "--realtime-priority", type=int, default=0, help="SCHED_FIFO priority (an MCU is on time)"
    )
    args = p.parse_args(argv)
    if args.realtime_priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.realtime_priority))
        except OSError as exc:
            print(f"can_node: no real-time priority ({exc})", file=sys.stderr)
    if not 1 <= args.node <= 127:
        print(f"can_node: --node {args.node}: 1..127", file=sys.stderr)
        return 2
    try:
        bus = open_can_bus(  # isolates udp_multicast groups
            args.interface, args.channel, **({"port": args.port} if args.port else {})
        )
    except Exception as exc:
        print(f"can_node: cannot open {args.interface}:{args.channel}: {exc}", file=sys.stderr)
        return 2
    cell = LoadCell(
        lambda t: staircase_force_n(t, args.step, args.max_force),
        sensitivity_v_per_n=args.sensitivity,
        offset_v=args.offset,
    )
    node = CanSensorNode(
        bus, cell.volts, node_id=args.node, rate=args.rate, gain=args.gain,
        clock_error=args.clock_error,
    )  # fmt: skip
    t0 = node.clock()
    for item in filter(None, (s.strip() for s in args.faults.split(","))):
        try:
            kind, when = item.split("@", 1)
            at, _, dur = when.partition("+")
            node.inject(kind, t0 + float(at), float(dur) if dur else None)
        except ValueError as exc:
            print(f"can_node: fault {item!r}: {exc}", file=sys.stderr)
            return 2
    stop = {"flag": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__("flag", True))
    node.run(args.duration, lambda: stop["flag"])
    bus.shutdown()
    if args.json:
        print(json.dumps(node.summary()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
