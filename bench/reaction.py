"""How fast does the supervisor stop a press? From the FORCE sample the stop was decided on to
the ARM_COMMAND stop, over the presses that end at the force limit, in both runtimes.

A press at a palpation point ends at the force limit when the flap does not deflect (0.40 N by
default; the supervisor stops on the sample whose force, plus its rise over ``stop_lead_s``,
reaches it). For each such stop this takes, from the messages' own stamps:

* ``decision_ms``: ARM_COMMAND stop's stamp minus the deciding FORCE sample's ``utime_sample``
  (the sample's flight from the ADC through the sampler and LCM, and the supervisor's reaction);
* ``delivery_ms``: the same sample's publish stamp minus its sample stamp (the sampler's part);
* ``peak_n``: the largest |force| in the second after the stop (what the arm's own latency
  added).

The lockstep runtime (``--lockstep``) runs ``near-complete-attached`` on the simulated clock to
the end of its first palpation round; the real-time runtime (``--realtime``) runs the same
scenario under ``ards up --sim`` (separate processes over udpm LCM) until repeat drilling
starts, which takes several minutes of wall time. ``--log RUN.lcmlog`` analyses a recorded run
instead. Target (issue 8): p99 within one force sample period (7.8 ms) plus the arm's latency.

    .venv/bin/python bench/reaction.py --lockstep
    .venv/bin/python bench/reaction.py                     # both, side by side
    .venv/bin/python bench/reaction.py --log out/up-.../trial.lcmlog --json

It prints figures; it asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ards import channels
from ards.auth import Authenticator, write_key_file
from ards.lcm_bus import DEFAULT_LCM_URL, Bus

ArmCommand = channels.message_class("arm_command_t")
Workflow = channels.message_class("workflow_state_t")
Command = channels.message_class("supervisor_command_t")
SCENARIO = "near-complete-attached"


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


class Tape:
    """FORCE, ARM_COMMAND and WORKFLOW in arrival order, from a bus or a log."""

    CHANNELS = (channels.FORCE, channels.ARM_COMMAND, channels.WORKFLOW)

    def __init__(self) -> None:
        self.items: list[tuple[str, Any]] = []

    def attach(self, bus: Bus) -> None:
        for ch in self.CHANNELS:
            bus.subscribe(ch, lambda m, ch=ch: self.items.append((ch, m)))

    @classmethod
    def from_log(cls, path: Path, suffix: str = "") -> Tape:
        from ards.rig.replay import read_events

        tape = cls()
        for _, ch, data in read_events(path, suffix):
            if ch in cls.CHANNELS:
                tape.items.append((ch, channels.channel(ch).msg_class.decode(data)))
        return tape


def analyse(tape: Tape) -> dict[str, Any]:
    """The force-limit stops of palpation in the tape."""
    phase = None
    last_force: Any = None
    presses: list[dict[str, float]] = []
    open_press: dict[str, float] | None = None
    for ch, m in tape.items:
        if ch == channels.WORKFLOW:
            phase = m.phase
            if "force limit" in m.message and presses and "limited" not in presses[-1]:
                presses[-1]["limited"] = 1.0
        elif ch == channels.FORCE:
            last_force = m
            if open_press is not None:
                if m.utime_sample <= open_press["stop_us"] + 1_000_000:
                    open_press["peak_n"] = max(open_press["peak_n"], abs(m.force_n))
                else:
                    open_press = None
        elif ch == channels.ARM_COMMAND and m.mode == ArmCommand.MODE_STOP:
            if phase != Workflow.PHASE_PALPATION or last_force is None:
                continue
            open_press = {
                "stop_us": float(m.utime),
                "decision_ms": (m.utime - last_force.utime_sample) / 1e3,
                "delivery_ms": (last_force.utime - last_force.utime_sample) / 1e3,
                "force_n": last_force.force_n,
                "peak_n": abs(last_force.force_n),
            }
            presses.append(open_press)
    limited = [p for p in presses if p.get("limited")]
    out: dict[str, Any] = {"presses_stopped": len(presses), "force_limited": len(limited)}
    if limited:
        for key in ("decision_ms", "delivery_ms"):
            vals = [p[key] for p in limited]
            p50, p99 = (float(v) for v in np.percentile(vals, [50, 99]))
            out[key] = {"p50": p50, "p99": p99, "max": max(vals)}
        out["peak_n_max"] = max(p["peak_n"] for p in limited)
        out["force_at_stop_n"] = [round(p["force_n"], 4) for p in limited]
    return out


def run_lockstep(seed: int) -> dict[str, Any]:
    from ards.runtime.lockstep import LockstepTrial
    from ards.workflow.machine import Phase

    trial = LockstepTrial(SCENARIO, seed)
    tape = Tape()
    tape.attach(trial.bus)
    t0 = time.perf_counter()
    try:
        trial.supervisor.start()
        trial.bus.drain()
        seen_palpation = False
        while not trial.supervisor.finished:
            trial.tick()
            seen_palpation |= trial._phase is Phase.PALPATION
            if seen_palpation and trial._phase is not Phase.PALPATION:
                break
        for _ in range(100):  # one simulated second more: the peak after the last stop
            trial.tick()
        trial.vision.close()
    finally:
        trial.close()
    result = analyse(tape)
    result["arm_latency_ms"] = trial.world.config.arm.latency_s * 1e3
    result["wall_s"] = round(time.perf_counter() - t0, 1)
    return result


def run_realtime(seed: int, url: str, timeout_s: float, workflow_config: Path | None) -> dict:
    """``ards up --sim`` until repeat drilling starts (or the run ends), recording here."""
    suffix = f"_rx{uuid.uuid4().hex[:8]}"
    with tempfile.TemporaryDirectory(prefix="ards-reaction-") as tmp:
        cmd = [sys.executable, "-m", "ards", "up", "--sim", "--scenario", SCENARIO]
        cmd += ["--seed", str(seed), "--lcm-url", url, "--channel-suffix", suffix]
        cmd += ["--out", str(Path(tmp) / "run"), "--json", "--quiet"]
        key_file = write_key_file(Path(tmp) / "rig.key")  # the rig's and this listener's
        cmd += ["--key-file", str(key_file)]
        if workflow_config is not None:
            cmd += ["--workflow-config", str(workflow_config)]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        bus = Bus(url, suffix, clock=time.monotonic, auth=Authenticator.from_key_file(key_file))
        tape = Tape()
        tape.attach(bus)
        t0 = time.monotonic()
        next_note = t0 + 30
        while proc.poll() is None and time.monotonic() - t0 < timeout_s:
            bus.handle(0.05)
            wf = [m for ch, m in tape.items[-50:] if ch == channels.WORKFLOW]
            if wf and wf[-1].phase == Workflow.PHASE_REPEAT_DRILLING:
                break
            if time.monotonic() > next_note:
                next_note += 30
                log(f"  real time: {time.monotonic() - t0:.0f} s, {wf[-1].message if wf else ''}")
        stop = Command()
        stop.utime, stop.command, stop.arg = int(time.monotonic() * 1e6), Command.COMMAND_STOP, ""
        bus.publish(channels.SUPERVISOR_COMMAND, stop)
        out, _ = proc.communicate(timeout=60)
        bus.drain()
    result = analyse(tape)
    try:
        run = json.loads(out)
        result["end"] = run.get("supervisor", {}).get("trip_reason") or run.get("end_reason")
    except json.JSONDecodeError:
        result["end"] = "no result from ards up"
    result["wall_s"] = round(time.monotonic() - t0, 1)
    return result


def show(name: str, r: dict[str, Any]) -> None:
    print(f"{name}: {r['force_limited']} force-limited stops of {r['presses_stopped']} presses")
    for key in ("decision_ms", "delivery_ms"):
        if key in r:
            v = r[key]
            print(f"  {key:<12} p50 {v['p50']:7.2f}  p99 {v['p99']:7.2f}  max {v['max']:7.2f} ms")
    if "peak_n_max" in r:
        print(f"  peak |F| after the stop {r['peak_n_max']:.3f} N")
    if "end" in r:
        print(f"  run ended: {r['end']}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--lockstep", action="store_true", help="only the lockstep runtime")
    p.add_argument("--realtime", action="store_true", help="only the real-time runtime")
    p.add_argument("--log", type=Path, help="analyse this recorded run instead")
    p.add_argument("--channel-suffix", default="", help="the recorded run's channel suffix")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--lcm-url", default=DEFAULT_LCM_URL)
    p.add_argument("--timeout", type=float, default=1200.0, help="real-time run cap, s")
    p.add_argument(
        "--workflow-config",
        type=Path,
        help="workflow TOML for the real-time run (wider watchdogs on a host that wakes late)",
    )
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    results: dict[str, Any] = {"target_ms": 1e3 / 128}
    if args.log is not None:
        if not args.log.exists():
            p.error(f"--log {args.log}: no such file")
        results["log"] = analyse(Tape.from_log(args.log, args.channel_suffix))
    else:
        both = not args.lockstep and not args.realtime
        if args.lockstep or both:
            log(f"lockstep: {SCENARIO} seed {args.seed} to the end of the first palpation ...")
            results["lockstep"] = run_lockstep(args.seed)
        if args.realtime or both:
            log(f"real time: ards up --sim {SCENARIO} seed {args.seed} until repeat drilling ...")
            results["realtime"] = run_realtime(
                args.seed, args.lcm_url, args.timeout, args.workflow_config
            )
    if args.json:
        print(json.dumps(results))
        return 0
    for name in ("lockstep", "realtime", "log"):
        if name in results:
            show(name, results[name])
    print(f"target: p99 decision within {results['target_ms']:.1f} ms plus the arm's latency")
    return 0


if __name__ == "__main__":
    sys.exit(main())
