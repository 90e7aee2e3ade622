"""``ards sim``: the simulated world as its own process, and a look at its scenarios.

* ``ards sim arm``: a simulated egg under the sim arm, in real time: ARM_COMMAND in, ARM_STATE
  out at 100 Hz over LCM (the device boundary a real-robot bridge would have). With ``--can``
  the load cell under the egg also speaks CAN on a python-can bus (``udp_multicast`` on a
  239.255.x.y group), so an ``ards sampler --source can`` process reads the world's force.
* ``ards sim scenarios``: the scenario names and what each one is.
* ``ards sim score``: the ground truth of a scenario as built (trial-report fields; sim only).
* ``ards sim calibrate``: write the simulated MSCS calibration (YAML) and overview camera model.

This is a simulator front end: it plugs in at the device boundary like the emulated sampler
source. Nothing in the workflow imports it.
"""

from __future__ import annotations

import argparse
import logging
import signal
import time
from pathlib import Path
from typing import Any

from ards.cli import CliError
from ards.cli.output import JSON_PARENT, emit
from ards.config import load_toml
from ards.lcm_bus import Bus, add_lcm_arguments
from ards.realtime import set_realtime

log = logging.getLogger(__name__)


def _world(args: argparse.Namespace, start_time: float = 0.0) -> Any:
    from sim_devices.params import WorldConfig
    from sim_devices.scenarios.catalog import SCENARIOS
    from sim_devices.scenarios.faults import parse_fault
    from sim_devices.world import World

    if args.scenario not in SCENARIOS:
        raise CliError(f"unknown scenario {args.scenario!r}; known: {', '.join(SCENARIOS)}")
    from sim_devices.rendering.coverage import check_renderable

    config = load_toml(WorldConfig, args.config) if args.config else WorldConfig()
    check_renderable(config)  # a world its cameras cannot draw is refused before it starts
    world = World(args.scenario, args.seed, config=config, start_time=start_time)
    for text in getattr(args, "fault", None) or []:
        try:
            spec = parse_fault(text)
        except ValueError as exc:
            raise CliError(f"--fault {text!r}: {exc}") from None
        if spec.start_s is not None:  # times on the command line count from the start
            spec = type(spec)(spec.name, start_time + spec.start_s, spec.duration_s, spec.magnitude)
        world.inject(spec)
    return world


def run_arm(args: argparse.Namespace) -> int:
    start = time.monotonic()
    world = _world(args, start_time=start)
    # Before LCM starts its receive thread, so that thread is real-time too (the camera process
    # started below lowers itself back to normal scheduling).
    set_realtime(args.realtime_priority, "ards sim arm")
    bus = Bus.from_args(args, clock=world.clock)
    if args.arm == "ros":
        world.arm = _joint_space_arm(args, world)
    world.attach_bus(bus, arrival_clock=time.monotonic)  # the arm's guard: real arrivals
    node = None
    if args.can:
        from ards.sampler.can_bus import open_can_bus

        iface, _, channel = args.can.partition(":")
        if not channel:
            raise CliError(
                f"--can {args.can!r}: expected INTERFACE:CHANNEL, e.g. udp_multicast:239.255.1.2"
            )
        # IP_MULTICAST_ALL off: hear only our own group, not other runs on the same port.
        node = world.can_node(open_can_bus(iface, channel), clock=time.monotonic)
    from sim_devices.rig.extras import SimRigExtras

    extras = SimRigExtras(
        world,
        stereo_shm=args.stereo_shm,
        overview_shm=args.overview_shm,
        files_dir=args.files_out,
        score_out=args.score_out,
    )
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__("now", True))
    end = None if args.duration is None else start + args.duration
    next_report = start + 5.0
    log.info(
        "scenario %s seed %s on %s%s",
        args.scenario,
        args.seed,
        args.lcm_url,
        f" suffix {args.channel_suffix}" if args.channel_suffix else "",
    )
    try:
        while not stop["now"]:
            now = time.monotonic()
            if end is not None and now >= end:
                break
            # What came while this process slept first: after a stall the physics catches up
            # in steps, and the arm's guard must not take unread FORCE for a silence.
            bus.drain()
            world.run_until(now)
            if node is not None:
                node.step()
            extras.pump()
            bus.handle(0.002)
            bus.drain()
            if now >= next_report:
                next_report += 5.0
                tip = world.arm.tip()
                log.info(
                    "t=%6.1fs tip=(%.3f, %.3f, %.3f) F=%.3f N states=%s | %s",
                    now - start,
                    *tip[:3],
                    world.contact_force_n(),
                    world.arm.published,
                    bus.auth_note(),
                )
    except KeyboardInterrupt:
        pass
    finally:
        extras.close()
    return 0


def _joint_space_arm(args: argparse.Namespace, world: Any) -> Any:
    """The joint-space robot behind SmartArmStack's ROS interface (for ``ards arm-bridge``)."""
    from ards.bridge.kinematics import Kinematics
    from ards.bridge.model import default_model_path, load_model
    from ards.bridge.ros1 import Ros1Driver, RosUnavailable
    from sim_devices.devices.joint_arm import JointServoArm

    kin = Kinematics(load_model(args.robot or default_model_path()))
    try:
        driver = Ros1Driver(args.ros_prefix, args.spindle_topic, kin.model.names)
    except RosUnavailable as exc:
        raise CliError(str(exc)) from None
    start = world.config.arm.start_mm
    return JointServoArm(kin, driver, world.clock, start, seed=args.seed)


def run_scenarios(args: argparse.Namespace) -> int:
    from sim_devices.scenarios.catalog import SCENARIOS, build_scenario

    rows = []
    for name in SCENARIOS:
        sc = build_scenario(name, args.seed)
        rows.append({"name": name, "description": sc.description})
    emit(args, rows, "\n".join(f"{r['name']:24s} {r['description']}" for r in rows))
    return 0


def run_score(args: argparse.Namespace) -> int:
    from sim_devices.scoring.scorer import score

    s = score(_world(args))
    emit(
        args,
        s.to_dict(),
        f"{s.scenario} seed {s.seed}: completion {s.average_completion:.1%}, "
        f"{len(s.bridges)} bridge(s), detachable={s.detachable}, removable={s.removable}, "
        f"membrane damaged={s.membrane_damaged}, successful={s.successful}, case {s.case}",
    )
    return 0


def run_calibrate(args: argparse.Namespace) -> int:
    from sim_devices.rendering.mscs_rig import write_simulated_calibration
    from sim_devices.rendering.overview_renderer import OverviewRenderer

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stereo = write_simulated_calibration(out / "mscs.yaml")
    overview = OverviewRenderer.random_egg(args.seed).calib.save(out / "overview.json")
    paths = {"stereo": str(stereo), "overview": str(overview)}
    emit(args, paths, f"wrote {stereo} and {overview}")
    return 0


def _world_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="fresh", help="scenario name (ards sim scenarios)")
    p.add_argument("--seed", type=int, default=0, help="egg seed")
    p.add_argument("--config", help="TOML overriding sim_devices.params.WorldConfig")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="the simulated world: sim arm process, scenarios, scores")
    ssub = p.add_subparsers(dest="sim_command", metavar="SIM_COMMAND", required=True)

    a = ssub.add_parser("arm", help="run the sim arm on a simulated egg over LCM, in real time")
    _world_args(a)
    add_lcm_arguments(a)
    a.add_argument("--duration", type=float, help="stop after this many seconds")
    a.add_argument(
        "--fault",
        action="append",
        metavar="NAME@START[+DURATION][:MAGNITUDE]",
        help="inject a fault (sensor_dropout, stuck_sensor, force_spike, camera_freeze, "
        "arm_fault); may repeat",
    )
    a.add_argument("--can", metavar="INTERFACE:CHANNEL", help="also run the CAN sensor node")
    a.add_argument(
        "--arm",
        choices=("task", "ros"),
        default="task",
        help="task: the task-space arm on LCM; ros: a joint-space robot behind SmartArmStack's "
        "ROS 1 topics (drive it with `ards arm-bridge`)",
    )
    a.add_argument("--robot", help="robot model TOML for --arm ros (default: the CVR038 chain)")
    a.add_argument("--ros-prefix", default="/arm1", help="driver topic prefix for --arm ros")
    a.add_argument("--spindle-topic", default="/ards/spindle", help="spindle topic (--arm ros)")
    a.add_argument("--stereo-shm", metavar="NAME", help="render the MSCS pair into shared memory")
    a.add_argument("--overview-shm", metavar="NAME", help="render the overview into shared memory")
    a.add_argument(
        "--files-out",
        metavar="DIR",
        help="write the calibration files (mscs.yaml, overview.json, sampler.toml)",
    )
    a.add_argument("--score-out", metavar="FILE", help="write the ground-truth score at exit")
    a.add_argument(
        "--realtime-priority",
        type=int,
        default=0,
        help="SCHED_FIFO priority of the physics/arm/CAN loop (0 = normal)",
    )
    a.set_defaults(func=run_arm)

    s = ssub.add_parser("scenarios", parents=[JSON_PARENT], help="list the scenarios")
    s.add_argument("--seed", type=int, default=0)
    s.set_defaults(func=run_scenarios)

    sc = ssub.add_parser(
        "score", parents=[JSON_PARENT], help="ground truth of a scenario as built (sim only)"
    )
    _world_args(sc)
    sc.set_defaults(func=run_score)

    c = ssub.add_parser(
        "calibrate", parents=[JSON_PARENT], help="write the simulated cameras' calibration files"
    )
    c.add_argument("--out", required=True, help="directory for mscs.yaml and overview.json")
    c.add_argument("--seed", type=int, default=0, help="egg seed (the overview camera's pose)")
    c.set_defaults(func=run_calibrate)
