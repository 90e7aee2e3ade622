"""The supervisor as its own real-time process (the rig runtime).

The same ``ards.workflow.Supervisor`` object the lockstep runtime steps, here fed by LCM
subscriptions in a real-time loop: every message is handled as it arrives (FORCE handlers stop a
press within the sample that crossed the limit), and ``step()`` runs at ``step_hz``. The overview
camera is read in this process for the CNN (images never go on the bus). Operators control it
over SUPERVISOR_COMMAND, or from the terminal when stdin is one.
"""

from __future__ import annotations

import json
import logging
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ards import channels
from ards.lcm_bus import Bus
from ards.validate import clipped

log = logging.getLogger(__name__)
SupervisorCommand = channels.message_class("supervisor_command_t")

KEYS = {
    "g": SupervisorCommand.COMMAND_START,
    "p": SupervisorCommand.COMMAND_PAUSE,
    "r": SupervisorCommand.COMMAND_RESUME,
    "s": SupervisorCommand.COMMAND_STOP,
    "a": SupervisorCommand.COMMAND_ACKNOWLEDGE,
}
KEY_HELP = "keys: g start, p pause, r resume, s stop, a acknowledge (then Enter)"


class LatestImage:
    """The newest frame of a camera source, or the last one when no new frame has come."""

    def __init__(self, source: Any) -> None:
        self.source = source
        self.image = None
        self.utime = 0

    def __call__(self) -> Any:
        frame = self.source.read()
        if frame is not None:
            self.image, self.utime = frame.image, frame.utime
        return self.image


def send_command(bus: Bus, command: int, arg: str = "") -> None:
    msg = SupervisorCommand()
    msg.utime = bus.now_utime()
    msg.command = command
    msg.arg = arg
    bus.publish(channels.SUPERVISOR_COMMAND, msg)


def terminal_commands(bus_factory: Callable[[], Bus], stop: threading.Event) -> threading.Thread:
    """Read operator keys from stdin and publish them as SUPERVISOR_COMMAND (own LCM handle)."""

    def loop() -> None:
        bus = bus_factory()
        print(KEY_HELP, file=sys.stderr)
        for line in sys.stdin:
            key = line.strip().lower()[:1]
            if key in KEYS:
                send_command(bus, KEYS[key], "operator terminal")
            elif key:
                print(KEY_HELP, file=sys.stderr)
            if stop.is_set():
                break

    thread = threading.Thread(target=loop, name="operator-terminal", daemon=True)
    thread.start()
    return thread


@dataclass
class SupervisorRunResult:
    outcome: str | None
    phase: str
    wall_time_s: float
    trip_reason: str
    decode_errors: dict[str, int]
    auth: dict[str, Any]  # refused / accepted messages per channel and sender (Bus.auth_summary)
    handler_errors: dict[str, int] = field(default_factory=dict)
    refused: dict[str, int] = field(default_factory=dict)  # messages refused by validate
    step_errors: int = 0


@dataclass
class GuardedStep:
    """``supervisor.step()``; an exception in it is logged (the first and every 100th), counted
    and becomes a safety stop, never the end of the loop: the arm may be moving."""

    errors: int = 0

    def __call__(self, supervisor: Any) -> None:
        try:
            supervisor.step()
        except Exception as exc:
            self.errors += 1
            if self.errors == 1 or self.errors % 100 == 0:
                log.exception("supervisor: step() raised (%d so far)", self.errors)
            supervisor.fault(clipped(f"supervisor step failed: {type(exc).__name__}: {exc}"))


def run_supervisor(
    bus: Bus,
    supervisor: Any,
    *,
    clock: Callable[[], float] = time.monotonic,
    step_hz: float = 100.0,
    auto_start: bool = True,
    linger_s: float = 1.0,
    max_wall_s: float | None = None,
    status: Callable[[Any], None] | None = None,
) -> SupervisorRunResult:
    """Loop until the workflow stops (or SIGTERM / the wall-time cap); returns the outcome."""
    stop = {"now": False}

    def on_term(*_: Any) -> None:
        stop["now"] = True

    old = signal.signal(signal.SIGTERM, on_term)
    t0 = clock()
    period = 1.0 / step_hz
    next_step = t0
    next_status = t0 + 1.0
    end_at: float | None = None
    step = GuardedStep()
    try:
        if auto_start:
            supervisor.start()
        while True:
            now = clock()
            if stop["now"] or (max_wall_s is not None and now - t0 > max_wall_s):
                if not supervisor.finished:
                    log.warning(
                        "supervisor: stopping (%s)", "SIGTERM" if stop["now"] else "time cap"
                    )
                    send_command(bus, SupervisorCommand.COMMAND_STOP, "supervisor process ending")
                    bus.drain()
                if end_at is None:
                    end_at = now + linger_s
            if supervisor.finished and end_at is None:
                end_at = now + linger_s  # let the retract play out and the last WORKFLOW go out
            if end_at is not None and now >= end_at:
                break
            bus.handle(max(0.0, min(period, next_step - now)))
            bus.drain()
            now = clock()
            if now >= next_step:
                step(supervisor)
                bus.drain()
                next_step = max(next_step + period, now - period)
            if status is not None and now >= next_status:
                status(supervisor)
                next_status += 1.0
    finally:
        signal.signal(signal.SIGTERM, old)
    return SupervisorRunResult(
        outcome=supervisor.outcome,
        phase=supervisor.phase.name.lower(),
        wall_time_s=clock() - t0,
        trip_reason=getattr(supervisor, "trip_reason", ""),
        decode_errors=dict(bus.stats.decode_errors),
        auth=bus.auth_summary(),
        handler_errors=dict(bus.stats.handler_errors),
        refused=dict(supervisor.refusals.counts),
        step_errors=step.errors,
    )


def write_summary(path: str | Path, result: SupervisorRunResult, supervisor: Any) -> None:
    s = supervisor.state
    data = {
        "outcome": result.outcome,
        "phase": result.phase,
        "wall_time_s": result.wall_time_s,
        "cycle": s.cycle,
        "average_completion": s.average,
        "palpation_rounds": s.palpation_round,
        "repeat_drilling_rounds": s.repeat_round,
        "trip_reason": result.trip_reason,
        "decode_errors": result.decode_errors,
        "auth": result.auth,
        "handler_errors": result.handler_errors,
        "refused": result.refused,
        "step_errors": result.step_errors,
    }
    Path(path).write_text(json.dumps(data, indent=2))
