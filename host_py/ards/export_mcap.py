"""A run's LCM log (and its recorded frames) as an MCAP file for Foxglove, Lichtblick, PlotJuggler.

Every registered channel becomes a topic of the same name with JSON messages and a JSON Schema
generated from its LCM type (``ards.lcm_json``); log time = the LCM log's timestamp. Recorded
stereo frames (``frames/`` of ``ards vision --record``, ``previews/`` of the operator preview)
become ``foxglove.CompressedImage`` messages on ``stereo/left``, ``stereo/right`` and
``stereo/preview`` at the time of the detector result for that camera frame.
"""

from __future__ import annotations

import base64
import json
from collections import Counter
from collections.abc import Callable
from pathlib import Path

from mcap.writer import CompressionType, Writer

from ards import channels
from ards.lcm_json import to_json, type_schema
from ards.operator.recorded import RecordedFrame, find_frames, frame_clock, read_events

IMAGE_TOPICS = {"left": "stereo/left", "right": "stereo/right", "preview": "stereo/preview"}
# Foxglove's published schema of foxglove.CompressedImage, JSON encoding (data is base64).
COMPRESSED_IMAGE_SCHEMA = {
    "title": "foxglove.CompressedImage",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
        },
        "frame_id": {"type": "string"},
        "data": {"type": "string", "contentEncoding": "base64"},
        "format": {"type": "string"},
    },
}


def _ns(t: float) -> int:
    return round(t * 1e9)


def export_mcap(
    log_path: Path,
    out_path: Path,
    suffix: str = "",
    frame_dirs: list[Path] | None = None,
    progress: Callable[[int], None] | None = None,
) -> dict[str, int]:
    """Write the MCAP file; returns the messages written per topic."""
    counts: Counter[str] = Counter()
    classes = {name: ch.msg_class for name, ch in channels.registry().items()}
    ids: dict[str, int] = {}
    deflections: list[tuple[float, object]] = []
    with out_path.open("wb") as f:
        writer = Writer(f, compression=CompressionType.ZSTD)
        writer.start(profile="", library="ards export")

        def channel_id(topic: str, schema_name: str, schema: dict) -> int:
            if topic not in ids:
                sid = writer.register_schema(
                    name=schema_name, encoding="jsonschema", data=json.dumps(schema).encode()
                )
                ids[topic] = writer.register_channel(
                    topic=topic, message_encoding="json", schema_id=sid
                )
            return ids[topic]

        for ev in read_events(log_path, suffix):
            type_name = channels.channel(ev.channel).type_name
            try:
                msg = classes[ev.channel].decode(ev.data)
            except Exception:  # a malformed event is left out, as Bus skips it live
                continue
            if ev.channel == channels.DEFLECTION:
                deflections.append((ev.t, msg))
            cid = channel_id(ev.channel, f"ards_msgs.{type_name}", type_schema(type_name))
            t = _ns(ev.t)
            writer.add_message(
                cid, log_time=t, publish_time=t, data=json.dumps(to_json(msg)).encode()
            )
            counts[ev.channel] += 1
            if progress is not None and sum(counts.values()) % 50_000 == 0:
                progress(sum(counts.values()))
        for frame in find_frames(frame_dirs or [], frame_clock(deflections)):
            write_image(writer, channel_id, frame)
            counts[IMAGE_TOPICS[frame.kind]] += 1
        writer.finish()
    return dict(counts)


def write_image(writer: Writer, channel_id: Callable[..., int], frame: RecordedFrame) -> None:
    topic = IMAGE_TOPICS[frame.kind]
    cid = channel_id(topic, "foxglove.CompressedImage", COMPRESSED_IMAGE_SCHEMA)
    t = _ns(frame.t)
    body = {
        "timestamp": {"sec": t // 1_000_000_000, "nsec": t % 1_000_000_000},
        "frame_id": "mscs_left" if frame.kind != "right" else "mscs_right",
        "data": base64.b64encode(frame.path.read_bytes()).decode(),
        "format": "jpeg" if frame.path.suffix == ".jpg" else "png",
    }
    writer.add_message(cid, log_time=t, publish_time=t, data=json.dumps(body).encode())
