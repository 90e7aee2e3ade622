"""The vision service as its own real-time process: camera -> detector -> DEFLECTION.

The stereo pair is read in this process (shared memory from the simulated rig or a frame bridge,
or OpenCV capture), because images never travel over LCM. Frames are processed as they come, up
to ``rate_hz``; dropped and stale (frozen) frames are counted and reported every few seconds. A
frozen camera publishes nothing, so the supervisor's DEFLECTION watchdog sees the silence.
"""

from __future__ import annotations

import logging
import signal
import time
from collections.abc import Callable
from typing import Any

from ards.lcm_bus import Bus
from ards.services.vision import VisionService

log = logging.getLogger(__name__)


def run_vision(
    bus: Bus,
    service: VisionService,
    *,
    clock: Callable[[], float] = time.monotonic,
    duration_s: float | None = None,
    report_every_s: float = 5.0,
    idle_sleep_s: float = 0.002,
) -> dict[str, Any]:
    stop = {"now": False}
    old = signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__("now", True))
    t0 = clock()
    next_report = t0 + report_every_s
    stale_reported = False
    try:
        while not stop["now"] and (duration_s is None or clock() - t0 < duration_s):
            bus.drain()  # VISION_COMMAND (baseline) before the next frame
            if not service.step():
                bus.handle(idle_sleep_s)
            if service.camera_stale and not stale_reported:
                log.warning("vision: no new camera frame for %.1f s", service.stale_after_s)
                stale_reported = True
            elif not service.camera_stale:
                stale_reported = False
            if clock() >= next_report:
                next_report += report_every_s
                s = service.stats
                log.info(
                    "vision: %d processed, %d dropped, %d stale, %d repeated, %d skipped, "
                    "baseline %s | %s",
                    s.frames_processed,
                    s.frames_dropped,
                    s.frames_stale,
                    s.frames_repeated,
                    s.frames_skipped,
                    "yes" if service.has_baseline else "no",
                    bus.auth_note(),
                )
    finally:
        signal.signal(signal.SIGTERM, old)
    return vars(service.stats) | {"has_baseline": service.has_baseline}
