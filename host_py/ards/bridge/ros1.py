"""SmartArmStack's robot-driver interface over ROS 1 (rospy), both sides of it.

Topics, under the driver's prefix (SmartArmStack's names):
* ``<prefix>/get/joint_states`` (sensor_msgs/JointState): the measured joints, at the driver's rate;
* ``<prefix>/get/joint_positions_min`` / ``_max`` (std_msgs/Float64MultiArray): the limits;
* ``<prefix>/set/target_joint_positions`` (std_msgs/Float64MultiArray): the joint targets;
* the spindle, which SmartArmStack does not drive: ``spindle_topic`` (std_msgs/Bool), ARDS's own.

rospy comes from Debian's packages (python3-rospy, built for /usr/bin/python3, 3.11 like the
venv's interpreter). ``import_rospy`` adds Debian's dist-packages to ``sys.path`` only in the
process that uses this backend, and at the end of it, so the venv's own packages still win and
no other ARDS process sees ROS at all (see docs/arm_bridge.md).
"""

from __future__ import annotations

import os
import shutil
import socket
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from ards.bridge.transport import JointSample, _Mailbox

DEBIAN_DIST_PACKAGES = "/usr/lib/python3/dist-packages"


class RosUnavailable(RuntimeError):
    pass


def import_rospy() -> Any:
    try:
        import rospy
    except ImportError:
        path = os.environ.get("ARDS_ROS_PYTHONPATH", DEBIAN_DIST_PACKAGES)
        if path not in sys.path:
            sys.path.append(path)
        try:
            import rospy
        except ImportError as exc:
            raise RosUnavailable(
                f"the ROS 1 backend needs rospy ({exc}); install it with "
                "`ARDS_SETUP_EXTRAS=ros bash scripts/setup.sh` (Debian's python3-rospy)"
            ) from None
    return rospy


def init_node(name: str) -> Any:
    rospy = import_rospy()
    # disable_signals: the ARDS process keeps its own SIGTERM/SIGINT handling.
    rospy.init_node(name, anonymous=True, disable_signals=True)
    return rospy


def local_master(log_dir: Path) -> tuple[list[str], dict[str, str]]:
    """The command line of a ROS master of one run's own (a free port on loopback, so parallel
    runs never meet) and the environment its nodes need to find it."""
    master = shutil.which("rosmaster")
    if master is None:
        raise RosUnavailable(
            "no rosmaster: install ROS 1 with `ARDS_SETUP_EXTRAS=ros bash scripts/setup.sh`"
        )
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {
        "ROS_MASTER_URI": f"http://127.0.0.1:{port}",
        "ROS_HOSTNAME": "127.0.0.1",
        "ROS_LOG_DIR": str(log_dir),
    }
    return [master, "--core", "-p", str(port)], env


def topics(prefix: str) -> dict[str, str]:
    p = prefix.rstrip("/")
    return {
        "state": f"{p}/get/joint_states",
        "min": f"{p}/get/joint_positions_min",
        "max": f"{p}/get/joint_positions_max",
        "target": f"{p}/set/target_joint_positions",
    }


class Ros1Bridge:
    """The bridge's side: ``JointTransport`` over ROS 1."""

    def __init__(self, prefix: str, spindle_topic: str, node: str = "ards_arm_bridge") -> None:
        rospy = init_node(node)
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool, Float64MultiArray

        self._rospy, self._f64, self._bool = rospy, Float64MultiArray, Bool
        t = topics(prefix)
        self._state, self._lo, self._hi = _Mailbox(), _Mailbox(), _Mailbox()
        self._subs = [
            rospy.Subscriber(t["state"], JointState, self._on_state, tcp_nodelay=True),
            rospy.Subscriber(t["min"], Float64MultiArray, lambda m: self._lo.put(m.data)),
            rospy.Subscriber(t["max"], Float64MultiArray, lambda m: self._hi.put(m.data)),
        ]
        self._target = rospy.Publisher(
            t["target"], Float64MultiArray, queue_size=1, tcp_nodelay=True
        )
        self._spindle = rospy.Publisher(spindle_topic, Bool, queue_size=1, latch=True)

    def _on_state(self, msg: Any) -> None:
        vel = np.array(msg.velocity, dtype=float) if len(msg.velocity) else None
        self._state.put(JointSample(time.monotonic(), np.array(msg.position, dtype=float), vel))

    def poll(self) -> JointSample | None:
        return self._state.take()  # type: ignore[return-value]

    def limits(self) -> tuple[np.ndarray, np.ndarray] | None:
        lo, hi = self._lo.peek(), self._hi.peek()
        if lo is None or hi is None:
            return None
        return np.array(lo, dtype=float), np.array(hi, dtype=float)

    def send_target(self, q: np.ndarray) -> None:
        self._target.publish(self._f64(data=[float(v) for v in q]))

    def send_spindle(self, on: bool) -> None:
        self._spindle.publish(self._bool(data=bool(on)))

    def close(self) -> None:
        for s in self._subs:
            s.unregister()
        self._target.unregister()
        self._spindle.unregister()
        self._rospy.signal_shutdown("ards arm-bridge stopped")


class Ros1Driver:
    """The driver's side (the simulated robot): ``DriverTransport`` over ROS 1."""

    def __init__(
        self, prefix: str, spindle_topic: str, names: list[str], node: str = "ards_sim_robot"
    ) -> None:
        rospy = init_node(node)
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool, Float64MultiArray

        self._rospy, self._js, self._f64 = rospy, JointState, Float64MultiArray
        self._names = list(names)
        t = topics(prefix)
        self._target, self._spindle = _Mailbox(), _Mailbox()
        self._pub_state = rospy.Publisher(t["state"], JointState, queue_size=1, tcp_nodelay=True)
        self._pub_lo = rospy.Publisher(t["min"], Float64MultiArray, queue_size=1, latch=True)
        self._pub_hi = rospy.Publisher(t["max"], Float64MultiArray, queue_size=1, latch=True)
        self._subs = [
            rospy.Subscriber(
                t["target"], Float64MultiArray, lambda m: self._target.put(m.data), tcp_nodelay=True
            ),
            rospy.Subscriber(spindle_topic, Bool, lambda m: self._spindle.put(m.data)),
        ]

    def publish_state(self, q: np.ndarray, qd: np.ndarray) -> None:
        msg = self._js()
        msg.header.stamp = self._rospy.Time.now()
        msg.name = self._names
        msg.position = [float(v) for v in q]
        msg.velocity = [float(v) for v in qd]
        self._pub_state.publish(msg)

    def publish_limits(self, lower: np.ndarray, upper: np.ndarray) -> None:
        self._pub_lo.publish(self._f64(data=[float(v) for v in lower]))
        self._pub_hi.publish(self._f64(data=[float(v) for v in upper]))

    def poll_target(self) -> np.ndarray | None:
        data = self._target.take()
        return None if data is None else np.array(data, dtype=float)

    def poll_spindle(self) -> bool | None:
        v = self._spindle.take()
        return None if v is None else bool(v)

    def close(self) -> None:
        for s in self._subs:
            s.unregister()
        self._rospy.signal_shutdown("simulated robot stopped")
