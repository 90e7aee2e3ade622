"""The CAN source: a load-cell sensor node on a python-can bus (Transport 1 of PROTOCOL.md).

The node session (version check, sequence and reset handling, silence) is ``NodeSource``; this
module moves its frames over CAN: standard-identifier data frames only (error, remote and
extended frames are not the protocol's), and a bus given as a factory can be reopened after a
bus error (``can.CanError``).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable

import can

from ards.sampler.node_source import Frame, LinkError, NodeSource


class CanLink:
    kind = "CAN bus"

    def __init__(self, bus: can.BusABC | Callable[[], can.BusABC]) -> None:
        """``bus``: an open python-can bus, or a factory (then the link can be reopened)."""
        self._factory = bus if callable(bus) and not isinstance(bus, can.BusABC) else None
        self.bus: can.BusABC | None = None if self._factory else bus  # type: ignore[assignment]
        self.reopenable = self._factory is not None

    def is_open(self) -> bool:
        return self.bus is not None

    def open(self) -> None:
        if self.bus is not None or self._factory is None:
            return
        try:
            self.bus = self._factory()
        except (can.CanError, OSError) as exc:
            raise LinkError(exc) from exc

    def close(self) -> None:
        if self.bus is not None:
            with contextlib.suppress(Exception):  # a broken bus may fail to close too
                self.bus.shutdown()
            self.bus = None

    def send(self, frame: Frame) -> None:
        assert self.bus is not None
        ident, data = frame
        try:
            self.bus.send(can.Message(arbitration_id=ident, data=data, is_extended_id=False))
        except can.CanError as exc:
            raise LinkError(exc) from exc

    def recv(self, timeout_s: float) -> Frame | None:
        assert self.bus is not None
        while True:
            try:
                msg = self.bus.recv(timeout=timeout_s)
            except can.CanError as exc:
                raise LinkError(exc) from exc
            if msg is None:
                return None
            if not (msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id):
                return msg.arbitration_id, bytes(msg.data)
            timeout_s = 0.0  # skipped a frame that is not ours: take only what is there


class CanSource(NodeSource):
    def __init__(
        self,
        bus: can.BusABC | Callable[[], can.BusABC],
        *,
        node_id: int = 1,
        rate: float = 128,
        gain: float = 4.096,
        clock: Callable[[], float] = time.monotonic,
        name: str = "can",
    ) -> None:
        """``bus``: an open python-can bus, or a factory (then the source can reopen it)."""
        self._can = CanLink(bus)
        super().__init__(self._can, node_id=node_id, rate=rate, gain=gain, clock=clock, name=name)

    @property
    def bus(self) -> can.BusABC | None:
        return self._can.bus
