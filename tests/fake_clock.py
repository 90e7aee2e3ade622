"""The tests' one fake clock: a time that the test moves, read by calling it (the signature of
every ``clock`` argument in ards and sim_devices)."""

from __future__ import annotations


class FakeClock:
    """``clock()`` is ``clock.t``. ``set(t)`` moves it forward and never back (several devices
    stepped in turn may each ask for a time another already passed); with ``strict`` a step
    back is an error instead, for a test whose loop must only go forward."""

    def __init__(self, t: float = 0.0, *, strict: bool = False) -> None:
        self.t = t
        self.strict = strict

    def __call__(self) -> float:
        return self.t

    def set(self, t: float) -> None:
        if self.strict:
            assert t >= self.t, f"time goes forward: {t} after {self.t}"
        self.t = max(self.t, t)

    def advance(self, dt: float) -> float:
        self.t += dt
        return self.t
