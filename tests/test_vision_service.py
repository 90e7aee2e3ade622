"""The vision service: baseline on command, rate limit, dropped and frozen frames, DEFLECTION."""

from __future__ import annotations

from dataclasses import dataclass

from ards import channels
from ards.lcm_bus import Bus
from ards.services.vision import VisionService
from fake_clock import FakeClock


@dataclass
class Frame:
    utime: int
    seq: int
    left: object
    right: object


@dataclass
class Result:
    state: int = 1
    inner_mean_mm: float = -0.2
    outer_mean_mm: float = 0.0
    d_mean_mm: float = -0.2
    threshold_mm: float = 0.12
    inner_px: int = 100
    outer_px: int = 200
    valid_fraction: float = 0.9
    processing_ms: float = 3.0


class FakeSource:
    def __init__(self) -> None:
        self.seqs: list[int] = []

    def read(self) -> Frame | None:
        if not self.seqs:
            return None
        seq = self.seqs.pop(0)
        return Frame(utime=seq * 50_000, seq=seq, left=f"L{seq}", right=f"R{seq}")


class FakeDetector:
    def __init__(self) -> None:
        self.baseline = None
        self.processed: list[object] = []

    def set_baseline(self, left: object, right: object) -> None:
        self.baseline = (left, right)

    def process(self, left: object, right: object) -> Result:
        self.processed.append(left)
        return Result()


def make(rate_hz: float = 20.0):
    t = FakeClock(0.0)
    bus = Bus("memq://", clock=t)
    src, det = FakeSource(), FakeDetector()
    svc = VisionService(bus, src, det, clock=t, rate_hz=rate_hz)
    got: list[object] = []
    bus.subscribe(channels.DEFLECTION, got.append)
    return t, bus, src, det, svc, got


def test_baseline_then_detection_with_frame_fields() -> None:
    t, bus, src, det, svc, got = make()
    src.seqs = [1, 2]
    assert not svc.step()  # no baseline yet: nothing published
    cmd = channels.message_class("vision_command_t")()
    cmd.command = cmd.COMMAND_CAPTURE_BASELINE
    bus.publish(channels.VISION_COMMAND, cmd)
    bus.drain()
    t.t = 0.05
    assert not svc.step()  # frame 2 becomes the baseline
    assert det.baseline == ("L2", "R2")
    src.seqs = [3]
    t.t = 0.10
    assert svc.step()
    bus.drain()
    assert len(got) == 1
    msg = got[0]
    assert msg.frame_seq == 3 and msg.utime_frame == 150_000 and msg.utime == 100_000
    assert msg.state == 1 and msg.d_mean_mm == -0.2 and msg.inner_px == 100
    assert svc.stats.no_baseline == 1


def test_rate_limit_drops_and_stale_frames() -> None:
    t, bus, src, det, svc, got = make(rate_hz=2.0)
    svc.has_baseline = True
    src.seqs = [1, 2, 2, 5]
    times = [0.0, 0.1, 0.2, 0.6]
    published = []
    for now in times:
        t.t = now
        published.append(svc.step())
    assert published == [True, False, False, True]
    assert svc.stats.frames_skipped == 1  # frame 2 came too soon for 2 Hz
    assert svc.stats.frames_stale == 1  # frame 2 again
    assert svc.stats.frames_dropped == 2  # 3 and 4 never came
    t.t = 2.0
    assert svc.camera_stale
