"""``ards up``: the whole rig as separate processes over LCM, watched, and stopped cleanly.

``--sim`` runs it with emulated devices: the simulated world (egg, sim arm, the CAN sensor node on
a udp_multicast bus, cameras into shared memory), the sampler reading the CAN node, the vision
service, the supervisor, and ``lcm-logger`` recording every channel. ``--config rig.toml`` runs a
real rig, where the sampler runs on the Pi and an arm bridge speaks ARM_COMMAND / ARM_STATE.
It prints a health line every second, stops everything on Ctrl-C or when the trial ends, and
writes the trial report (for --sim with the world's ground-truth score) into the run directory.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time
import uuid
from pathlib import Path

from ards.cli import CliError
from ards.config import load_toml
from ards.lcm_bus import Bus, add_lcm_arguments, lcm_tool


def sim_specs(args: argparse.Namespace, run_dir: Path, suffix: str) -> list:
    from ards.rig.launcher import ProcSpec, ards_argv

    tag = uuid.uuid4().hex[:8]
    can_group = f"239.255.{random.randint(2, 250)}.{random.randint(2, 250)}"
    stereo_shm, overview_shm = f"ards_{tag}_stereo", f"ards_{tag}_overview"
    lcm = ["--lcm-url", args.lcm_url, "--channel-suffix", suffix]
    rt = str(args.realtime_priority)
    world = ards_argv("sim", "arm", "--scenario", args.scenario, "--seed", str(args.seed), *lcm)
    world += ["--can", f"udp_multicast:{can_group}", "--stereo-shm", stereo_shm]
    world += ["--overview-shm", overview_shm, "--files-out", str(run_dir)]
    world += ["--score-out", str(run_dir / "score.json"), "--realtime-priority", rt]
    for fault in args.fault or []:
        world += ["--fault", fault]
    if args.world_config:
        world += ["--config", args.world_config]
    # The sampler and the supervisor run SCHED_FIFO above the world: the force watchdog is
    # three samples (23 ms) long.
    sampler = ards_argv("sampler", "--source", "can", "--can-interface", "udp_multicast")
    sampler += ["--can-channel", can_group, "--config", str(run_dir / "sampler.toml"), *lcm]
    sampler += ["--realtime-priority", str(args.realtime_priority + 10)]
    vision = ards_argv("vision", *lcm, "--stereo", f"shm:{stereo_shm}")
    vision += ["--calib", str(run_dir / "mscs.yaml")]
    if args.record_frames:
        vision += ["--record", str(run_dir / "frames")]
    supervisor = ards_argv("supervisor", *lcm, "--overview", f"shm:{overview_shm}")
    supervisor += ["--overview-calib", str(run_dir / "overview.json")]
    supervisor += ["--summary", str(run_dir / "supervisor.json")]
    supervisor += ["--realtime-priority", str(args.realtime_priority + 5)]
    if args.workflow_config:
        supervisor += ["--config", args.workflow_config]
    if args.max_wall_s:
        supervisor += ["--max-wall-s", str(args.max_wall_s)]
    if args.wait_for_start:
        supervisor += ["--wait-for-start"]
    return [
        logger_spec(args.lcm_url, suffix, run_dir),
        ProcSpec("world", world, critical=True, wait_for=[run_dir / "sampler.toml"]),
        ProcSpec("sampler", sampler, restart_after_s=1.0),
        ProcSpec("vision", vision),
        ProcSpec("supervisor", supervisor, ends_run=True),
    ]


def logger_spec(url: str, suffix: str, run_dir: Path):
    from ards.rig.launcher import ProcSpec

    logger = lcm_tool("lcm-logger")
    regex = f".*{suffix}" if suffix else ".*"
    # lcm-logger flushes every 100 ms by default: a crash loses at most that much.
    return ProcSpec(
        "logger",
        [logger, f"--lcm-url={url}", f"--channel={regex}", "-f", str(run_dir / "trial.lcmlog")],
        critical=True,
        start_delay_s=0.3,
    )


def rig_specs(path: str, run_dir: Path) -> tuple[list, str, str]:
    from ards.rig.config import RigConfig
    from ards.rig.launcher import ProcSpec, ards_argv

    cfg = load_toml(RigConfig, path)
    lcm = ["--lcm-url", cfg.lcm_url, "--channel-suffix", cfg.channel_suffix]
    specs = [logger_spec(cfg.lcm_url, cfg.channel_suffix, run_dir)]
    if cfg.arm_bridge.command:
        specs.append(ProcSpec("arm-bridge", cfg.arm_bridge.command, critical=True))
    if cfg.sampler.command:
        specs.append(ProcSpec("sampler", cfg.sampler.command, restart_after_s=1.0))
    vision = ards_argv(
        "vision",
        *lcm,
        "--stereo",
        cfg.vision.stereo,
        "--calib",
        cfg.vision.calib,
        "--rate",
        str(cfg.vision.rate_hz),
    )
    if cfg.vision.detector_config:
        vision += ["--detector-config", cfg.vision.detector_config]
    sup = ards_argv(
        "supervisor",
        *lcm,
        "--overview",
        cfg.supervisor.overview,
        "--overview-calib",
        cfg.supervisor.overview_calib,
        "--summary",
        str(run_dir / "supervisor.json"),
    )
    if cfg.supervisor.workflow_config:
        sup += ["--config", cfg.supervisor.workflow_config]
    if cfg.supervisor.model:
        sup += ["--model", cfg.supervisor.model]
    if cfg.supervisor.wait_for_start:
        sup += ["--wait-for-start"]
    specs += [ProcSpec("vision", vision), ProcSpec("supervisor", sup, ends_run=True)]
    return specs, cfg.lcm_url, cfg.channel_suffix


def run(args: argparse.Namespace) -> int:
    from ards.rig.health import HealthMonitor
    from ards.rig.launcher import Launcher

    if args.sim == bool(args.config):
        raise CliError("give exactly one of --sim (emulated devices) or --config RIG.toml")
    if args.sim and args.world_config:  # refused here in one line, not in the world's log
        from sim_devices.params import WorldConfig

        load_toml(WorldConfig, args.world_config)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = Path(args.out or f"out/up-{stamp}").resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    if args.sim:
        suffix = args.channel_suffix
        specs, url = sim_specs(args, run_dir, suffix), args.lcm_url
    else:
        specs, url, suffix = rig_specs(args.config, run_dir)
    bus = Bus(url, suffix, clock=time.monotonic)
    health = HealthMonitor(bus, time.monotonic)
    for spec in specs:
        if spec.name == "supervisor":
            spec.gate = health.streams_steady
    launcher = Launcher(specs, run_dir)
    next_line = [time.monotonic() + 1.0]

    def tick() -> None:
        bus.handle(0.05)
        bus.drain()
        if time.monotonic() >= next_line[0]:
            next_line[0] += 1.0
            if not args.quiet:
                print(f"[up] {health.line()} | {launcher.status()}", file=sys.stderr, flush=True)

    print(f"[up] run directory {run_dir}", file=sys.stderr)
    t0 = time.monotonic()
    reason = launcher.run(tick)
    wall = time.monotonic() - t0
    print(f"[up] stopped: {reason}", file=sys.stderr)
    result = {"run_dir": str(run_dir), "end_reason": reason, "wall_time_s": round(wall, 1)}
    sup_path = run_dir / "supervisor.json"
    if sup_path.exists():
        result["supervisor"] = json.loads(sup_path.read_text())
    log_path = run_dir / "trial.lcmlog"
    if log_path.exists():
        from ards.report import write_report

        score_path = run_dir / "score.json"
        verdict = json.loads(score_path.read_text()) if score_path.exists() else None
        summary = write_report(
            log_path,
            run_dir / "report",
            scenario=getattr(args, "scenario", ""),
            seed=getattr(args, "seed", 0),
            verdict=verdict,
            wall_time_s=wall,
            suffix=suffix,
        )
        result["report"] = str(run_dir / "report" / "report.md")
        result["outcome"] = summary.outcome
    if args.json:
        print(json.dumps(result))
    else:
        print(f"[up] report: {result.get('report', 'none (no log)')}", file=sys.stderr)
    outcome = result.get("supervisor", {}).get("outcome")
    return 0 if outcome in ("done", "stopped_for_manual_check") else 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("up", help="start the whole rig (simulated or real) as separate processes")
    p.add_argument("--sim", action="store_true", help="emulated devices (the simulated rig)")
    p.add_argument("--config", help="rig TOML for a real rig (see deploy/RIG.md)")
    p.add_argument("--scenario", default="detachable", help="simulated egg scenario (with --sim)")
    p.add_argument("--seed", type=int, default=0, help="simulated egg seed (with --sim)")
    p.add_argument(
        "--fault", action="append", help="inject a simulated fault (ards sim arm --help)"
    )
    p.add_argument("--workflow-config", help="workflow TOML for the supervisor")
    p.add_argument(
        "--world-config",
        help="(--sim) TOML over sim_devices.params.WorldConfig for the simulated world; "
        "[arm.guard] widens the sim arm's guard for a host that wakes processes late",
    )
    p.add_argument("--max-wall-s", type=float, help="stop the trial after this many seconds")
    p.add_argument(
        "--wait-for-start",
        action="store_true",
        help="(--sim) the supervisor waits for a start command (SUPERVISOR_COMMAND)",
    )
    p.add_argument("--out", help="run directory (default out/up-TIMESTAMP)")
    p.add_argument(
        "--record-frames",
        action="store_true",
        help="save stereo frames for `ards replay --frames` (--sim)",
    )
    p.add_argument("--json", action="store_true", help="print the run's result as JSON")
    p.add_argument("--quiet", action="store_true", help="no health line")
    p.add_argument(
        "--realtime-priority",
        type=int,
        default=20,
        help="SCHED_FIFO priority of the simulated world (sampler +10, supervisor +5; "
        "0 = normal scheduling for all)",
    )
    add_lcm_arguments(p)
    p.set_defaults(func=run)
