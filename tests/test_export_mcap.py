"""ards export --mcap: an LCM log with every registered channel (and recorded frames) as MCAP,
read back with the mcap reader: every channel's message count and every field match the log,
and each message validates against its generated JSON Schema."""

from __future__ import annotations

import base64
import json
import random
from collections import Counter
from pathlib import Path
from typing import Any

import lcm
import numpy as np
import pytest
from ards import channels
from ards.lcm_json import to_json, type_schema

SUFFIX = "_mcaptest"


def random_message(type_name: str, rng: random.Random, t_us: int) -> Any:
    """A message with every field set from its LCM type (lengths before arrays)."""
    cls = channels.message_class(type_name)
    msg = cls()
    lengths: dict[str, int] = {}
    for name, tn, dims in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__):
        if dims:
            n = dims[0] if isinstance(dims[0], int) else lengths[dims[0]]
            setattr(msg, name, [scalar(tn, rng) for _ in range(n)])
        else:
            v = scalar(tn, rng)
            if name.startswith("num_"):
                v = rng.randint(0, 5)
                lengths[name] = v
            setattr(msg, name, t_us if name == "utime" else v)
    return msg


def scalar(tn: str, rng: random.Random) -> Any:
    bits = {"int8_t": 7, "int16_t": 15, "int32_t": 31, "int64_t": 63}
    if tn in bits:
        return rng.randint(-(2 ** bits[tn]), 2 ** bits[tn] - 1)
    if tn in ("double", "float"):
        return rng.uniform(-1e3, 1e3)
    if tn == "boolean":
        return rng.random() < 0.5
    if tn == "string":
        return rng.choice(["", "drilling cycle 3", "ünïcode ✓"])
    raise AssertionError(f"no generator for {tn}")


@pytest.fixture
def recorded_run(tmp_path: Path) -> tuple[Path, dict[str, list[Any]]]:
    rng = random.Random(7)
    log_path = tmp_path / "trial.lcmlog"
    log = lcm.EventLog(str(log_path), "w", overwrite=True)
    sent: dict[str, list[Any]] = {ch: [] for ch in channels.registry()}
    t_us = 1_700_000_000_000_000
    for _ in range(400):
        ch = rng.choice(sorted(channels.registry()))
        t_us += rng.randint(100, 20_000)
        msg = random_message(channels.channel(ch).type_name, rng, t_us)
        if ch == channels.DEFLECTION:
            msg.frame_seq = 10 * len(sent[ch])
        log.write_event(t_us, ch + SUFFIX, msg.encode())
        sent[ch].append(msg)
    log.write_event(t_us + 1, "SOMEONE_ELSES_CHANNEL", b"\x01\x02")  # not exported
    log.close()
    import cv2

    frames = tmp_path / "frames"
    frames.mkdir()
    img = np.zeros((8, 12, 3), np.uint8)
    img[2:5, 3:9] = (10, 200, 30)
    for seq in (0, 20):
        cv2.imwrite(str(frames / f"frame_{seq:08d}_left.png"), img)
        cv2.imwrite(str(frames / f"frame_{seq:08d}_right.png"), img)
    (tmp_path / "previews").mkdir()
    ok, jpg = cv2.imencode(".jpg", img)
    (tmp_path / "previews" / "preview_00000010.jpg").write_bytes(jpg.tobytes())
    return log_path, sent


def test_round_trip_counts_fields_and_schemas(
    recorded_run: tuple[Path, dict[str, list[Any]]], tmp_path: Path
) -> None:
    from ards.cli import run
    from mcap.reader import make_reader

    log_path, sent = recorded_run
    out = tmp_path / "trial.mcap"
    assert run(["export", "--mcap", str(log_path), "--out", str(out), "--json"]) == 0
    got: dict[str, list[dict[str, Any]]] = {}
    schemas: dict[str, dict[str, Any]] = {}
    encodings = set()
    with out.open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            got.setdefault(channel.topic, []).append(json.loads(message.data))
            schemas[channel.topic] = json.loads(schema.data)
            encodings.add((channel.message_encoding, schema.encoding))
    assert encodings == {("json", "jsonschema")}
    expected = {ch: len(msgs) for ch, msgs in sent.items() if msgs}
    assert {t: len(v) for t, v in got.items() if not t.startswith("stereo/")} == expected
    for ch, msgs in sent.items():
        if not msgs:
            continue
        assert schemas[ch]["title"] == f"ards_msgs.{channels.channel(ch).type_name}"
        for want, have in zip(msgs, got[ch]):
            assert have == json.loads(json.dumps(to_json(want)))  # every field, same values
            assert set(have) == set(want.__slots__)
    # frames: two left, two right (both seqs have a DEFLECTION at their frame counter), one preview
    assert Counter({t: len(v) for t, v in got.items() if t.startswith("stereo/")}) == Counter(
        {"stereo/left": 2, "stereo/right": 2, "stereo/preview": 1}
    )
    img = got["stereo/left"][0]
    assert img["format"] == "png" and base64.b64decode(img["data"])[:4] == b"\x89PNG"
    assert schemas["stereo/left"]["title"] == "foxglove.CompressedImage"


def test_messages_validate_against_their_generated_schema(
    recorded_run: tuple[Path, dict[str, list[Any]]],
) -> None:
    jsonschema = pytest.importorskip("jsonschema")
    _, sent = recorded_run
    for ch, msgs in sent.items():
        schema = type_schema(channels.channel(ch).type_name)
        for m in msgs[:5]:
            jsonschema.validate(to_json(m), schema)
        bad = to_json(msgs[0]) | {"utime": "not a number"} if msgs else None
        if bad is not None:
            with pytest.raises(jsonschema.ValidationError):
                jsonschema.validate(bad, schema)


def test_schema_follows_the_lcm_definition() -> None:
    s = type_schema("workflow_state_t")
    assert s["properties"]["phase"] == {
        "type": "integer", "lcm_type": "int8_t", "minimum": -128, "maximum": 127,
    }  # fmt: skip
    assert s["properties"]["palpation_result"]["type"] == "array"
    assert s["properties"]["palpation_result"]["description"] == "length: num_palpation_points"
    assert "PHASE_PAUSED=8" in s["description"]
    arm = type_schema("arm_command_t")["properties"]["target_mm"]
    assert arm["minItems"] == arm["maxItems"] == 3
    assert set(type_schema("force_sample_t")["required"]) == set(
        channels.message_class("force_sample_t").__slots__
    )


def test_export_refuses_a_file_that_is_not_a_log(tmp_path: Path) -> None:
    from ards.cli import run

    assert run(["export", "--mcap", str(tmp_path / "missing.lcmlog")]) == 2
