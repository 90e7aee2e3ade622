"""The vision service: cameras -> Deflection Detector -> DEFLECTION.

Reads stereo frames from a camera source (the simulated MSCS, or real cameras), runs the
detector at a configurable rate, publishes one ``deflection_t`` per processed frame, captures the
initial (baseline) pair on VISION_COMMAND, and counts dropped and stale frames.

It is stepped: ``step()`` processes the next frame that is due and returns. The lockstep runtime
calls it from its loop with a simulated clock; the rig runtime calls ``run()``, which loops on the
camera's own pacing. Images never go on the bus (DESIGN.md section 2).
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ards import channels, validate
from ards.lcm_bus import Bus
from ards.services.frame_record import FrameRecorder

log = logging.getLogger(__name__)

deflection_t = channels.message_class("deflection_t")
vision_command_t = channels.message_class("vision_command_t")


class StereoFrame(Protocol):
    utime: int
    seq: int
    left: Any
    right: Any


class StereoSource(Protocol):
    def read(self) -> StereoFrame | None: ...


class Detector(Protocol):
    def set_baseline(self, left: Any, right: Any) -> None: ...
    def process(self, left: Any, right: Any) -> Any: ...


@dataclass
class VisionStats:
    frames_read: int = 0
    frames_processed: int = 0
    frames_dropped: int = 0  # gaps in the camera's frame counter
    frames_stale: int = 0  # the same frame again (a frozen camera)
    frames_repeated: int = 0  # the same images under a new seq (a driver re-sending a buffer)
    frames_skipped: int = 0  # read but not processed because of the rate limit
    no_baseline: int = 0  # frames that came before a baseline was captured
    last_seq: int | None = None
    last_digest: bytes = b""

    def count(self, frame: StereoFrame) -> bool:
        """Count a frame just read: True if it is new, False if it repeats the last: the same
        seq (stale), or the same images under a new seq (repeated: a real sensor's noise makes
        two identical exposures impossible, so the detector must not read it as a new one)."""
        self.frames_read += 1
        if self.last_seq is not None:
            if frame.seq == self.last_seq:
                self.frames_stale += 1
                return False
            if frame.seq > self.last_seq + 1:
                self.frames_dropped += frame.seq - self.last_seq - 1
        self.last_seq = frame.seq
        digest = image_digest(frame)
        if digest == self.last_digest:
            self.frames_repeated += 1
            return False
        self.last_digest = digest
        return True


def image_digest(frame: StereoFrame) -> bytes:
    """A digest of a pair's pixels, every 4th row and column (a repeat is bit-identical)."""
    h = hashlib.blake2b(digest_size=16)
    for image in (frame.left, frame.right):
        a = np.asarray(image)
        h.update(np.ascontiguousarray(a[::4, ::4] if a.ndim >= 2 else a).tobytes())
    return h.digest()


BASELINE = "baseline"  # roles of a frame (VisionService.role_of_next_frame)
DETECT = "detect"


class VisionService:
    def __init__(
        self,
        bus: Bus,
        source: StereoSource | None,
        detector: Detector | None,
        clock: Callable[[], float],
        rate_hz: float = 20.0,
        stale_after_s: float = 0.5,
        recorder: FrameRecorder | None = None,
    ) -> None:
        """``source`` and ``detector`` None: frames are read and detected elsewhere (the
        lockstep runtime's vision process), which then drives the steps ``step`` is made of.
        ``recorder``: saves the baselines and processed frames for ``ards replay --frames``."""
        self.bus = bus
        self.recorder = recorder
        self.source = source
        self.detector = detector
        self.clock = clock
        self.rate_hz = rate_hz
        self.stale_after_s = stale_after_s
        self.stats = VisionStats()
        self.has_baseline = False
        self._want_baseline = False
        self._last_processed_t = -1e18
        self._last_new_frame_t: float | None = None
        self.refusals = validate.Refusals("vision")
        bus.subscribe(channels.VISION_COMMAND, self._on_command)

    def set_rate(self, rate_hz: float) -> None:
        """Frames per second to process (the lockstep runtime lowers it while drilling)."""
        self.rate_hz = rate_hz

    def _on_command(self, msg: Any) -> None:
        if self.refusals.refused(channels.VISION_COMMAND, validate.vision_command(msg)):
            return
        if msg.command == vision_command_t.COMMAND_CAPTURE_BASELINE:
            self._want_baseline = True

    @property
    def camera_stale(self) -> bool:
        """No new frame for ``stale_after_s``: the camera froze or stopped."""
        if self._last_new_frame_t is None:
            return False
        return self.clock() - self._last_new_frame_t > self.stale_after_s

    def step(self) -> bool:
        """Read one frame; capture the baseline or run the detector on it. True if published."""
        assert self.source is not None and self.detector is not None
        frame = self.source.read()
        if frame is None:
            return False
        now = self.clock()
        if not self.stats.count(frame):
            return False
        self._last_new_frame_t = now
        role = self.role_of_next_frame(now)
        if role == BASELINE:
            self.detector.set_baseline(frame.left, frame.right)
            if self.recorder is not None:
                self.recorder.baseline(frame)
            self.baseline_taken(frame.seq)
            return False
        if role != DETECT:
            return False
        result = self.detector.process(frame.left, frame.right)
        if self.recorder is not None:
            self.recorder.processed(frame)
        self.publish(result, frame)
        return True

    # The steps of ``step`` on their own, for a runtime that renders and detects elsewhere
    # (the lockstep runtime's vision process) but keeps this service's rules and counters.
    def role_of_next_frame(self, now: float) -> str | None:
        """What the next new frame is for: BASELINE (one was asked for), DETECT, or None (no
        baseline yet, or over the rate: counted in the statistics)."""
        if self._want_baseline:
            return BASELINE
        if not self.has_baseline:
            self.stats.no_baseline += 1
            return None
        if self.rate_hz <= 0 or now - self._last_processed_t < 1.0 / self.rate_hz - 1e-9:
            self.stats.frames_skipped += 1
            return None
        self._last_processed_t = now
        return DETECT

    def baseline_taken(self, seq: int | None = None) -> None:
        """The frame given the BASELINE role is now the detector's initial pair."""
        self.has_baseline = True
        self._want_baseline = False
        log.info("baseline captured from frame %s", "?" if seq is None else seq)

    def publish(self, result: Any, frame: StereoFrame, utime: int | None = None) -> None:
        """One detector result as DEFLECTION (stamped now, or at ``utime``)."""
        stamp = self.bus.now_utime() if utime is None else utime
        self.bus.publish(channels.DEFLECTION, to_message(result, frame, stamp))
        self.stats.frames_processed += 1


_FIELDS = (
    "inner_mean_mm",
    "outer_mean_mm",
    "d_mean_mm",
    "threshold_mm",
    "inner_px",
    "outer_px",
    "valid_fraction",
    "processing_ms",
)


def to_message(result: Any, frame: StereoFrame, utime: int) -> Any:
    """A detector result (any object with the deflection_t field names) as a deflection_t."""
    msg = deflection_t()
    msg.utime = utime
    msg.utime_frame = frame.utime
    msg.frame_seq = frame.seq
    msg.state = int(result.state)
    for name in _FIELDS:
        value = getattr(result, name)
        setattr(msg, name, type(getattr(msg, name))(value))
    return msg
