"""The ADS1115 ALERT/RDY line as a conversion-ready signal.

``RdyLine`` is the small interface the ADS1115 source needs: the timestamps of falling edges
since the last call, and a blocking wait for the real-time loop. On the Raspberry Pi it is a
GPIO line through libgpiod (``GpiodRdyLine``, the ``gpiod`` PyPI package, imported only when
used so the sampler runs without it in simulation); in simulation ``sim_devices.devices.ads1115``'s
``chip.rdy`` provides the same interface. Edge timestamps are CLOCK_MONOTONIC seconds, the clock
the sampler runs on in real time.
"""

from __future__ import annotations

import datetime
from typing import Any, Protocol


class RdyLine(Protocol):
    lost_edges: int  # edges the event queue dropped (overflow); each one is a lost conversion

    def read_edges(self) -> list[float]:
        """Falling-edge times since the last call, oldest first; never blocks."""
        ...

    def wait(self, timeout_s: float) -> bool:
        """Block until an edge is pending or the timeout passes (real time only)."""
        ...


class GpiodRdyLine:
    """ALERT/RDY on a GPIO line via libgpiod v2 (open drain: the line is pulled up here)."""

    def __init__(self, chip_path: str, line: int, consumer: str = "ards-sampler") -> None:
        try:
            import gpiod
            from gpiod.line import Bias, Edge
        except ImportError as exc:
            raise RuntimeError(
                "the ALERT/RDY line needs the gpiod package (pip install 'ards[pi]'), "
                "or use --ready poll"
            ) from exc
        self._line = line
        self.lost_edges = 0
        self._last_seqno: int | None = None
        settings = gpiod.LineSettings(edge_detection=Edge.FALLING, bias=Bias.PULL_UP)
        try:
            self._request: Any = gpiod.request_lines(
                chip_path, consumer=consumer, config={line: settings}
            )
        except OSError as exc:
            raise RuntimeError(f"cannot request GPIO line {line} on {chip_path}: {exc}") from exc

    def read_edges(self) -> list[float]:
        edges: list[float] = []
        while self._request.wait_edge_events(datetime.timedelta(0)):
            for event in self._request.read_edge_events():
                if self._last_seqno is not None and event.line_seqno > self._last_seqno + 1:
                    self.lost_edges += event.line_seqno - self._last_seqno - 1
                self._last_seqno = event.line_seqno
                edges.append(event.timestamp_ns / 1e9)
        return edges

    def wait(self, timeout_s: float) -> bool:
        return bool(self._request.wait_edge_events(datetime.timedelta(seconds=max(timeout_s, 0))))

    def close(self) -> None:
        self._request.release()
