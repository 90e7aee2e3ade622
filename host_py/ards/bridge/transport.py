"""The robot-driver boundary of the bridge, independent of the middleware.

``JointTransport`` is what the bridge needs from a robot driver (SmartArmStack's interface:
joint states in, joint position limits in, joint position targets out, plus the spindle);
``DriverTransport`` is the same boundary seen from the driver (the simulated robot). The ROS 1
implementations are in ``ards.bridge.ros1``; a ROS 2 one implements the same two classes and
nothing in the kinematics or the controller changes. ``loopback_pair`` joins the two in one
process (tests and the benchmark).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass
class JointSample:
    t: float  # arrival time, time.monotonic() of the receiving process
    position: np.ndarray
    velocity: np.ndarray | None = None


class JointTransport(Protocol):
    def poll(self) -> JointSample | None:
        """The newest joint state since the last call (None: nothing new)."""
        ...

    def limits(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The driver's joint position limits (min, max), once it has sent them."""
        ...

    def send_target(self, q: np.ndarray) -> None: ...

    def send_spindle(self, on: bool) -> None: ...

    def close(self) -> None: ...


class DriverTransport(Protocol):
    def publish_state(self, q: np.ndarray, qd: np.ndarray) -> None: ...

    def publish_limits(self, lower: np.ndarray, upper: np.ndarray) -> None: ...

    def poll_target(self) -> np.ndarray | None:
        """The newest joint target since the last call."""
        ...

    def poll_spindle(self) -> bool | None: ...

    def close(self) -> None: ...


class _Mailbox:
    """The newest value and when it came, shared between a middleware thread and the loop."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._value: object = None
        self._new = False

    def put(self, value: object) -> None:
        with self._lock:
            self._value, self._new = value, True

    def take(self) -> object:
        with self._lock:
            if not self._new:
                return None
            self._new = False
            return self._value

    def peek(self) -> object:
        with self._lock:
            return self._value


class _LoopbackBridge:
    def __init__(self, shared: dict[str, _Mailbox]) -> None:
        self._m = shared

    def poll(self) -> JointSample | None:
        return self._m["state"].take()  # type: ignore[return-value]

    def limits(self) -> tuple[np.ndarray, np.ndarray] | None:
        return self._m["limits"].peek()  # type: ignore[return-value]

    def send_target(self, q: np.ndarray) -> None:
        self._m["target"].put(np.array(q, dtype=float))

    def send_spindle(self, on: bool) -> None:
        self._m["spindle"].put(bool(on))

    def close(self) -> None:
        pass


class _LoopbackDriver:
    def __init__(self, shared: dict[str, _Mailbox], clock: object) -> None:
        self._m = shared
        self._clock = clock

    def publish_state(self, q: np.ndarray, qd: np.ndarray) -> None:
        t = self._clock()  # type: ignore[operator]
        self._m["state"].put(JointSample(t, np.array(q, dtype=float), np.array(qd, dtype=float)))

    def publish_limits(self, lower: np.ndarray, upper: np.ndarray) -> None:
        self._m["limits"].put((np.array(lower, dtype=float), np.array(upper, dtype=float)))

    def poll_target(self) -> np.ndarray | None:
        return self._m["target"].take()  # type: ignore[return-value]

    def poll_spindle(self) -> bool | None:
        return self._m["spindle"].take()  # type: ignore[return-value]

    def close(self) -> None:
        pass


def loopback_pair(clock: object = time.monotonic) -> tuple[JointTransport, DriverTransport]:
    """A bridge side and a driver side joined in memory."""
    shared = {k: _Mailbox() for k in ("state", "limits", "target", "spindle")}
    return _LoopbackBridge(shared), _LoopbackDriver(shared, clock)
