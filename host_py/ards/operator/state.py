"""What the operator page shows, kept append-only and queried at any time ``t``.

Every message goes in with the time it arrived (``on_event``); ``snapshot(t)`` gives the page's
view at ``t``: the last minute of force and dD, the latest workflow state, completion levels,
palpation results so far, the phase timeline and the health of each stream. Live, ``t`` is now;
for a recorded log it is the slider's time, so both pages are one code path.
"""

from __future__ import annotations

import math
from array import array
from bisect import bisect_left, bisect_right
from dataclasses import dataclass, field
from typing import Any

from ards import channels
from ards.workflow.config import WorkflowConfig
from ards.workflow.machine import Phase

SAMPLER_STATES = {0: "idle", 1: "running", 2: "degraded", 3: "fault", 4: "stopped"}
DEFLECTION_STATES = {0: "non_detachable", 1: "detachable", 2: "invalid"}
RESULTS = {0: "pending", 1: "detachable", 2: "non_detachable"}
RATE_WINDOW_S = 2.0
# Phases in which the supervisor's DEFLECTION watchdog runs (the vision service publishes only
# after the baseline, so before that silence is normal).
_PALPATING = {Phase.PALPATION}
_DRILLING = {Phase.DRILLING, Phase.REPEAT_DRILLING}


@dataclass(frozen=True)
class Limits:
    """The limits drawn on the traces and the watchdogs the health panel compares against: the
    supervisor's own values (its workflow config), so the page shows what the rig enforces."""

    force_limit_n: float  # palpation |Fz| limit
    hard_force_limit_n: float  # any phase
    depth_threshold_mm: float  # palpation |dD|
    exception_threshold_mm: float  # significant deflection while drilling
    force_timeout_s: float
    arm_state_timeout_s: float
    palpation_deflection_timeout_s: float
    drilling_deflection_timeout_s: float  # 0 = off

    @classmethod
    def from_config(cls, cfg: WorkflowConfig) -> Limits:
        s = cfg.safety
        return cls(
            force_limit_n=cfg.palpation.force_limit_n,
            hard_force_limit_n=s.hard_force_limit_n,
            depth_threshold_mm=cfg.palpation.depth_threshold_mm,
            exception_threshold_mm=cfg.exception.threshold_mm,
            force_timeout_s=s.force_timeout_s,
            arm_state_timeout_s=s.arm_state_timeout_s,
            palpation_deflection_timeout_s=s.palpation_deflection_timeout_s,
            drilling_deflection_timeout_s=s.drilling_deflection_timeout_s,
        )


@dataclass
class _Series:
    t: array = field(default_factory=lambda: array("d"))
    v: array = field(default_factory=lambda: array("d"))

    def window(self, t0: float, t1: float) -> tuple[list[float], list[float | None]]:
        i, j = bisect_right(self.t, t0), bisect_right(self.t, t1)
        return list(self.t[i:j]), [None if math.isnan(x) else x for x in self.v[i:j]]


@dataclass
class _Events:
    """Objects stamped with their arrival time, in order."""

    t: array = field(default_factory=lambda: array("d"))
    items: list[Any] = field(default_factory=list)

    def add(self, t: float, item: Any) -> None:
        self.t.append(t)
        self.items.append(item)

    def latest(self, t: float) -> tuple[float, Any] | None:
        i = bisect_right(self.t, t)
        return (self.t[i - 1], self.items[i - 1]) if i else None

    def until(self, t: float) -> list[tuple[float, Any]]:
        i = bisect_right(self.t, t)
        return list(zip(self.t[:i], self.items[:i]))


class OperatorState:
    def __init__(self, limits: Limits, window_s: float = 60.0) -> None:
        self.limits = limits
        self.window_s = window_s
        self.t0: float | None = None  # first arrival: the page's times are relative to it
        self.t_last = 0.0
        self.arrivals: dict[str, array] = {ch: array("d") for ch in channels.registry()}
        self.force = _Series()
        self.dd = _Series()
        self.workflow = _Events()  # workflow_state_t
        self.timeline = _Events()  # phase changes: Phase
        self.palpation = _Events()  # (round, [result names]) on change
        self.completion = _Events()  # completion_t
        self.sampler = _Events()  # sampler_status_t
        self.deflection = _Events()  # deflection_t (the latest, for the vision health)
        self.arm_faults = _Events()  # (fault, message) on change
        self._last_phase: int | None = None
        self._last_palpation: tuple[int, tuple[int, ...]] | None = None
        self._last_fault: tuple[int, str] | None = None

    def on_event(self, channel: str, msg: Any, t: float) -> None:
        """One message of ``channel`` (without suffix), arrived at ``t`` (seconds)."""
        if self.t0 is None:
            self.t0 = t
        self.t_last = max(self.t_last, t)
        arr = self.arrivals.get(channel)
        if arr is not None:
            arr.append(t)
        if channel == channels.FORCE:
            self.force.t.append(t)
            self.force.v.append(msg.force_n)
        elif channel == channels.DEFLECTION:
            self.dd.t.append(t)
            invalid = msg.state == 2
            self.dd.v.append(math.nan if invalid else msg.d_mean_mm)
            self.deflection.add(t, msg)
        elif channel == channels.WORKFLOW:
            self._on_workflow(msg, t)
        elif channel == channels.COMPLETION:
            self.completion.add(t, msg)
        elif channel == channels.SAMPLER_STATUS:
            self.sampler.add(t, msg)
        elif channel == channels.ARM_STATE:
            fault = (msg.fault, msg.fault_message)
            if fault != self._last_fault:
                self._last_fault = fault
                self.arm_faults.add(t, fault)

    def _on_workflow(self, msg: Any, t: float) -> None:
        self.workflow.add(t, msg)
        if msg.phase != self._last_phase:
            self._last_phase = msg.phase
            self.timeline.add(t, msg.phase)
        if msg.palpation_round > 0:
            key = (msg.palpation_round, tuple(msg.palpation_result))
            if key != self._last_palpation:
                self._last_palpation = key
                self.palpation.add(t, key)

    # ---- queries at a time t ----------------------------------------------------------------

    def rel(self, t: float) -> float:
        return t - (self.t0 or 0.0)

    def traces(self, t: float, since: float | None = None) -> dict[str, Any]:
        """Force and dD in (max(t - window, since), t], times relative to t0."""
        start = t - self.window_s if since is None else max(t - self.window_s, since)
        out: dict[str, Any] = {}
        for name, series in (("force", self.force), ("dd", self.dd)):
            ts, vs = series.window(start, t)
            out[name] = {"t": [round(self.rel(x), 4) for x in ts], "v": vs}
        return out

    def snapshot(self, t: float) -> dict[str, Any]:
        """Everything but the traces at time ``t``, JSON-ready."""
        wf = self.workflow.latest(t)
        workflow = None
        if wf is not None:
            m = wf[1]
            workflow = {
                "phase": Phase(m.phase).name,
                "message": m.message,
                "cycle": m.cycle,
                "average_completion": m.average_completion,
                "palpation_round": m.palpation_round,
                "repeat_round": m.repeat_round,
                "force_n": m.force_n,
                "d_mean_mm": m.d_mean_mm,
            }
        comp = self.completion.latest(t)
        completion = None
        if comp is not None:
            c = comp[1]
            completion = {"cycle": c.cycle, "level": list(c.level), "average": c.average}
        rounds: dict[int, list[str]] = {}
        for _, (rnd, results) in self.palpation.until(t):
            rounds[rnd] = [RESULTS.get(r, str(r)) for r in results]
        timeline = [
            {"t": round(self.rel(ts), 3), "phase": Phase(p).name}
            for ts, p in self.timeline.until(t)
        ]
        return {
            "t": round(self.rel(t), 3),
            "workflow": workflow,
            "completion": completion,
            "palpation": [{"round": r, "results": rounds[r]} for r in sorted(rounds)],
            "timeline": timeline,
            "health": self.health(t, Phase(wf[1].phase) if wf else None),
        }

    def rate_hz(self, channel: str, t: float) -> float:
        arr = self.arrivals[channel]
        n = bisect_right(arr, t) - bisect_left(arr, t - RATE_WINDOW_S)
        return n / RATE_WINDOW_S

    def _age(self, channel: str, t: float) -> float | None:
        arr = self.arrivals[channel]
        i = bisect_right(arr, t)
        return None if i == 0 else t - arr[i - 1]

    def watchdog_s(self, channel: str, phase: Phase | None) -> float | None:
        """The supervisor's timeout for a stream now, or None where it keeps no watchdog."""
        lim = self.limits
        if channel == channels.FORCE:
            return lim.force_timeout_s
        if channel == channels.ARM_STATE:
            return lim.arm_state_timeout_s
        if channel == channels.DEFLECTION:
            if phase in _PALPATING:
                return lim.palpation_deflection_timeout_s
            if phase in _DRILLING and lim.drilling_deflection_timeout_s > 0:
                return lim.drilling_deflection_timeout_s
        return None

    def health(self, t: float, phase: Phase | None) -> dict[str, Any]:
        streams = []
        for ch in channels.registry().values():
            age = self._age(ch.name, t)
            wd = self.watchdog_s(ch.name, phase)
            streams.append(
                {
                    "channel": ch.name,
                    "nominal_hz": ch.rate_hz,
                    "rate_hz": round(self.rate_hz(ch.name, t), 1),
                    "count": bisect_right(self.arrivals[ch.name], t),
                    "age_s": None if age is None else round(age, 3),
                    "watchdog_s": wd,
                    # Seen from this process: its own wake-up delays add to the age.
                    "late": bool(wd is not None and (age is None or age > wd)),
                }
            )
        sampler = _latest_fields(
            self.sampler.latest(t), SAMPLER_STATES,
            ("message", "source", "rate_measured_hz", "drops_total", "errors_total"),
        )  # fmt: skip
        vision = _latest_fields(
            self.deflection.latest(t), DEFLECTION_STATES,
            ("valid_fraction", "processing_ms", "frame_seq"),
        )  # fmt: skip
        fault = self.arm_faults.latest(t)
        return {
            "streams": streams,
            "sampler": sampler,
            "arm_fault": None if fault is None or not fault[1][0] else list(fault[1]),
            "vision": vision,
        }

    def limits_json(self) -> dict[str, float]:
        return dict(vars(self.limits))


def _latest_fields(
    latest: tuple[float, Any] | None, states: dict[int, str], names: tuple[str, ...]
) -> dict[str, Any] | None:
    """A status message's state by name and the named fields, or None before the first."""
    if latest is None:
        return None
    m = latest[1]
    return {"state": states.get(m.state, str(m.state))} | {k: getattr(m, k) for k in names}
