"""``ards arm-bridge``: ARM_COMMAND / ARM_STATE (the bridge contract, deploy/rig/README.md) to a
robot driver. The first backend is SmartArmStack's driver interface over ROS 1; the kinematics
and the controller (ards.bridge) do not depend on it. See docs/arm_bridge.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import signal
import time
from typing import Any

from ards.cli import CliError
from ards.config import ConfigError, from_mapping, load_toml, read_toml
from ards.lcm_bus import Bus, add_lcm_arguments
from ards.realtime import set_realtime

log = logging.getLogger(__name__)


def load_bridge_config(path: str | None, model: Any) -> Any:
    """The [guard] table (ArmGuardConfig) and [control] overrides of the model's control
    bounds, from one TOML (e.g. the watchdogs a slow host can hold). Returns the guard config."""
    from ards.bridge.guard import ArmGuardConfig

    if not path:
        return ArmGuardConfig()
    guard = load_toml(ArmGuardConfig, path, section="guard")
    data = read_toml(path).get("control", {})
    base = dataclasses.asdict(model.control) | data
    try:
        model.control = from_mapping(type(model.control), base, "control")
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return guard


def run(args: argparse.Namespace) -> int:
    from ards.bridge.kinematics import Kinematics
    from ards.bridge.model import default_model_path, load_model
    from ards.bridge.process import ArmBridge, BridgeStartError

    model = load_model(args.robot or default_model_path())
    guard = load_bridge_config(args.config, model)
    kin = Kinematics(model)
    if args.backend != "ros1":
        raise CliError(f"--backend {args.backend!r}: known backends: ros1")
    from ards.bridge.ros1 import Ros1Bridge, RosUnavailable

    try:
        transport = Ros1Bridge(args.prefix, args.spindle_topic)
    except RosUnavailable as exc:
        raise CliError(str(exc)) from None
    set_realtime(args.realtime_priority, "ards arm-bridge")
    bus = Bus.from_args(args, clock=time.monotonic)
    bridge = ArmBridge(kin, transport, bus, guard=guard)
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__("now", True))
    signal.signal(signal.SIGINT, lambda *_: stop.__setitem__("now", True))
    log.info(
        "%s (%d joints) on %s over ROS 1; LCM %s%s",
        model.name,
        model.dof,
        args.prefix,
        args.lcm_url,
        f" suffix {args.channel_suffix}" if args.channel_suffix else "",
    )
    try:
        bridge.start(args.start_timeout)
    except BridgeStartError as exc:
        transport.close()
        raise CliError(str(exc)) from None
    next_report = time.monotonic() + 5.0

    def should_stop() -> bool:
        nonlocal next_report
        if time.monotonic() >= next_report:
            next_report += 5.0
            s = bridge.ctrl.state()  # type: ignore[union-attr]
            tip = ", ".join(f"{v:.3f}" for v in s["tip_mm"])
            log.info(
                "tip=(%s) mode=%s fault=%s %s targets=%s",
                tip,
                s["mode"],
                s["fault"],
                s["fault_message"],
                bridge.targets_sent,
            )
        return stop["now"]

    try:
        bridge.run(should_stop)
    finally:
        transport.close()
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "arm-bridge", help="the arm bridge: ARM_COMMAND/ARM_STATE to a robot driver over ROS"
    )
    p.add_argument("--robot", help="robot model TOML (default deploy/rig/robot_cvr038.toml)")
    p.add_argument("--backend", default="ros1", help="driver backend (ros1: SmartArmStack)")
    p.add_argument("--prefix", default="/arm1", help="the SmartArmStack driver's topic prefix")
    p.add_argument(
        "--spindle-topic", default="/ards/spindle", help="std_msgs/Bool topic of the spindle"
    )
    p.add_argument(
        "--config",
        help="TOML: [guard] (the arm-side guard's bounds) and [control] (overrides the model's)",
    )
    p.add_argument(
        "--start-timeout", type=float, default=30.0, help="seconds to wait for the driver"
    )
    p.add_argument(
        "--realtime-priority", type=int, default=0, help="SCHED_FIFO priority (0 = normal)"
    )
    add_lcm_arguments(p)
    p.set_defaults(func=run)
