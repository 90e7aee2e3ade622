"""A load-cell sensor node speaking firmware_proto (PROTOCOL.md), over any transport.

The node session is the same on every link; only moving frames differs (``NodeLink``: CAN
through python-can in ``can_source``, the UART's Transport 2 through pyserial in
``uart_source``).

* At start it sends PING and START with its protocol version, and accepts SAMPLE frames only
  after an ACK or HEARTBEAT of the same version (a different version is a fault).
* The node's 16-bit sequence number is extended; a gap is counted as lost conversions.
* A node reset (BOOTED heartbeat, uptime going backwards, or the sequence jumping back) is
  resynchronised: START again, and the conversions lost meanwhile are estimated from the time.
* A silent node (no frames) makes the source degraded, then faulted, while it keeps pinging;
  a link error (``LinkError``) is counted and the link reopened with a backoff.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from typing import Protocol

from ards_msgs.sampler_status_t import sampler_status_t as SamplerStatus

from ards import proto
from ards.sampler.source import HealthTracker, Reading

SILENT_AFTER_S = 0.25  # no frame for this long while running: degraded
FAULT_AFTER_S = 1.0  # ... and for this long: fault
RESTART_EVERY_S = 0.5  # how often PING + START are repeated while the node is silent or idle

Frame = tuple[int, bytes]  # (11-bit identifier, data)


class LinkError(Exception):
    """The transport failed (a bus error, a serial port gone); the source reopens the link."""


class NodeLink(Protocol):
    kind: str  # "CAN bus", "serial port": for messages
    reopenable: bool  # close() then open() gives a working link again

    def is_open(self) -> bool: ...

    def open(self) -> None:
        """Raises LinkError."""
        ...

    def close(self) -> None:
        """Never raises (a broken link may fail to close; it is dropped anyway)."""
        ...

    def send(self, frame: Frame) -> None:
        """Raises LinkError."""
        ...

    def recv(self, timeout_s: float) -> Frame | None:
        """The next protocol-shaped frame, waiting at most ``timeout_s``; raises LinkError, or
        proto.ProtocolError for a packet the transport itself could not decode."""
        ...


class NodeSource:
    def __init__(
        self,
        link: NodeLink,
        *,
        node_id: int = 1,
        rate: float = 128,
        gain: float = 4.096,
        clock: Callable[[], float] = time.monotonic,
        name: str = "node",
    ) -> None:
        if not 1 <= node_id <= proto.NODE_ID_MAX:
            raise ValueError(f"node id {node_id}: 1..{proto.NODE_ID_MAX}")
        self.link = link
        self.node_id = node_id
        self.nominal_rate_hz = float(rate)
        self.gain = gain
        self.clock = clock
        self.name = name
        self.errors = 0
        self.decode_errors = 0
        self.node_resets = 0
        self.ignored_samples = 0  # samples before the version was confirmed, or duplicates
        self._health = HealthTracker()
        self._running = False
        self._verified = False
        self._version_fault = ""
        self._token = 0
        self._pending: deque[Frame | proto.ProtocolError] = deque()
        self._seq_last: int | None = None
        self._last_sample_t: float | None = None
        self._last_frame_t = 0.0
        self._last_restart_t = -math.inf
        self._uptime_last: int | None = None
        self._node_errors_last: int | None = None
        self._resync_from: float | None = None  # last sample time before a reset or silence
        self._node_us: int | None = None  # the node's clock, unwrapped, us
        self._clock_offset: float | None = None  # host time - node time of the least-late frame
        self._offset_at: float | None = None
        self._silent_reported = False
        self._reopen_at = 0.0
        self._backoff = 0.05
        self._stop_acked = False
        self._stop_token: int | None = None

    @property
    def lsb_volts(self) -> float:
        return self.gain / 32768.0

    # ---- link ------------------------------------------------------------------------------

    def _ensure_link(self, now: float) -> bool:
        if self.link.is_open():
            return True
        if now < self._reopen_at:
            return False
        try:
            self.link.open()
        except LinkError as exc:
            self._link_error(now, f"open {self.link.kind}", exc)
            return False
        self._backoff = 0.05
        return True

    def _link_error(self, now: float, what: str, exc: BaseException) -> None:
        self.errors += 1
        self._health.error(now, f"{what}: {exc}")
        if self.link.reopenable:
            self.link.close()
            self._reopen_at = now + self._backoff
            self._backoff = min(self._backoff * 2, 1.0)

    def _send(self, command: proto.Command, arg: int = 0) -> None:
        now = self.clock()
        if not self._ensure_link(now):
            return
        self._token = (self._token + 1) & 0xFF
        frame = proto.encode(proto.CommandFrame(self.node_id, command, self._token, arg=arg))
        try:
            self.link.send(frame)
        except LinkError as exc:
            self._link_error(now, f"send {command.name}", exc)

    def _restart_node(self, now: float) -> None:
        self._last_restart_t = now
        self._send(proto.Command.PING)
        self._send(proto.Command.START, int(self.nominal_rate_hz))

    # ---- Source interface ----------------------------------------------------------------

    def start(self) -> None:
        now = self.clock()
        self._running = True
        self._last_frame_t = now
        self._silent_reported = False
        self._restart_node(now)

    def stop(self) -> None:
        self._running = False
        self._stop_acked = False
        self._send(proto.Command.STOP)
        self._stop_token = self._token

    def stop_acknowledged(self) -> bool:
        """The node confirmed STOP: every sample it sent before has been received."""
        return self._stop_acked

    def close(self) -> None:
        self.link.close()

    def set_rate(self, rate_hz: float) -> None:
        if rate_hz != int(rate_hz) or not proto.RATE_MIN_HZ <= rate_hz <= proto.RATE_MAX_HZ:
            raise ValueError(f"the node samples at {proto.RATE_MIN_HZ}..{proto.RATE_MAX_HZ} /s")
        self.nominal_rate_hz = float(rate_hz)
        self._send(proto.Command.SET_RATE, int(rate_hz))

    def health(self) -> tuple[int, str]:
        now = self.clock()
        if self._version_fault:
            return SamplerStatus.STATE_FAULT, self._version_fault
        if self._running and now - self._last_frame_t > FAULT_AFTER_S:
            return (
                SamplerStatus.STATE_FAULT,
                f"no frames from node {self.node_id} for {now - self._last_frame_t:.1f} s",
            )
        return self._health.state(now)

    def next_event_time(self) -> float | None:
        if not self._running:
            return None
        if not self.link.is_open():
            return self._reopen_at
        t = self._last_frame_t + SILENT_AFTER_S
        if self._silent_reported:
            t = max(t, self._last_restart_t + RESTART_EVERY_S)
        return t

    def wait(self, timeout_s: float) -> None:
        now = self.clock()
        if not self._ensure_link(now):
            time.sleep(max(0.0, min(timeout_s, self._reopen_at - now)))
            return
        frame: Frame | proto.ProtocolError | None
        try:
            frame = self.link.recv(max(timeout_s, 0.0))
        except LinkError as exc:
            self._link_error(now, "receive", exc)
            return
        except proto.ProtocolError as exc:
            frame = exc
        if frame is not None:
            self._pending.append(frame)

    def poll(self) -> list[Reading]:
        now = self.clock()
        readings: list[Reading] = []
        if not self._ensure_link(now):
            self._check_silence(now)
            return readings
        for _ in range(10_000):
            item: Frame | proto.ProtocolError | None
            if self._pending:
                item = self._pending.popleft()
            else:
                try:
                    item = self.link.recv(0.0)
                except LinkError as exc:
                    self._link_error(now, "receive", exc)
                    break
                except proto.ProtocolError as exc:
                    item = exc
                if item is None:
                    break
                # A frame read now may have come in after `now` was taken (this loop can be
                # preempted): stamping it with the older time would map its sample too early.
                now = self.clock()
            reading = self._on_frame(item, now)
            if reading is not None:
                readings.append(reading)
        self._check_silence(now)
        return readings

    # ---- frames ----------------------------------------------------------------------------

    def _decode_error(self, now: float, what: str, exc: proto.ProtocolError) -> None:
        self.errors += 1
        self.decode_errors += 1
        self._health.error(now, f"{what}: {exc}")

    def _on_frame(self, item: Frame | proto.ProtocolError, now: float) -> Reading | None:
        if isinstance(item, proto.ProtocolError):
            self._decode_error(now, f"undecodable packet on the {self.link.kind}", item)
            return None
        ident, data = item
        function, node = ident >> 7, ident & 0x7F
        if node != self.node_id or function == proto.Function.COMMAND:
            return None  # other nodes, and commands (ours, echoed back)
        try:
            frame = proto.decode(ident, data)
        except proto.ProtocolError as exc:
            self._decode_error(now, f"undecodable frame 0x{ident:03X}", exc)
            return None
        if self._silent_reported:
            self._silent_reported = False
            gap = now - self._last_frame_t
            self._health.error(now, f"node {self.node_id} was silent for {gap:.2f} s")
        self._last_frame_t = now
        if isinstance(frame, proto.Heartbeat):
            self._on_heartbeat(frame, now)
        elif isinstance(frame, proto.Ack):
            self._on_ack(frame, now)
        elif isinstance(frame, proto.Sample):
            return self._on_sample(frame, now)
        return None

    def _check_version(self, version: int, now: float) -> None:
        if version != proto.PROTO_VERSION:
            self._verified = False
            self._version_fault = (
                f"node {self.node_id} speaks protocol v{version}, "
                f"this sampler v{proto.PROTO_VERSION}"
            )
            self._health.error(now, self._version_fault)
        else:
            self._verified = True
            self._version_fault = ""

    def _on_heartbeat(self, hb: proto.Heartbeat, now: float) -> None:
        self._check_version(hb.proto_version, now)
        reset = bool(hb.flags & proto.HB_BOOTED) or (
            self._uptime_last is not None
            and proto.extend(self._uptime_last, hb.uptime_s, 16) < self._uptime_last
        )
        self._uptime_last = hb.uptime_s
        if reset and self._seq_last is not None:
            self._on_node_reset(now, "node reset (heartbeat)")
        if self._node_errors_last is not None and hb.error_count > self._node_errors_last:
            self.errors += hb.error_count - self._node_errors_last
            self._health.error(now, f"node {self.node_id}: {hb.error_count} ADC errors")
        self._node_errors_last = hb.error_count
        if hb.state == proto.State.FAULT:
            self._health.error(now, f"node {self.node_id} reports an ADC fault")
        idle = self._running and hb.state == proto.State.IDLE and self._verified
        # A node that just booted is restarted at once; an idle one at most every 0.2 s.
        if idle and (reset or now - self._last_restart_t >= 0.2):
            self._restart_node(now)

    def _on_ack(self, ack: proto.Ack, now: float) -> None:
        self._check_version(ack.proto_version, now)
        if ack.command == proto.Command.STOP and ack.token == self._stop_token:
            self._stop_acked = True
        if ack.result != proto.Result.OK:
            self.errors += 1
            self._health.error(now, f"node refused command {ack.command}: {ack.result.name}")

    def _sample_time(self, t_us: int, now: float) -> float:
        """The node's sample timestamp on this host's clock.

        A frame can reach us late (a busy host, a node catching up after a stall), so the time
        it arrived is not when it was sampled. The node's 24-bit microsecond clock is unwrapped
        and mapped with the smallest arrival-minus-sample offset seen (the least-delayed frame),
        which may grow by up to 1 % of elapsed time so that the node's clock error is followed.
        """
        if self._node_us is None:
            self._node_us = t_us
        else:
            self._node_us = proto.extend(self._node_us, t_us, 24)
        node_s = self._node_us * 1e-6
        candidate = now - node_s
        if self._clock_offset is None or self._offset_at is None:
            self._clock_offset = candidate
        else:
            allowed = self._clock_offset + 0.01 * max(node_s - self._offset_at, 0.0)
            self._clock_offset = min(candidate, allowed)
        self._offset_at = node_s
        return min(node_s + self._clock_offset, now)

    def _on_node_reset(self, now: float, why: str) -> None:
        self._node_us = None  # a new boot starts a new node clock
        self._clock_offset = None
        self._offset_at = None
        self.node_resets += 1
        self._health.error(now, why)
        self._resync_from = self._last_sample_t
        self._seq_last = None
        self._node_errors_last = None

    def _on_sample(self, s: proto.Sample, now: float) -> Reading | None:
        if not self._verified:
            self.ignored_samples += 1
            if now - self._last_restart_t >= RESTART_EVERY_S and not self._version_fault:
                self._restart_node(now)
            return None
        lost = 0
        if self._seq_last is not None:
            ext = proto.extend(self._seq_last, s.seq, 16)
            if ext <= self._seq_last:
                if ext < self._seq_last - 64 or s.flags & proto.SAMPLE_FIRST:
                    self._on_node_reset(now, "node reset (sequence went back)")
                else:  # a duplicate or reordered frame: never published twice
                    self.ignored_samples += 1
                    return None
            else:
                lost = ext - self._seq_last - 1
        if self._seq_last is None:
            ext = s.seq
            if self._resync_from is not None:
                # The node restarted its count: estimate the conversions lost meanwhile.
                lost = max(round((now - self._resync_from) * self.nominal_rate_hz) - 1, 0)
                self._resync_from = None
        self._seq_last = ext
        self._last_sample_t = now
        return Reading(
            raw=s.raw,
            volts=s.raw * self.lsb_volts,
            t_read=self._sample_time(s.t_us, now),
            lost_before=lost,
            saturated=bool(s.flags & proto.SAMPLE_SATURATED),
            degraded=self._health.recovering(now),
        )

    def _check_silence(self, now: float) -> None:
        if not self._running or now - self._last_frame_t <= SILENT_AFTER_S:
            return
        if not self._silent_reported:
            self._silent_reported = True
            self.errors += 1
            self._resync_from = self._last_sample_t
            self._health.error(now, f"node {self.node_id} silent")
        if now - self._last_restart_t >= RESTART_EVERY_S:
            self._restart_node(now)
