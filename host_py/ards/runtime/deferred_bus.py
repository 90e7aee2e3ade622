"""The simulated devices' side of the lockstep bus.

The lockstep runs the physics to the end of a tick before the sampler's conversions inside it,
so what the sim arm publishes at the tick's end would reach the supervisor while the runtime's
clock still reads a conversion up to a tick earlier: a reaction stamped before its cause.
``DeferredPublisher`` holds such a message until the clock reaches its stamp.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any


class DeferredPublisher:
    """A Bus for the world's devices: publish waits for the clock; the rest goes through."""

    def __init__(self, bus: Any, clock: Callable[[], float]) -> None:
        self.bus = bus
        self.clock = clock
        self._held: deque[tuple[float, str, Any]] = deque()

    def publish(self, channel: str, msg: Any) -> None:
        t = msg.utime * 1e-6
        if not self._held and t <= self.clock() + 1e-9:
            self.bus.publish(channel, msg)
        else:
            self._held.append((t, channel, msg))

    def release(self) -> int:
        """Publish what the clock has now reached, in the order it was published; returns
        how many (the runtime drains the bus again only then: this runs at every conversion)."""
        now = self.clock() + 1e-9
        n = 0
        while self._held and self._held[0][0] <= now:
            _, channel, msg = self._held.popleft()
            self.bus.publish(channel, msg)
            n += 1
        return n

    def __getattr__(self, name: str) -> Any:  # subscribe, unsubscribe, stats: the bus's own
        return getattr(self.bus, name)
