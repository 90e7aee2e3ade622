"""A run's recorded LCM log and frames, read back for ``ards view`` and ``ards export``.

Frames are files beside the log: ``previews/preview_SEQ.jpg`` (the operator page's preview, kept
by the vision process) and ``frames/frame_SEQ_{left,right}.png`` (``ards vision --record``, for
``ards replay``). A frame's name holds the camera's frame counter; its time is that of the
DEFLECTION result for the nearest frame counter (the detector's results carry ``frame_seq``).
"""

from __future__ import annotations

import re
from bisect import bisect_left
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import lcm

from ards import channels
from ards.auth import read_log

RAW_FRAME = re.compile(r"frame_(\d+)_(left|right)\.png$")
PREVIEW = re.compile(r"preview_(\d+)\.jpg$")


@dataclass(frozen=True)
class LogEvent:
    t: float  # s, the log's timestamp
    channel: str  # registry name, suffix stripped
    data: bytes


def read_events(path: str | Path, suffix: str = "") -> Iterator[LogEvent]:
    """The log's events on registered channels (other channels are skipped), in order, the
    authentication envelopes unwrapped (auth.read_log, the one reader of signed logs)."""
    for t_us, name, data in read_log(path, suffix):
        yield LogEvent(t_us / 1e6, name, data)


def guess_suffix(path: str | Path) -> str:
    """The channel suffix the log was recorded with, from its first WORKFLOW or FORCE event."""
    log = lcm.EventLog(str(path), "r")
    try:
        for ev in log:
            for name in (channels.WORKFLOW, channels.FORCE, channels.ARM_STATE):
                if ev.channel.startswith(name) and ev.channel != name:
                    return ev.channel[len(name) :]
                if ev.channel == name:
                    return ""
    finally:
        log.close()
    return ""


@dataclass(frozen=True)
class RecordedFrame:
    t: float  # s, on the log's clock
    seq: int
    kind: str  # "preview", "left" or "right"
    path: Path

    @property
    def mime(self) -> str:
        return "image/jpeg" if self.path.suffix == ".jpg" else "image/png"


def frame_clock(deflections: list[tuple[float, Any]]) -> Callable[[int], float | None]:
    """frame counter -> log time, from (log time, deflection_t) pairs."""
    pairs = sorted((m.frame_seq, t) for t, m in deflections)
    seqs = [s for s, _ in pairs]

    def at(seq: int) -> float | None:
        if not pairs:
            return None
        i = bisect_left(seqs, seq)
        near = [j for j in (i - 1, i) if 0 <= j < len(pairs)]
        return pairs[min(near, key=lambda j: abs(seqs[j] - seq))][1]

    return at


def find_frames(dirs: list[Path], clock: Callable[[int], float | None]) -> list[RecordedFrame]:
    out: list[RecordedFrame] = []
    for d in dirs:
        if not d.is_dir():
            continue
        for p in d.iterdir():
            m = RAW_FRAME.search(p.name)
            if m:
                seq, kind = int(m.group(1)), m.group(2)
            elif m := PREVIEW.search(p.name):
                seq, kind = int(m.group(1)), "preview"
            else:
                continue
            t = clock(seq)
            if t is not None:
                out.append(RecordedFrame(t, seq, kind, p))
    out.sort(key=lambda f: (f.t, f.kind))
    return out


def default_frame_dirs(log_path: Path) -> list[Path]:
    return [log_path.parent / "previews", log_path.parent / "frames"]


def run_inputs(
    log_path: Path, suffix: str | None, frames: list[str] | None
) -> tuple[str, list[Path]]:
    """The channel suffix (guessed from the log unless given) and the frame directories
    (beside the log unless given) of a recorded run."""
    guessed = suffix if suffix is not None else guess_suffix(log_path)
    return guessed, [Path(d) for d in frames] if frames else default_frame_dirs(log_path)
