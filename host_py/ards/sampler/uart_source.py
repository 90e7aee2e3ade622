"""The UART source: a load-cell sensor node on a serial port (Transport 2 of PROTOCOL.md).

The node session is ``NodeSource``; this module moves its frames as COBS packets with a CRC
(``ards.proto.uart_encode`` / ``UartReceiver``) through pyserial: a USB serial adapter on the
Pi, or the pty of the firmware image in QEMU (``sim_devices.devices.qemu_node``). A packet that
does not decode is counted as a decode error and the stream resynchronises at the next delimiter; a
port that fails (an adapter unplugged) is reopened with a backoff.
"""

from __future__ import annotations

import contextlib
import select
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from ards import proto
from ards.sampler.node_source import Frame, LinkError, NodeSource

BAUD_RATE = 115200  # PROTOCOL.md's recommended line settings: 115200 8N1


class SerialLink:
    kind = "serial port"
    reopenable = True

    def __init__(self, port: str, baudrate: int = BAUD_RATE) -> None:
        self.port = port
        self.baudrate = baudrate
        self.serial: Any = None
        self.bytes_sent = 0
        self._rx = proto.UartReceiver()
        self._frames: deque[Frame | proto.ProtocolError] = deque()

    def is_open(self) -> bool:
        return self.serial is not None

    def open(self) -> None:
        import serial

        try:
            self.serial = serial.Serial(self.port, self.baudrate, timeout=0, write_timeout=0.1)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise LinkError(exc) from exc
        self._rx = proto.UartReceiver()  # a new stream: drop any half packet of the old one

    def close(self) -> None:
        if self.serial is not None:
            with contextlib.suppress(Exception):  # a vanished port may fail to close
                self.serial.close()
            self.serial = None

    def send(self, frame: Frame) -> None:
        import serial

        try:
            self.bytes_sent += self.serial.write(proto.uart_encode(*frame)) or 0
        except (serial.SerialException, OSError) as exc:
            raise LinkError(exc) from exc

    def recv(self, timeout_s: float) -> Frame | None:
        import serial

        if not self._frames:
            try:
                if timeout_s > 0:
                    select.select([self.serial.fileno()], [], [], timeout_s)
                chunk = self.serial.read(max(self.serial.in_waiting, 1))
            except (serial.SerialException, OSError) as exc:
                raise LinkError(exc) from exc
            self._frames.extend(self._rx.feed(chunk))
            self._frames.extend(self._rx.errors)  # each malformed packet, once
            self._rx.errors.clear()
        if not self._frames:
            return None
        item = self._frames.popleft()
        if isinstance(item, proto.ProtocolError):
            raise item
        return item


class UartSource(NodeSource):
    def __init__(
        self,
        port: str,
        *,
        baudrate: int = BAUD_RATE,
        node_id: int = 1,
        rate: float = 128,
        gain: float = 4.096,
        clock: Callable[[], float] = time.monotonic,
        name: str = "uart",
    ) -> None:
        super().__init__(
            SerialLink(port, baudrate), node_id=node_id, rate=rate, gain=gain, clock=clock,
            name=name,
        )  # fmt: skip
