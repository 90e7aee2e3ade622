"""The Python twin of the sensor-node protocol (firmware_proto/PROTOCOL.md, version 1).

Pure Python so the Pi needs no compiled code for it. It mirrors ``firmware_proto/src/proto.c``
byte for byte; both are checked against ``firmware_proto/vectors/frames.txt``.

Every decoder raises :class:`ProtocolError` on malformed input, and nothing else: callers on the
sampler catch exactly that to count a bad frame and go on.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum
from typing import Final

# From the C header (ARDS_PROTO_VERSION) at build time; ards_fw's __init__ loads no library.
from ards_fw import PROTO_VERSION as PROTO_VERSION

CAN_DLC: Final = 8
NODE_ID_MAX: Final = 127
RATE_MIN_HZ: Final = 1
RATE_MAX_HZ: Final = 1000
UART_PACKET_MAX: Final = 15


class ProtocolError(ValueError):
    """A frame or packet that is not valid protocol version-1 data. ``code`` names the kind
    (the C library's status without the ``ARDS_ERR_`` prefix, e.g. ``"DLC"``, ``"CRC"``)."""

    def __init__(self, code: str, detail: str) -> None:
        super().__init__(f"{code}: {detail}")
        self.code = code


class Function(IntEnum):
    SAMPLE = 0x3
    ACK = 0xB
    COMMAND = 0xC
    HEARTBEAT = 0xE


class State(IntEnum):
    IDLE = 0
    RUNNING = 1
    FAULT = 2


class Command(IntEnum):
    PING = 1
    START = 2
    STOP = 3
    SET_RATE = 4
    TARE = 5


class Result(IntEnum):
    OK = 0
    BAD_VERSION = 1
    BAD_ARG = 2
    UNKNOWN_COMMAND = 3
    BAD_STATE = 4


SAMPLE_SATURATED: Final = 0x01
SAMPLE_GAP_BEFORE: Final = 0x02
SAMPLE_FIRST: Final = 0x04
SAMPLE_FLAGS_MASK: Final = 0x07

HB_BOOTED: Final = 0x04
HB_ADC_FAULT: Final = 0x08
HB_TARE_SET: Final = 0x10
HB_FLAGS_MASK: Final = 0x1C


@dataclass(frozen=True)
class Sample:
    node_id: int
    seq: int  # u16
    t_us: int  # u24, low bits of the node clock
    raw: int  # i16
    flags: int = 0


@dataclass(frozen=True)
class Heartbeat:
    node_id: int
    proto_version: int
    fw_version: int
    state: State
    flags: int
    error_count: int
    rate_hz: int
    uptime_s: int


@dataclass(frozen=True)
class CommandFrame:
    node_id: int  # 0 = every node
    command: Command
    token: int
    proto_version: int = PROTO_VERSION
    arg: int = 0


@dataclass(frozen=True)
class Ack:
    node_id: int
    command: int  # a Command, or the raw code echoed with UNKNOWN_COMMAND
    token: int
    result: Result
    proto_version: int
    value: int  # i32


Message = Sample | Heartbeat | CommandFrame | Ack


def can_id(function: Function | int, node_id: int) -> int:
    """The 11-bit identifier ``function << 7 | node_id``; raises ProtocolError when invalid."""
    if function not in Function._value2member_map_:
        raise ProtocolError("ID", f"unknown function 0x{int(function):X}")
    if not 0 <= node_id <= NODE_ID_MAX:
        raise ProtocolError("ID", f"node id {node_id} outside 0..{NODE_ID_MAX}")
    if node_id == 0 and function != Function.COMMAND:
        raise ProtocolError("ID", "only commands may go to node 0")
    return (int(function) << 7) | node_id


def _check_range(name: str, value: int, lo: int, hi: int) -> None:
    if not isinstance(value, int) or not lo <= value <= hi:
        raise ProtocolError("RANGE", f"{name} = {value!r} outside {lo}..{hi}")


def encode(msg: Message) -> tuple[int, bytes]:
    """(identifier, 8 data bytes) for any message."""
    if isinstance(msg, Sample):
        _check_range("seq", msg.seq, 0, 0xFFFF)
        _check_range("t_us", msg.t_us, 0, 0xFFFFFF)
        _check_range("raw", msg.raw, -0x8000, 0x7FFF)
        _check_range("flags", msg.flags, 0, 0xFF)
        if msg.flags & ~SAMPLE_FLAGS_MASK:
            raise ProtocolError("RANGE", f"sample flags 0x{msg.flags:02X} use reserved bits")
        data = struct.pack("<H", msg.seq) + msg.t_us.to_bytes(3, "little")
        data += struct.pack("<hB", msg.raw, msg.flags)
        return can_id(Function.SAMPLE, msg.node_id), data
    if isinstance(msg, Heartbeat):
        for name in ("proto_version", "fw_version", "error_count"):
            _check_range(name, getattr(msg, name), 0, 0xFF)
        _check_range("state", int(msg.state), 0, State.FAULT)
        _check_range("rate_hz", msg.rate_hz, 0, 0xFFFF)
        _check_range("uptime_s", msg.uptime_s, 0, 0xFFFF)
        if msg.flags & ~HB_FLAGS_MASK:
            raise ProtocolError("RANGE", f"heartbeat flags 0x{msg.flags:02X} use reserved bits")
        data = struct.pack(
            "<BBBBHH",
            msg.proto_version,
            msg.fw_version,
            int(msg.state) | msg.flags,
            msg.error_count,
            msg.rate_hz,
            msg.uptime_s,
        )
        return can_id(Function.HEARTBEAT, msg.node_id), data
    if isinstance(msg, CommandFrame):
        if msg.command not in Command._value2member_map_:
            raise ProtocolError("RANGE", f"unknown command {msg.command!r}")
        _check_range("token", msg.token, 0, 0xFF)
        _check_range("proto_version", msg.proto_version, 0, 0xFF)
        _check_range("arg", msg.arg, 0, 0xFFFFFFFF)
        data = struct.pack("<BBBBI", int(msg.command), msg.token, msg.proto_version, 0, msg.arg)
        return can_id(Function.COMMAND, msg.node_id), data
    if isinstance(msg, Ack):
        _check_range("command", msg.command, 1, 0xFF)
        _check_range("token", msg.token, 0, 0xFF)
        _check_range("result", int(msg.result), 0, Result.BAD_STATE)
        _check_range("proto_version", msg.proto_version, 0, 0xFF)
        _check_range("value", msg.value, -(2**31), 2**31 - 1)
        if msg.command not in Command._value2member_map_ and msg.result != Result.UNKNOWN_COMMAND:
            raise ProtocolError("RANGE", f"unknown command {msg.command} needs UNKNOWN_COMMAND")
        data = struct.pack(
            "<BBBBi", msg.command, msg.token, int(msg.result), msg.proto_version, msg.value
        )
        return can_id(Function.ACK, msg.node_id), data
    raise ProtocolError("RANGE", f"not a protocol message: {type(msg).__name__}")


def decode(arbitration_id: int, data: bytes | bytearray | memoryview) -> Message:
    """Decode one classic-CAN frame of the protocol; raises ProtocolError if it is not one."""
    if not isinstance(data, bytes | bytearray | memoryview):
        raise ProtocolError("NULL", f"data is {type(data).__name__}, not bytes")
    if not isinstance(arbitration_id, int) or isinstance(arbitration_id, bool):
        raise ProtocolError("NULL", f"identifier is {type(arbitration_id).__name__}, not int")
    data = bytes(data)
    ident = arbitration_id
    if not 0 <= ident <= 0x7FF:
        raise ProtocolError("ID", f"identifier 0x{ident:X} is not an 11-bit standard id")
    function, node_id = ident >> 7, ident & 0x7F
    if can_id(function, node_id) != ident:  # raises for unknown functions / node 0
        raise ProtocolError("ID", f"identifier 0x{ident:X}")
    if len(data) != CAN_DLC:
        raise ProtocolError("DLC", f"{len(data)} data bytes, expected {CAN_DLC}")
    if function == Function.SAMPLE:
        seq, t_us, raw, flags = struct.unpack("<H3shB", data)
        if flags & ~SAMPLE_FLAGS_MASK:
            raise ProtocolError("RESERVED", f"sample flags 0x{flags:02X}")
        return Sample(node_id, seq, int.from_bytes(t_us, "little"), raw, flags)
    if function == Function.HEARTBEAT:
        ver, fw, state_flags, errors, rate, uptime = struct.unpack("<BBBBHH", data)
        if state_flags & 0xE0:
            raise ProtocolError("RESERVED", f"heartbeat byte 2 = 0x{state_flags:02X}")
        if state_flags & 0x03 > State.FAULT:
            raise ProtocolError("RANGE", f"node state {state_flags & 0x03}")
        return Heartbeat(
            node_id, ver, fw, State(state_flags & 0x03), state_flags & HB_FLAGS_MASK, errors,
            rate, uptime,
        )  # fmt: skip
    if function == Function.COMMAND:
        cmd, token, ver, reserved, arg = struct.unpack("<BBBBI", data)
        if reserved:
            raise ProtocolError("RESERVED", f"command byte 3 = 0x{reserved:02X}")
        if cmd not in Command._value2member_map_:
            raise ProtocolError("RANGE", f"unknown command {cmd}")
        return CommandFrame(node_id, Command(cmd), token, ver, arg)
    cmd, token, result, ver, value = struct.unpack("<BBBBi", data)
    if cmd == 0 or result > Result.BAD_STATE:
        raise ProtocolError("RANGE", f"ack command {cmd} result {result}")
    if cmd not in Command._value2member_map_ and result != Result.UNKNOWN_COMMAND:
        raise ProtocolError("RANGE", f"ack of unknown command {cmd} with result {result}")
    return Ack(node_id, cmd, token, Result(result), ver, value)


# ---- UART transport ------------------------------------------------------------------------


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def _cobs_encode(body: bytes) -> bytes:
    out = bytearray([0])
    code_pos, code = 0, 1
    for byte in body:
        if byte == 0:
            out[code_pos] = code
            code_pos, code = len(out), 1
            out.append(0)
        else:
            out.append(byte)
            code += 1
    out[code_pos] = code
    return bytes(out)


def _cobs_decode(packet: bytes) -> bytes:
    out = bytearray()
    r = 0
    while r < len(packet):
        code = packet[r]
        r += 1
        if code == 0 or r + code - 1 > len(packet):
            raise ProtocolError("COBS", "broken COBS block")
        block = packet[r : r + code - 1]
        if 0 in block:
            raise ProtocolError("COBS", "zero byte inside a COBS block")
        out += block
        r += code - 1
        if code < 0xFF and r < len(packet):
            out.append(0)
    return bytes(out)


def uart_encode(arbitration_id: int, data: bytes) -> bytes:
    """One UART packet (with its 0x00 delimiter) carrying the frame."""
    if not 0 <= arbitration_id <= 0x7FF:
        raise ProtocolError("ID", f"identifier 0x{arbitration_id:X}")
    if len(data) > 8:
        raise ProtocolError("DLC", f"{len(data)} data bytes")
    body = struct.pack("<HB", arbitration_id, len(data)) + bytes(data)
    body += struct.pack("<H", crc16(body))
    return _cobs_encode(body) + b"\x00"


def uart_decode_packet(packet: bytes) -> tuple[int, bytes]:
    """(identifier, data) from one packet given without its delimiter."""
    if not isinstance(packet, bytes | bytearray | memoryview):
        raise ProtocolError("NULL", f"packet is {type(packet).__name__}, not bytes")
    packet = bytes(packet)
    if not 0 < len(packet) <= UART_PACKET_MAX - 1:
        raise ProtocolError("LENGTH", f"packet of {len(packet)} bytes")
    body = _cobs_decode(packet)
    if len(body) < 5:
        raise ProtocolError("LENGTH", f"body of {len(body)} bytes")
    dlc = body[2]
    if dlc > 8:
        raise ProtocolError("DLC", f"dlc {dlc}")
    if len(body) != 5 + dlc:
        raise ProtocolError("LENGTH", f"body of {len(body)} bytes for dlc {dlc}")
    (crc,) = struct.unpack_from("<H", body, 3 + dlc)
    if crc != crc16(body[: 3 + dlc]):
        raise ProtocolError("CRC", f"checksum 0x{crc:04X} != 0x{crc16(body[: 3 + dlc]):04X}")
    (ident,) = struct.unpack_from("<H", body)
    if ident > 0x7FF:
        raise ProtocolError("ID", f"identifier 0x{ident:X}")
    return ident, body[3 : 3 + dlc]


class UartReceiver:
    """Stream receiver: ``feed(bytes)`` returns the frames completed, counting bad packets."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._overflow = False
        self.errors: list[ProtocolError] = []

    def feed(self, chunk: bytes) -> list[tuple[int, bytes]]:
        frames: list[tuple[int, bytes]] = []
        for byte in bytes(chunk):
            if byte != 0:
                if len(self._buf) < UART_PACKET_MAX:
                    self._buf.append(byte)
                else:
                    self._overflow = True
                continue
            if not self._buf and not self._overflow:
                continue  # idle delimiters
            try:
                if self._overflow:
                    raise ProtocolError("LENGTH", "packet longer than any frame")
                frames.append(uart_decode_packet(bytes(self._buf)))
            except ProtocolError as exc:
                self.errors.append(exc)
            self._buf.clear()
            self._overflow = False
        return frames


def extend(previous: int, low: int, bits: int) -> int:
    """Extend a wrapping ``bits``-wide counter ``low`` to the full value nearest ``previous``."""
    size = 1 << bits
    delta = (low - previous) % size
    if delta >= size // 2:
        delta -= size
    return previous + delta
