"""A recorded run in the operator page (``ards view LOG``): the log into the page's state, and
the recorded frames by time for the slider."""

from __future__ import annotations

import logging
from bisect import bisect_right
from pathlib import Path

from ards import channels
from ards.operator.recorded import (
    RecordedFrame,
    find_frames,
    frame_clock,
    read_events,
)
from ards.operator.server import Frames
from ards.operator.state import Limits, OperatorState

log = logging.getLogger(__name__)


def load_state(
    path: Path, suffix: str, limits: Limits, progress: bool = True
) -> tuple[OperatorState, int]:
    """Every registered channel of the log into a state; returns it and the events read."""
    state = OperatorState(limits)
    classes = {name: ch.msg_class for name, ch in channels.registry().items()}
    n = 0
    for ev in read_events(path, suffix):
        try:
            msg = classes[ev.channel].decode(ev.data)
        except Exception:  # a malformed event is skipped, as Bus skips it live
            continue
        state.on_event(ev.channel, msg, ev.t)
        n += 1
        if progress and n % 50_000 == 0:
            log.info("%d events read (%.0f s)", n, state.rel(ev.t))
    return state, n


def recorded_frames(state: OperatorState, dirs: list[Path]) -> list[RecordedFrame]:
    return find_frames(dirs, frame_clock(state.deflection.until(state.t_last)))


def frames_by_time(frames: list[RecordedFrame]) -> Frames:
    """The frame shown at t: the latest preview at or before t (a raw left frame if the run
    kept no previews)."""
    kinds = {f.kind for f in frames}
    shown = [f for f in frames if f.kind == ("preview" if "preview" in kinds else "left")]
    times = [f.t for f in shown]

    def at(t: float) -> tuple[int, bytes | None, str]:
        i = bisect_right(times, t)
        if i == 0:
            return -1, None, "image/jpeg"
        f = shown[i - 1]
        return i - 1, f.path.read_bytes(), f.mime

    return Frames(at=at)
