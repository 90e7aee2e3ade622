"""What the launcher shows: message rates and the latest state of each part of the rig."""

from __future__ import annotations

import functools
from collections import deque
from collections.abc import Callable
from typing import Any

from ards import channels
from ards.lcm_bus import Bus

WATCHED = (
    channels.FORCE,
    channels.SAMPLER_STATUS,
    channels.ARM_STATE,
    channels.DEFLECTION,
    channels.WORKFLOW,
)
SAMPLER_STATES = {0: "idle", 1: "running", 2: "degraded", 3: "fault", 4: "stopped"}


class HealthMonitor:
    def __init__(self, bus: Bus, clock: Callable[[], float], window_s: float = 2.0) -> None:
        self.clock = clock
        self.window_s = window_s
        self.arrivals: dict[str, deque[float]] = {ch: deque() for ch in WATCHED}
        self.latest: dict[str, Any] = {}
        self.bus = bus
        for ch in WATCHED:
            bus.subscribe(ch, functools.partial(self._on, ch))
        # The commands too, only so that forged or replayed ones show in the health line.
        for info in channels.registry().values():
            if info.authenticated and info.name not in WATCHED:
                bus.subscribe(info.name, lambda _msg: None)

    def _on(self, channel: str, msg: Any) -> None:
        now = self.clock()
        q = self.arrivals[channel]
        q.append(now)
        while q and now - q[0] > self.window_s:
            q.popleft()
        self.latest[channel] = msg

    def rate_hz(self, channel: str) -> float:
        q = self.arrivals[channel]
        now = self.clock()
        while q and now - q[0] > self.window_s:
            q.popleft()
        return len(q) / self.window_s

    def streams_steady(self, force_hz: float = 110.0, arm_hz: float = 80.0) -> bool:
        """The supervisor should start only on a rig whose force and arm streams run (the vision
        service publishes only after the supervisor asks it for a baseline)."""
        return (
            self.rate_hz(channels.FORCE) >= force_hz and self.rate_hz(channels.ARM_STATE) >= arm_hz
        )

    def workflow_phase(self) -> int | None:
        wf = self.latest.get(channels.WORKFLOW)
        return None if wf is None else wf.phase

    def line(self) -> str:
        parts = []
        st = self.latest.get(channels.SAMPLER_STATUS)
        sampler = SAMPLER_STATES.get(st.state, "?") if st is not None else "no status"
        parts.append(f"force {self.rate_hz(channels.FORCE):5.1f} Hz ({sampler})")
        arm = self.latest.get(channels.ARM_STATE)
        fault = f" FAULT {arm.fault}" if arm is not None and arm.fault else ""
        parts.append(f"arm {self.rate_hz(channels.ARM_STATE):5.1f} Hz{fault}")
        d = self.latest.get(channels.DEFLECTION)
        dd = f" dD {d.d_mean_mm:+.3f}" if d is not None else ""
        parts.append(f"vision {self.rate_hz(channels.DEFLECTION):4.1f} Hz{dd}")
        wf = self.latest.get(channels.WORKFLOW)
        if wf is not None:
            from ards.workflow.machine import Phase

            parts.append(
                f"{Phase(wf.phase).name.lower()} cycle {wf.cycle} "
                f"avg {100 * wf.average_completion:4.1f} %"
            )
        else:
            parts.append("workflow: waiting")
        refused = self.bus.stats.refused
        if refused:
            parts.append(f"REFUSED {self.bus.refusal_report()}")
        parts.append(self.bus.auth.note())
        return " | ".join(parts)
