"""Start the rig's processes, watch them, and stop them all cleanly.

Children run in their own process groups so one Ctrl-C reaches the launcher only; it then sends
SIGTERM to each child in reverse start order, waits, and kills what is left. The run ends when
the supervisor exits (the trial ended), on Ctrl-C / SIGTERM, or when a process marked
``critical`` dies. Each child's output goes to a log file in the run directory.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

log = logging.getLogger(__name__)


@dataclass
class ProcSpec:
    name: str
    argv: list[str]
    critical: bool = False  # its exit ends the run
    ends_run: bool = False  # its exit is the normal end of the run (the supervisor)
    start_delay_s: float = 0.0  # wait after starting it before the next one
    wait_for: list[Path] = field(default_factory=list)  # files it writes before the next starts
    # Start only once this says the rig is ready (e.g. the sensor streams are steady).
    gate: Callable[[], bool] | None = None
    gate_timeout_s: float = 60.0
    env: dict[str, str] = field(default_factory=dict)
    # Started again this long after it died (None: never), as systemd's Restart= does for the
    # sampler on the Pi; the other processes are expected to pick it up again.
    restart_after_s: float | None = None


@dataclass
class Child:
    spec: ProcSpec
    proc: subprocess.Popen
    log_path: Path
    restarts: int = 0
    restart_at: float | None = None  # when a dead child with restart_after_s is started again

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None


class Launcher:
    def __init__(self, specs: list[ProcSpec], run_dir: Path) -> None:
        self.specs = specs
        self.run_dir = run_dir
        self.children: list[Child] = []
        self.end_reason = ""

    def start(self, tick: Callable[[], None] | None = None) -> None:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        for spec in self.specs:
            if spec.gate is not None:
                deadline = time.monotonic() + spec.gate_timeout_s
                while not spec.gate():
                    reason = self.check()
                    if reason or time.monotonic() > deadline:
                        raise RuntimeError(
                            f"not starting {spec.name}: {reason or 'the rig did not become ready'}"
                        )
                    if tick is not None:
                        tick()
                    else:
                        time.sleep(0.05)
            log_path = self.run_dir / f"{spec.name}.log"
            proc = self._spawn(spec, log_path, "wb")
            self.children.append(Child(spec, proc, log_path))
            if spec.start_delay_s:
                time.sleep(spec.start_delay_s)
            deadline = time.monotonic() + 60.0
            while not all(p.exists() for p in spec.wait_for):
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"{spec.name} did not write {spec.wait_for}; see {log_path}")
                time.sleep(0.05)

    def _spawn(self, spec: ProcSpec, log_path: Path, mode: str) -> subprocess.Popen:
        env = os.environ | spec.env | {"PYTHONUNBUFFERED": "1"}
        with log_path.open(mode) as out:
            proc = subprocess.Popen(
                spec.argv,
                stdout=out,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env=env,
                start_new_session=True,
            )
        log.info("started %s (pid %d): %s", spec.name, proc.pid, " ".join(spec.argv))
        return proc

    def child(self, name: str) -> Child:
        return next(c for c in self.children if c.spec.name == name)

    def check(self) -> str | None:
        """Why the run should end now, or None; starts again the children due for it."""
        for c in self.children:
            if c.alive:
                continue
            rc = c.proc.returncode
            if c.spec.ends_run:
                return f"{c.spec.name} ended (exit {rc})"
            if c.spec.critical:
                return f"{c.spec.name} died (exit {rc}); see {c.log_path}"
            if c.spec.restart_after_s is not None:
                self._restart_when_due(c)
        return None

    def _restart_when_due(self, c: Child) -> None:
        now = time.monotonic()
        if c.restart_at is None:
            assert c.spec.restart_after_s is not None
            c.restart_at = now + c.spec.restart_after_s
            log.warning(
                "%s exited (%s); starting it again in %.1f s",
                c.spec.name, c.proc.returncode, c.spec.restart_after_s,
            )  # fmt: skip
        elif now >= c.restart_at:
            c.proc = self._spawn(c.spec, c.log_path, "ab")
            c.restarts += 1
            c.restart_at = None

    def status(self) -> str:
        return " ".join(
            f"{c.spec.name}:{'up' if c.alive else f'exit {c.proc.returncode}'}"
            for c in self.children
        )

    def run(self, tick: Callable[[], None] | None = None, poll_s: float = 0.1) -> str:
        interrupted = {"why": ""}

        def on_signal(signum: int, _frame: object) -> None:
            interrupted["why"] = signal.Signals(signum).name

        old_int = signal.signal(signal.SIGINT, on_signal)
        old_term = signal.signal(signal.SIGTERM, on_signal)
        try:
            try:
                self.start(tick)
            except RuntimeError as exc:
                self.end_reason = str(exc)
                return self.end_reason
            while True:
                if interrupted["why"]:
                    self.end_reason = f"{interrupted['why']} received"
                    break
                reason = self.check()
                if reason:
                    self.end_reason = reason
                    break
                if tick is not None:
                    tick()
                else:
                    time.sleep(poll_s)
        finally:
            self.stop()
            signal.signal(signal.SIGINT, old_int)
            signal.signal(signal.SIGTERM, old_term)
        return self.end_reason

    def stop(self, grace_s: float = 5.0) -> None:
        for c in reversed(self.children):
            if c.alive:
                # The whole process group: a console-script wrapper's own child goes too.
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(c.proc.pid, signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        for c in reversed(self.children):
            try:
                c.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("%s did not stop in %.0f s: killing it", c.spec.name, grace_s)
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(c.proc.pid, signal.SIGKILL)
                c.proc.wait()


def ards_argv(*args: str) -> list[str]:
    """The command line of an ``ards`` subcommand in this same environment."""
    return [sys.executable, "-m", "ards", *args]
