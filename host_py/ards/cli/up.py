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
import logging
import random
import time
import uuid
from pathlib import Path
from typing import Any

from ards.auth import authenticator_for, write_key_file
from ards.cli import CliError
from ards.cli.output import JSON_PARENT, emit
from ards.config import load_toml
from ards.lcm_bus import Bus, add_lcm_arguments, lcm_tool

log = logging.getLogger(__name__)


def auth_argv(key_file: str | None, insecure: bool) -> list[str]:
    """The key options every child of the rig is given (the same key for all)."""
    return ["--insecure"] if insecure else ["--key-file", str(key_file)]


def sim_specs(args: argparse.Namespace, run_dir: Path, suffix: str, key_file: str | None) -> list:
    from ards.rig.launcher import ProcSpec, ards_argv

    tag = uuid.uuid4().hex[:8]
    can_group = f"239.255.{random.randint(2, 250)}.{random.randint(2, 250)}"
    stereo_shm, overview_shm = f"ards_{tag}_stereo", f"ards_{tag}_overview"
    lcm = ["--lcm-url", args.lcm_url, "--channel-suffix", suffix]
    lcm += auth_argv(key_file, args.insecure)
    rt = str(args.realtime_priority)
    world = ards_argv("sim", "arm", "--scenario", args.scenario, "--seed", str(args.seed), *lcm)
    world += ["--can", f"udp_multicast:{can_group}", "--stereo-shm", stereo_shm]
    world += ["--overview-shm", overview_shm, "--files-out", str(run_dir)]
    world += ["--score-out", str(run_dir / "score.json"), "--realtime-priority", rt]
    for fault in args.fault or []:
        world += ["--fault", fault]
    if args.world_config:
        world += ["--config", args.world_config]
    ros_specs: list = []
    if args.arm == "ros":  # the joint-space robot behind ROS, driven by `ards arm-bridge`
        world, ros_specs = ros_arm_specs(args, run_dir, lcm, world)
    # The sampler and the supervisor run SCHED_FIFO above the world: the force watchdog is
    # three samples (23 ms) long.
    sampler = ards_argv("sampler", "--source", "can", "--can-interface", "udp_multicast")
    sampler += ["--can-channel", can_group, "--config", str(run_dir / "sampler.toml"), *lcm]
    sampler += ["--realtime-priority", str(args.realtime_priority + 10)]
    vision = ards_argv("vision", *lcm, "--stereo", f"shm:{stereo_shm}")
    vision += ["--calib", str(run_dir / "mscs.yaml"), *preview_args(run_dir)]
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
    page = operator_specs(args, args.lcm_url, suffix, run_dir, 0, "127.0.0.1", key_file)
    ros_env = ros_specs[0].env if ros_specs else {}
    return [
        logger_spec(args.lcm_url, suffix, run_dir),
        *page,
        *ros_specs[:1],
        ProcSpec("world", world, critical=True, wait_for=[run_dir / "sampler.toml"], env=ros_env),
        *ros_specs[1:],
        ProcSpec("sampler", sampler, restart_after_s=1.0),
        ProcSpec("vision", vision),
        ProcSpec("supervisor", supervisor, ends_run=True),
    ]


def ros_arm_specs(
    args: argparse.Namespace, run_dir: Path, lcm: list[str], world: list[str]
) -> tuple[list[str], list]:
    """A ROS master of this run's own (a free port: parallel runs do not meet), the world with
    the joint-space robot, and the arm bridge between ROS and LCM."""
    from ards.bridge.ros1 import RosUnavailable, local_master
    from ards.rig.launcher import ProcSpec, ards_argv

    try:
        rosmaster, env = local_master(run_dir / "ros")
    except RosUnavailable as exc:
        raise CliError(f"--arm ros: {exc}") from None
    prefix = "/arm1"
    world = [*world, "--arm", "ros", "--ros-prefix", prefix]
    bridge = ards_argv("arm-bridge", *lcm, "--prefix", prefix)
    bridge += ["--realtime-priority", str(args.realtime_priority + 5)]
    if args.arm_config:
        bridge += ["--config", args.arm_config]
    return world, [
        ProcSpec("rosmaster", rosmaster, critical=True, start_delay_s=1.0, env=env),
        ProcSpec("arm-bridge", bridge, critical=True, env=env),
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


def preview_args(run_dir: Path) -> list[str]:
    """The vision process writes the operator page's stereo preview (images never go on LCM)."""
    return [
        "--preview",
        str(run_dir / "preview.jpg"),
        "--preview-history",
        str(run_dir / "previews"),
    ]


def operator_specs(
    args: argparse.Namespace,
    url: str,
    suffix: str,
    run_dir: Path,
    port: int,
    bind: str,
    key_file: str | None,
) -> list:
    """The operator page's server (docs/operator_view.md), unless --no-operator."""
    from ards.cli.operator import TOKEN_ENV
    from ards.operator.server import new_token
    from ards.rig.launcher import ProcSpec, ards_argv

    if args.no_operator:
        return []
    port = args.operator_port if args.operator_port is not None else port
    argv = ards_argv("operator", "--lcm-url", url, "--channel-suffix", suffix)
    argv += auth_argv(key_file, args.insecure)  # its buttons send signed commands
    argv += ["--bind", args.operator_bind or bind, "--port", str(port)]
    argv += [
        "--preview",
        str(run_dir / "preview.jpg"),
        "--url-file",
        str(run_dir / "operator.json"),
    ]
    if args.workflow_config:
        argv += ["--workflow-config", args.workflow_config]
    (run_dir / "operator.json").unlink(missing_ok=True)
    env = {TOKEN_ENV: new_token()}  # in the environment, not on the command line (ps shows it)
    return [
        ProcSpec(
            "operator", argv, env=env, wait_for=[run_dir / "operator.json"], restart_after_s=1.0
        )
    ]


def rig_specs(path: str, run_dir: Path, args: argparse.Namespace) -> tuple[list, str, str, str]:
    from ards.rig.config import RigConfig
    from ards.rig.launcher import ProcSpec, ards_argv

    cfg = load_toml(RigConfig, path)
    key_file = args.key_file or cfg.key_file
    lcm = ["--lcm-url", cfg.lcm_url, "--channel-suffix", cfg.channel_suffix]
    lcm += auth_argv(key_file, args.insecure)
    specs = [logger_spec(cfg.lcm_url, cfg.channel_suffix, run_dir)]
    if cfg.operator.enabled and args is not None:
        op = cfg.operator
        specs += operator_specs(
            args, cfg.lcm_url, cfg.channel_suffix, run_dir, op.port, op.bind, key_file
        )
    if cfg.arm.backend == "ros":
        arm = ards_argv("arm-bridge", *lcm, "--prefix", cfg.arm.prefix)
        arm += ["--spindle-topic", cfg.arm.spindle_topic]
        if cfg.arm.robot:
            arm += ["--robot", cfg.arm.robot]
        if cfg.arm.config:
            arm += ["--config", cfg.arm.config]
        specs.append(ProcSpec("arm-bridge", arm, critical=True))
    elif cfg.arm_bridge.command:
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
        *preview_args(run_dir),
    )
    if cfg.vision.detector_config:
        vision += ["--detector-config", cfg.vision.detector_config]
    if args.record_frames:
        vision += ["--record", str(run_dir / "frames")]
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
    return specs, cfg.lcm_url, cfg.channel_suffix, key_file


def run(args: argparse.Namespace) -> int:
    from ards.rig.health import HealthMonitor
    from ards.rig.launcher import Launcher

    if args.sim == bool(args.config):
        raise CliError("give exactly one of --sim (emulated devices) or --config RIG.toml")
    if args.sim and args.world_config:  # refused here in one line, not in the world's log
        from sim_devices.params import WorldConfig
        from sim_devices.rendering.coverage import check_renderable

        check_renderable(load_toml(WorldConfig, args.world_config))
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = Path(args.out or f"out/up-{stamp}").resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    ephemeral_key: Path | None = None
    if args.sim:
        suffix, url = args.channel_suffix, args.lcm_url
        key_file = args.key_file
        if not key_file and not args.insecure:
            # The simulated rig's own key, for this run only: it moves no other rig's arm.
            ephemeral_key = write_key_file(run_dir / "rig.key", force=True)
            key_file = str(ephemeral_key)
        specs = sim_specs(args, run_dir, suffix, key_file)
    else:
        specs, url, suffix, key_file = rig_specs(args.config, run_dir, args)
    auth = authenticator_for(key_file, args.insecure)
    bus = Bus(url, suffix, clock=time.monotonic, auth=auth)
    health = HealthMonitor(bus, time.monotonic)
    for spec in specs:
        if spec.name == "supervisor":
            spec.gate = health.streams_steady
    launcher = Launcher(specs, run_dir)
    next_line = [time.monotonic() + 1.0]
    page = PageUrl(run_dir / "operator.json")

    def tick() -> None:
        bus.handle(0.05)
        bus.drain()
        page.print_if_new()
        if time.monotonic() >= next_line[0]:
            next_line[0] += 1.0
            if not args.quiet:
                log.info("%s | %s", health.line(), launcher.status())

    log.info("run directory %s", run_dir)
    t0 = time.monotonic()
    try:
        reason = launcher.run(tick)
    finally:
        if ephemeral_key is not None:
            ephemeral_key.unlink(missing_ok=True)
    wall = time.monotonic() - t0
    log.info("stopped: %s", reason)
    result: dict[str, Any] = {
        "run_dir": str(run_dir),
        "end_reason": reason,
        "wall_time_s": round(wall, 1),
    }
    result["auth"] = bus.auth_summary()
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
            key=bus.auth.key,  # this rig's messages only, whoever else shares the group
        )
        result["report"] = str(run_dir / "report" / "report.md")
        result["outcome"] = summary.outcome
    emit(args, result)
    log.info("report: %s", result.get("report", "none (no log)"))
    outcome = result.get("supervisor", {}).get("outcome")
    return 0 if outcome in ("done", "stopped_for_manual_check") else 1


class PageUrl:
    """Prints the operator page's URL (with its token) when the server has written it."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.shown = ""

    def print_if_new(self) -> None:
        try:
            url = json.loads(self.path.read_text())["url"]
        except (FileNotFoundError, ValueError, KeyError):
            return
        if url != self.shown:
            self.shown = url
            log.info("operator page: %s", url)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "up",
        parents=[JSON_PARENT],
        help="start the whole rig (simulated or real) as separate processes",
    )
    p.add_argument("--sim", action="store_true", help="emulated devices (the simulated rig)")
    p.add_argument("--config", help="rig TOML for a real rig (see deploy/RIG.md)")
    p.add_argument("--scenario", default="detachable", help="simulated egg scenario (with --sim)")
    p.add_argument("--seed", type=int, default=0, help="simulated egg seed (with --sim)")
    p.add_argument(
        "--fault", action="append", help="inject a simulated fault (ards sim arm --help)"
    )
    p.add_argument("--workflow-config", help="workflow TOML for the supervisor")
    p.add_argument(
        "--arm",
        choices=("task", "ros"),
        default="task",
        help="(--sim) task: the task-space sim arm on LCM; ros: roscore, a joint-space "
        "simulated robot behind SmartArmStack's ROS topics and `ards arm-bridge`",
    )
    p.add_argument("--arm-config", help="(--arm ros) `ards arm-bridge --config` TOML")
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
        help="save stereo frames (run dir's frames/) for `ards replay --frames`",
    )
    p.add_argument("--operator-bind", help="operator page's address (default 127.0.0.1 / rig.toml)")
    p.add_argument(
        "--operator-port", type=int, help="operator page's port (default: --sim 0 = free; rig.toml)"
    )
    p.add_argument("--no-operator", action="store_true", help="do not serve the operator page")
    p.add_argument("--quiet", action="store_true", help="no health line")
    p.add_argument(
        "--realtime-priority",
        type=int,
        default=20,
        help="SCHED_FIFO priority of the simulated world (sampler +10, supervisor +5; "
        "0 = normal scheduling for all)",
    )
    add_lcm_arguments(p)  # --sim without --key-file: a key made for the run, deleted at its end
    p.set_defaults(func=run)
