"""firmware_proto/ards_node.dbc read by cantools agrees with the protocol: every vector of
vectors/frames.txt decodes to its fields and encodes to its bytes, and random frames decode as
the Python twin (ards.proto) decodes them."""

from __future__ import annotations

import subprocess
import sys
from functools import cache
from pathlib import Path
from typing import Any

import pytest
from ards import proto
from ards.proto_dbc import dbc_text
from hypothesis import given, settings
from hypothesis import strategies as st
from test_proto import VALID, unhex

cantools = pytest.importorskip("cantools", reason="cantools (the dev extra) is not installed")

MESSAGE = {"sample": "SAMPLE", "heartbeat": "HEARTBEAT", "command": "COMMAND", "ack": "ACK"}


@cache
def db(node_id: int) -> Any:
    return cantools.database.load_string(dbc_text(node_id), database_format="dbc")


def dbc_fields(kind: str, kv: dict[str, str]) -> dict[str, int]:
    """A vector's fields as the DBC's signals."""
    f = {k: int(v, 0) for k, v in kv.items() if k not in ("id", "data", "uart", "node_id")}
    if kind == "sample":
        flags = f.pop("flags")
        f |= {"saturated": flags & 1, "gap_before": flags >> 1 & 1, "first": flags >> 2 & 1}
        f["reserved"] = flags >> 3
    elif kind == "heartbeat":
        fw, flags = f.pop("fw_version"), f.pop("flags")
        f |= {"fw_major": fw >> 4, "fw_minor": fw & 15}
        f |= {"booted": flags >> 2 & 1, "adc_fault": flags >> 3 & 1, "tare_set": flags >> 4 & 1}
        f["reserved"] = 0
    elif kind == "command":
        f["reserved"] = 0
    return f


def message_for(kind: str, node_id: int) -> Any:
    name = "COMMAND_ALL" if kind == "command" and node_id == 0 else MESSAGE[kind]
    return db(max(node_id, 1)).get_message_by_name(name)


@pytest.mark.parametrize(("kind", "kv"), VALID, ids=lambda v: v if isinstance(v, str) else "")
def test_vector_through_the_dbc(kind: str, kv: dict[str, str]) -> None:
    node_id = int(kv["node_id"])
    msg = message_for(kind, node_id)
    ident, data = int(kv["id"], 0), unhex(kv["data"])
    assert msg.frame_id == ident
    assert msg.length == 8
    fields = dbc_fields(kind, kv)
    assert msg.decode(data, decode_choices=False, scaling=False) == fields
    assert msg.encode(fields, scaling=False, strict=True) == data
    # cantools' database-level decode (what `cantools decode` does) finds the message by id
    assert db(max(node_id, 1)).decode_message(ident, data, decode_choices=False) == fields


def test_every_node_id_renumbers_every_function() -> None:
    for node_id in (1, 2, 64, 127):
        ids = {m.name: m.frame_id for m in db(node_id).messages}
        assert ids == {
            "SAMPLE": 0x180 | node_id,
            "ACK": 0x580 | node_id,
            "COMMAND": 0x600 | node_id,
            "COMMAND_ALL": 0x600,
            "HEARTBEAT": 0x700 | node_id,
        }
    with pytest.raises(ValueError, match="node id 0"):
        dbc_text(0)


def test_choices_name_the_protocol_enums() -> None:
    hb = db(1).get_message_by_name("HEARTBEAT")
    assert {int(k): str(v) for k, v in hb.get_signal_by_name("state").choices.items()} == {
        s.value: s.name for s in proto.State
    }
    ack = db(1).get_message_by_name("ACK")
    assert {int(k): str(v) for k, v in ack.get_signal_by_name("result").choices.items()} == {
        r.value: r.name for r in proto.Result
    }
    cmd = db(1).get_message_by_name("COMMAND")
    assert {int(k): str(v) for k, v in cmd.get_signal_by_name("command").choices.items()} == {
        c.value: c.name for c in proto.Command
    }


def twin_fields(m: proto.Message) -> tuple[str, dict[str, int]]:
    """The Python twin's decoded message as the vector file writes it."""
    if isinstance(m, proto.Sample):
        return "sample", {"seq": m.seq, "t_us": m.t_us, "raw": m.raw, "flags": m.flags}
    if isinstance(m, proto.Heartbeat):
        keys = ("proto_version", "fw_version", "flags", "error_count", "rate_hz", "uptime_s")
        return "heartbeat", {k: int(getattr(m, k)) for k in keys} | {"state": int(m.state)}
    if isinstance(m, proto.CommandFrame):
        keys = ("token", "proto_version", "arg")
        return "command", {k: getattr(m, k) for k in keys} | {"command": int(m.command)}
    assert isinstance(m, proto.Ack)
    keys = ("command", "token", "proto_version", "value")
    return "ack", {k: getattr(m, k) for k in keys} | {"result": int(m.result)}


@settings(max_examples=300, deadline=None)
@given(
    function=st.sampled_from([0x3, 0xB, 0xC, 0xE]),
    node_id=st.integers(1, 127),
    data=st.binary(min_size=8, max_size=8),
)
def test_random_frames_decode_as_the_python_twin(function: int, node_id: int, data: bytes) -> None:
    ident = function << 7 | node_id
    try:
        twin = proto.decode(ident, data)
    except proto.ProtocolError:
        return  # malformed for the protocol (reserved bits, ranges): the DBC has no opinion
    kind, fields = twin_fields(twin)
    decoded = db(node_id).decode_message(ident, data, decode_choices=False, scaling=False)
    assert decoded == dbc_fields(kind, {k: str(v) for k, v in fields.items()})


def test_cantools_decode_reads_candump_lines(tmp_path: Path) -> None:
    """What a lab types: candump's output piped into `cantools decode` with the DBC."""
    dbc = tmp_path / "ards_node.dbc"
    dbc.write_text(dbc_text(1))
    lines = [f"  can0  {kv['id'][2:]}   [8]  {' '.join(kv['data'][i:i+2] for i in range(0, 16, 2))}"
             for kind, kv in VALID if kv["node_id"] == "1"]  # fmt: skip
    out = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", str(dbc)],
        input="\n".join(lines) + "\n", capture_output=True, text=True, timeout=120, check=True,
    ).stdout  # fmt: skip
    assert out.count("SAMPLE(") == sum(kv["id"] == "0x181" for _, kv in VALID)
    assert "t_us: 123456 us" in out and "raw: -2 counts" in out
    assert "state: RUNNING" in out and "command: TARE" in out
    assert "result: UNKNOWN_COMMAND" in out  # an ACK of a command code the node did not know
    assert "Unknown frame" not in out
