"""Open a python-can bus for the sampler and the emulated node.

For ``udp_multicast`` (the emulated CAN bus across processes) the group must isolate: Linux
delivers to a socket bound to ``INADDR_ANY:port`` every multicast group that *any* socket on the
machine joined on that port (IP_MULTICAST_ALL defaults to 1), so two emulated buses on different
239.255.x.y groups would hear each other. The socket is therefore limited to its own group.
"""

from __future__ import annotations

import socket
from typing import Any

import can

IP_MULTICAST_ALL = getattr(socket, "IP_MULTICAST_ALL", 49)  # Linux <linux/in.h>


def open_can_bus(interface: str, channel: str, **kwargs: Any) -> can.BusABC:
    bus = can.Bus(interface=interface, channel=channel, **kwargs)
    if interface == "udp_multicast":
        sock = getattr(getattr(bus, "_multicast", None), "_socket", None)
        if sock is not None and sock.family == socket.AF_INET:
            sock.setsockopt(socket.IPPROTO_IP, IP_MULTICAST_ALL, 0)
    return bus
