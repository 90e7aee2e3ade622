"""Record every channel of a Bus into an LCM event log, as it runs.

The file is an ordinary LCM log (``lcm-logplayer`` replays it, ``lcm-spy`` reads it). Each event
is stamped with the injected clock (simulated time in the lockstep runtime, so a replay runs at
the trial's pace). Raw bytes are written as they came: nothing is decoded on the way.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import lcm

from ards import channels
from ards.lcm_bus import Bus


class EventLogRecorder:
    def __init__(
        self,
        bus: Bus,
        path: str | Path,
        clock: Callable[[], float],
        only: Iterable[str] | None = None,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.log = lcm.EventLog(str(self.path), "w", overwrite=True)
        self.clock = clock
        self.bus = bus
        self.events = 0
        names = (
            list(only)
            if only is not None
            else [c.name for c in channels.registry().values() if c.logged]
        )
        self._subs: list[Any] = []
        for ch in names:
            full = bus.full_name(ch)
            self._subs.append(bus.lc.subscribe(full, self._write))

    def _write(self, channel: str, data: bytes) -> None:
        self.log.write_event(int(self.clock() * 1e6), channel, data)
        self.events += 1

    def close(self) -> None:
        for s in self._subs:
            self.bus.lc.unsubscribe(s)
        self._subs.clear()
        self.log.close()

    def __enter__(self) -> EventLogRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
