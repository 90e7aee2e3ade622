"""ards.proto, the Python twin of firmware_proto: the shared vectors byte for byte, and
ProtocolError (never anything else) for any malformed input."""

from __future__ import annotations

from pathlib import Path

import pytest
from ards import proto
from hypothesis import given, settings
from hypothesis import strategies as st

VECTORS = Path(__file__).resolve().parent.parent / "firmware_proto" / "vectors" / "frames.txt"


def load_vectors() -> list[tuple[str, dict[str, str]]]:
    out = []
    for line in VECTORS.read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        kind, *tokens = line.split()
        out.append((kind, dict(t.split("=", 1) for t in tokens)))
    return out


def unhex(text: str) -> bytes:
    return b"" if text == "-" else bytes.fromhex(text)


def message_of(kind: str, kv: dict[str, str]) -> proto.Message:
    f = {k: int(v, 0) for k, v in kv.items() if k not in ("id", "data", "uart")}
    if kind == "sample":
        return proto.Sample(**f)
    if kind == "heartbeat":
        return proto.Heartbeat(**{**f, "state": proto.State(f["state"])})
    if kind == "command":
        return proto.CommandFrame(**{**f, "command": proto.Command(f["command"])})
    return proto.Ack(**{**f, "result": proto.Result(f["result"])})


VALID = [(k, kv) for k, kv in load_vectors() if k in ("sample", "heartbeat", "command", "ack")]
BAD_FRAMES = [kv for k, kv in load_vectors() if k == "bad_frame"]
BAD_UART = [kv for k, kv in load_vectors() if k == "bad_uart"]


def test_vector_file_covers_every_kind() -> None:
    kinds = {k for k, _ in load_vectors()}
    assert kinds == {"sample", "heartbeat", "command", "ack", "bad_frame", "bad_uart"}
    assert len(VALID) >= 20 and len(BAD_FRAMES) >= 10 and len(BAD_UART) >= 5


@pytest.mark.parametrize(("kind", "kv"), VALID, ids=lambda v: v if isinstance(v, str) else "")
def test_valid_vector(kind: str, kv: dict[str, str]) -> None:
    msg = message_of(kind, kv)
    ident, data = proto.encode(msg)
    assert ident == int(kv["id"], 0)
    assert data == unhex(kv["data"])
    assert proto.decode(ident, data) == msg
    packet = proto.uart_encode(ident, data)
    assert packet == unhex(kv["uart"])
    assert proto.uart_decode_packet(packet[:-1]) == (ident, data)


@pytest.mark.parametrize("kv", BAD_FRAMES)
def test_bad_frame_vector(kv: dict[str, str]) -> None:
    with pytest.raises(proto.ProtocolError) as exc:
        proto.decode(int(kv["id"], 0), unhex(kv["data"]))
    assert exc.value.code == kv["error"]


@pytest.mark.parametrize("kv", BAD_UART)
def test_bad_uart_vector(kv: dict[str, str]) -> None:
    with pytest.raises(proto.ProtocolError) as exc:
        proto.uart_decode_packet(unhex(kv["packet"]))
    assert exc.value.code == kv["error"]


def test_crc16_check_value() -> None:
    assert proto.crc16(b"123456789") == 0x29B1


def test_uart_receiver_resynchronises() -> None:
    ident, data = proto.encode(proto.Sample(1, 7, 1000, -5, 0))
    packet = proto.uart_encode(ident, data)
    rx = proto.UartReceiver()
    stream = b"\x13\x37" + b"\x42" * 20 + b"\x00" + packet + packet[:5] + b"\x00" + packet
    frames = rx.feed(stream[:9]) + rx.feed(stream[9:])  # split anywhere
    assert frames == [(ident, data), (ident, data)]
    assert len(rx.errors) == 2 and rx.errors[0].code == "LENGTH"


def test_extend_wrapping_counters() -> None:
    assert proto.extend(65535, 0, 16) == 65536
    assert proto.extend(65536 + 10, 5, 16) == 65536 + 5
    assert proto.extend(0x1FFFFFF, 0x000010, 24) == 0x2000010


def test_encode_refuses_out_of_range() -> None:
    with pytest.raises(proto.ProtocolError):
        proto.encode(proto.Sample(1, 70000, 0, 0))
    with pytest.raises(proto.ProtocolError):
        proto.encode(proto.Sample(0, 1, 0, 0))  # only commands go to node 0
    with pytest.raises(proto.ProtocolError):
        proto.encode(proto.Sample(1, 1, 0, 0, flags=0x80))


def test_non_bytes_input_is_a_protocol_error() -> None:
    for args in ((0x181, 8), (0x181, None), ("0x181", b"\x00" * 8), (None, b"")):
        with pytest.raises(proto.ProtocolError):
            proto.decode(*args)  # type: ignore[arg-type]
    with pytest.raises(proto.ProtocolError):
        proto.uart_decode_packet(14)  # type: ignore[arg-type]


@settings(max_examples=1500, deadline=None)
@given(st.integers(min_value=-10, max_value=0x900), st.binary(max_size=12))
def test_decoder_raises_only_protocol_error(ident: int, data: bytes) -> None:
    try:
        msg = proto.decode(ident, data)
    except proto.ProtocolError:
        return
    assert proto.encode(msg) == (ident, data)  # whatever decodes re-encodes to the same bytes


@settings(max_examples=1500, deadline=None)
@given(st.binary(max_size=20))
def test_uart_decoder_raises_only_protocol_error(packet: bytes) -> None:
    try:
        ident, data = proto.uart_decode_packet(packet)
    except proto.ProtocolError:
        return
    assert proto.uart_encode(ident, data) == packet + b"\x00"


@settings(max_examples=500, deadline=None)
@given(st.lists(st.binary(max_size=30), max_size=8))
def test_uart_stream_never_raises(chunks: list[bytes]) -> None:
    rx = proto.UartReceiver()
    for chunk in chunks:
        for ident, data in rx.feed(chunk):
            assert 0 <= ident <= 0x7FF and len(data) <= 8


@settings(max_examples=1000, deadline=None)
@given(
    st.integers(1, 127),
    st.integers(0, 0xFFFF),
    st.integers(0, 0xFFFFFF),
    st.integers(-0x8000, 0x7FFF),
    st.integers(0, 7),
)
def test_sample_round_trip(node: int, seq: int, t_us: int, raw: int, flags: int) -> None:
    msg = proto.Sample(node, seq, t_us, raw, flags)
    assert proto.decode(*proto.encode(msg)) == msg
