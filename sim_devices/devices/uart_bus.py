"""A python-can bus over a byte stream in Transport 2 of PROTOCOL.md (COBS packets with a CRC),
so the emulated node of ``sim_devices.devices.can_node`` (the firmware's C logic) can be the far
end of a serial line, e.g. the master side of a pty whose slave ``ards sampler --source uart``
opens.
"""

from __future__ import annotations

import os
import select
from collections import deque

import can
from ards import proto


class UartStreamBus(can.BusABC):
    def __init__(self, fd: int, **kwargs: object) -> None:
        """``fd``: an open file descriptor of the stream (read and written as is)."""
        self.fd = fd
        self.bytes_written = 0
        self.packet_errors = 0
        self._rx = proto.UartReceiver()
        self._frames: deque[tuple[int, bytes]] = deque()
        super().__init__(channel=f"fd{fd}", **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        packet = proto.uart_encode(msg.arbitration_id, bytes(msg.data[: msg.dlc]))
        os.write(self.fd, packet)
        self.bytes_written += len(packet)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if not self._frames:
            ready, _, _ = select.select([self.fd], [], [], timeout)
            if ready:
                self._frames.extend(self._rx.feed(os.read(self.fd, 4096)))
                self.packet_errors += len(self._rx.errors)
                self._rx.errors.clear()
        if not self._frames:
            return None, False
        ident, data = self._frames.popleft()
        return can.Message(arbitration_id=ident, data=data, is_extended_id=False), False
