"""The libgpiod ALERT/RDY line, against a stand-in for the gpiod v2 module (no GPIO here):
falling edges with pull-up requested, timestamps in seconds, lost edges from seqno gaps."""

from __future__ import annotations

import sys
import types
from dataclasses import dataclass
from typing import Any

import pytest
from ards.sampler.gpio import GpiodRdyLine


@dataclass
class Event:
    timestamp_ns: int
    line_seqno: int


class FakeRequest:
    def __init__(self) -> None:
        self.pending: list[Event] = []
        self.released = False

    def wait_edge_events(self, timeout: Any = None) -> bool:
        return bool(self.pending)

    def read_edge_events(self, max_events: int | None = None) -> list[Event]:
        out, self.pending = self.pending[:2], self.pending[2:]  # the kernel hands out batches
        return out

    def release(self) -> None:
        self.released = True


@pytest.fixture
def fake_gpiod(monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    seen: dict[str, Any] = {}
    gpiod = types.ModuleType("gpiod")
    line = types.ModuleType("gpiod.line")
    line.Bias = types.SimpleNamespace(PULL_UP="pull-up")  # type: ignore[attr-defined]
    line.Edge = types.SimpleNamespace(FALLING="falling")  # type: ignore[attr-defined]

    def line_settings(**kw: Any) -> dict[str, Any]:
        return kw

    def request_lines(path: str, consumer: str, config: dict[int, Any]) -> FakeRequest:
        seen.update(path=path, consumer=consumer, config=config)
        seen["request"] = FakeRequest()
        return seen["request"]

    gpiod.LineSettings = line_settings  # type: ignore[attr-defined]
    gpiod.request_lines = request_lines  # type: ignore[attr-defined]
    gpiod.line = line  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "gpiod", gpiod)
    monkeypatch.setitem(sys.modules, "gpiod.line", line)
    return seen


def test_edges_and_lost_events(fake_gpiod: dict[str, Any]) -> None:
    rdy = GpiodRdyLine("/dev/gpiochip0", 17)
    assert fake_gpiod["config"] == {17: {"edge_detection": "falling", "bias": "pull-up"}}
    req: FakeRequest = fake_gpiod["request"]
    assert not rdy.wait(0.0) and rdy.read_edges() == []
    req.pending = [Event(1_000_000_000, 1), Event(1_007_812_500, 2), Event(1_023_437_500, 4)]
    assert rdy.wait(0.01)
    assert rdy.read_edges() == pytest.approx([1.0, 1.0078125, 1.0234375])
    assert rdy.lost_edges == 1  # seqno 3 never arrived: the kernel queue overflowed
    rdy.close()
    assert req.released


def test_missing_gpiod_says_what_to_do(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "gpiod", None)
    with pytest.raises(RuntimeError, match="ready poll"):
        GpiodRdyLine("/dev/gpiochip0", 17)
