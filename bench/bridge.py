"""The arm bridge's figures: its latency from ARM_COMMAND to joint target, and how far the drill
tip strays from the path during a drilling pass.

* Latency (real time, ``--seconds``): ``ArmBridge`` with the CVR038 model in this process, the
  joint-space simulated robot in a thread of its own publishing joint states at the driver's
  100 Hz, ARM_COMMAND at 100 Hz over LCM udpm (a unique channel suffix) from a third thread.
  Figures: LCM transit (publish -> the bridge's handler), the bridge's own latency (its handler ->
  the first joint target computed after it: at most one driver period by design), and the sum.
  With ``--ros`` the driver is the simulated robot in a process of its own behind SmartArmStack's
  ROS 1 topics (a ROS master of the bench's own) and the figures add the joint target's ROS
  transit (the bridge's publish -> a subscriber in this process); without it, the in-memory
  transport and the robot in a thread.
* Tracking (lockstep, simulated time): the supervisor's drilling pass as it sends it (MOVE_TO the
  next waypoint of a 4 mm circle once within the lookahead, at the workflow's feed, spindle on),
  through the bridge and the joint servos (8 ms + U(0, 4) ms latency). Figures: the measured
  tip's distance from the path (the waypoints' polyline) and from the contract's reference (what
  the bridge and the servos add to the task-space arm's motion law), the tool axis's tilt; the
  same pass on today's task-space sim arm for comparison.

    .venv/bin/python bench/bridge.py            # a table
    .venv/bin/python bench/bridge.py --json
    .venv/bin/python bench/bridge.py --ros --json   # through ROS 1 (ARDS_SETUP_EXTRAS=ros)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ards import channels
from ards.auth import Authenticator
from ards.bridge.kinematics import Kinematics
from ards.bridge.model import default_model_path, load_model
from ards.bridge.process import ArmBridge
from ards.bridge.transport import loopback_pair
from ards.lcm_bus import Bus
from ards.workflow.config import WorkflowConfig

from sim_devices.devices.arm import SimArm, make_command
from sim_devices.devices.bridge_rig import BridgeRig
from sim_devices.devices.joint_arm import JointServoArm

URL = "udpm://239.255.76.67:7667?ttl=0"
MOVE_TO, VELOCITY = 1, 2


def pct(values: list[float] | np.ndarray, scale: float = 1.0) -> dict[str, float]:
    a = np.asarray(values, dtype=float) * scale
    if a.size == 0:
        return {"n": 0}
    p50, p99 = np.percentile(a, [50, 99])
    return {"n": int(a.size), "p50": float(p50), "p99": float(p99), "max": float(a.max())}


def _ros_driver(prefix: str, out: Path) -> tuple[list[subprocess.Popen], dict[str, str]]:
    """A ROS master of our own and the simulated robot behind SmartArmStack's topics."""
    from ards.bridge.ros1 import local_master

    master, env = local_master(out)
    os.environ.update(env)
    logs = (out / "rosmaster.log").open("wb"), (out / "robot.log").open("wb")
    procs = [subprocess.Popen(master, stdout=logs[0], stderr=logs[0])]
    time.sleep(1.0)
    world = [sys.executable, "-m", "ards", "sim", "arm", "--arm", "ros", "--ros-prefix", prefix]
    world += ["--lcm-url", URL, "--channel-suffix", f"_benchworld{uuid.uuid4().hex[:6]}"]
    world += ["--insecure"]  # bench work: the latency of the bridge alone
    procs.append(subprocess.Popen(world, stdout=logs[1], stderr=logs[1]))
    return procs, env


def latency(seconds: float, ros: bool = False) -> dict[str, Any]:
    model = load_model(default_model_path())
    suffix = f"_benchbridge{uuid.uuid4().hex[:6]}"
    bus = Bus(URL, suffix, clock=time.monotonic, auth=Authenticator.insecure())
    stop = threading.Event()
    period = 1.0 / model.control.rate_hz
    threads: list[threading.Thread] = []
    procs: list[subprocess.Popen] = []
    ros_transit: list[float] = []
    if ros:
        from ards.bridge.ros1 import Ros1Bridge, import_rospy, topics

        out = Path(tempfile.mkdtemp(prefix="bench_bridge_ros_"))
        procs, _ = _ros_driver("/arm1", out)
        transport: Any = Ros1Bridge("/arm1", "/ards/spindle")
        sent: dict[tuple[float, ...], float] = {}
        send = transport.send_target

        def send_timed(q: np.ndarray) -> None:
            sent[tuple(float(v) for v in q)] = time.monotonic()
            send(q)

        transport.send_target = send_timed
        from std_msgs.msg import Float64MultiArray

        def arrived(m: Any) -> None:
            t = sent.pop(tuple(m.data), None)
            if t is not None:
                ros_transit.append(time.monotonic() - t)

        rospy = import_rospy()
        rospy.Subscriber(topics("/arm1")["target"], Float64MultiArray, arrived, tcp_nodelay=True)
    else:
        transport, driver_side = loopback_pair(time.monotonic)
        robot = JointServoArm(Kinematics(model), driver_side, time.monotonic, (0.0, 0.0, 5.0))

        def drive() -> None:
            nxt = time.monotonic()
            while not stop.is_set():
                nxt += period
                robot.advance(period)
                time.sleep(max(0.0, nxt - time.monotonic()))

        threads.append(threading.Thread(target=drive, daemon=True))
        threads[0].start()
    bridge = ArmBridge(Kinematics(model), transport, bus)
    transit: list[float] = []
    handle = bridge.on_command

    def timed(msg: Any) -> None:
        transit.append(time.monotonic() - msg.utime * 1e-6)
        handle(msg)

    bridge.on_command = timed  # type: ignore[method-assign]

    def commander() -> None:
        out = Bus(URL, suffix, clock=time.monotonic, auth=Authenticator.insecure())
        force = channels.message_class("force_sample_t")()
        seq, nxt, t0 = 0, time.monotonic(), time.monotonic()
        while not stop.is_set():
            seq += 1
            vx = 1.0 if int((time.monotonic() - t0) / 2) % 2 == 0 else -1.0  # to and fro
            cmd = make_command(VELOCITY, seq=seq, velocity=(vx, 0.0, 0.0), max_speed=2.0)
            cmd.utime = int(time.monotonic() * 1e6)
            out.publish(channels.ARM_COMMAND, cmd)
            out.publish(channels.FORCE, force)
            nxt += 0.01
            time.sleep(max(0.0, nxt - time.monotonic()))

    try:
        bridge.start(60.0)
    except Exception:
        for p in procs:
            p.terminate()
        raise
    threads.append(threading.Thread(target=commander, daemon=True))
    threads[-1].start()
    end, next_line = time.monotonic() + seconds, time.monotonic() + 1.0
    while time.monotonic() < end:
        bus.handle(0.001)
        bus.drain()
        bridge.tick()
        if time.monotonic() >= next_line:
            next_line += 1.0
            left = end - time.monotonic()
            print(f"[bench] latency: {left:4.0f} s left", file=sys.stderr, flush=True)
    stop.set()
    for t in threads:
        t.join(timeout=2.0)
    for p in reversed(procs):
        p.terminate()
        p.wait(timeout=10)
    own = list(bridge.latencies_s)
    n = min(len(own), len(transit))
    total = np.asarray(own[-n:]) + np.asarray(transit[-n:])
    return {
        "seconds": seconds,
        "commands": len(transit),
        "targets": bridge.targets_sent,
        "fault": bridge.ctrl.ref.fault_message if bridge.ctrl else "",
        "lcm_transit_ms": pct(transit, 1e3),
        "bridge_ms": pct(own, 1e3),
        "command_to_target_ms": pct(total, 1e3),
        **({"ros_target_transit_ms": pct(ros_transit, 1e3)} if ros else {}),
        "driver": "ROS 1 (rospy, TCPROS on loopback)" if ros else "in-memory",
    }


def circle(radius: float, z: float, n: int) -> np.ndarray:
    a = np.linspace(0.0, 2 * math.pi, n + 1)
    return np.stack([radius * np.cos(a), radius * np.sin(a), np.full_like(a, z)], axis=1)


def distance_to_polyline(p: np.ndarray, wps: np.ndarray) -> float:
    a, b = wps[:-1], wps[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    return float(np.linalg.norm(a + ab * t[:, None] - p, axis=1).min())


def drilling_pass(arm: str) -> dict[str, Any]:
    cfg = WorkflowConfig()
    d, m = cfg.drilling, cfg.motion
    wps = circle(4.0, -0.2, 64)
    feed = d.feed_mm_s
    model = load_model(default_model_path())
    if arm == "bridge":
        rig = BridgeRig(model, start_mm=tuple(wps[0]))
        send = rig.command
    else:
        t = [1000.0]
        sim = SimArm(clock=lambda: t[0])
        sim.pos = list(wps[0])
        seq = [0]

        def send(mode: int, **kw: Any) -> Any:
            seq[0] += 1
            sim.on_command(make_command(mode, seq=seq[0], **kw))

    def tip() -> np.ndarray:
        return rig.robot._tip.copy() if arm == "bridge" else np.array(sim.pos)

    k, path_err, ref_err, tilt = 1, [], [], []
    send(MOVE_TO, target=tuple(wps[k]), max_speed=feed, spindle=True)
    steps = 0
    while steps < 200_000:
        steps += 1
        if arm == "bridge":
            rig.step()
        else:
            t[0] += 0.01
            sim.advance(0.01)
        p = tip()
        moved = False
        while k < len(wps) - 1 and np.linalg.norm(wps[k] - p) < d.lookahead_mm:
            k += 1
            moved = True
        if moved:
            send(MOVE_TO, target=tuple(wps[k]), max_speed=feed, spindle=True)
        path_err.append(distance_to_polyline(p, wps))
        if arm == "bridge":
            ref_err.append(float(np.linalg.norm(p - np.array(rig.ctrl.ref.pos))))
            _, a = rig.robot.kin.tip_and_axis(rig.robot.q)
            tilt.append(math.degrees(math.acos(min(1.0, -a[2]))))
        if k == len(wps) - 1 and np.linalg.norm(wps[k] - p) < m.position_tol_mm:
            break
    out: dict[str, Any] = {
        "feed_mm_s": feed,
        "lookahead_mm": d.lookahead_mm,
        "pass_s": steps * 0.01,
        "from_path_um": pct(path_err, 1e3),
    }
    if arm == "bridge":
        out["from_reference_um"] = pct(ref_err, 1e3)
        out["axis_tilt_deg_max"] = float(max(tilt))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=10.0, help="latency run (default 10 s)")
    p.add_argument(
        "--ros",
        action="store_true",
        help="the latency through ROS 1: a ROS master and the simulated robot behind "
        "SmartArmStack's topics (`ards sim arm --arm ros`) instead of the in-memory driver",
    )
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = p.parse_args(argv)
    if args.seconds <= 0:
        print(f"bench/bridge.py: --seconds {args.seconds}: must be > 0", file=sys.stderr)
        return 2
    print("[bench] drilling pass through the bridge (lockstep)", file=sys.stderr, flush=True)
    result = {
        "drilling_pass": {
            "bridge": drilling_pass("bridge"),
            "task_space_arm": drilling_pass("task"),
        },
        "latency": latency(args.seconds, ros=args.ros),
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    lat = result["latency"]
    print(
        f"latency ({lat['driver']} driver; {lat['commands']} commands, {lat['targets']} targets, "
        f"{args.seconds:g} s):"
    )
    keys = ("lcm_transit_ms", "bridge_ms", "command_to_target_ms", "ros_target_transit_ms")
    for key in (k for k in keys if k in lat):
        f = lat[key]
        print(f"  {key:22s} p50 {f['p50']:7.2f}  p99 {f['p99']:7.2f}  max {f['max']:7.2f} ms")
    for arm, r in result["drilling_pass"].items():
        f = r["from_path_um"]
        line = f"  {arm:16s} from the path p50 {f['p50']:6.1f} p99 {f['p99']:6.1f}"
        line += f" max {f['max']:6.1f} um"
        if "from_reference_um" in r:
            g = r["from_reference_um"]
            line += f"; from the reference p50 {g['p50']:5.1f} p99 {g['p99']:5.1f} um"
            line += f"; axis tilt <= {r['axis_tilt_deg_max']:.1e} deg"
        print(f"drilling pass ({r['pass_s']:.0f} s at {r['feed_mm_s']} mm/s):\n{line}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
