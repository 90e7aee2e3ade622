"""``ards lcm-check``: publish every registered channel's type to ourselves and read it back."""

from __future__ import annotations

import argparse
import functools
import time
import uuid

from ards import channels
from ards.auth import Authenticator
from ards.cli.output import JSON_PARENT, emit
from ards.lcm_bus import Bus, add_lcm_arguments


def self_round_trip(url: str, timeout_s: float = 2.0) -> float:
    """Publish one message to a private channel suffix and wait for it; returns ms."""
    bus = Bus(url, suffix=f"_chk{uuid.uuid4().hex[:8]}", auth=Authenticator.ephemeral())
    got: list[float] = []
    cls = channels.channel(channels.SUPERVISOR_COMMAND).msg_class
    bus.subscribe(channels.SUPERVISOR_COMMAND, lambda _m: got.append(time.perf_counter()))
    msg = cls()
    t0 = time.perf_counter()
    bus.publish(channels.SUPERVISOR_COMMAND, msg)
    deadline = t0 + timeout_s
    while not got and time.perf_counter() < deadline:
        bus.handle(0.05)
    if not got:
        raise TimeoutError(f"no message came back over {url} within {timeout_s} s")
    return (got[0] - t0) * 1e3


def _count(received: dict[str, int], name: str, _msg: object) -> None:
    received[name] = received.get(name, 0) + 1


def run(args: argparse.Namespace) -> int:
    # It hears only itself: an ephemeral key unless one is given (--key-file checks that one).
    args.channel_suffix = args.channel_suffix or f"_chk{uuid.uuid4().hex[:8]}"
    bus = Bus.from_args(args, ephemeral_ok=True)
    received: dict[str, int] = {}
    for name in channels.registry():
        bus.subscribe(name, functools.partial(_count, received, name))
    for name, ch in channels.registry().items():
        bus.publish(name, ch.msg_class())
    deadline = time.monotonic() + 2.0
    while len(received) < len(channels.registry()) and time.monotonic() < deadline:
        bus.handle(0.05)
    missing = sorted(set(channels.registry()) - set(received))
    result = {
        "url": args.lcm_url,
        "channels": len(channels.registry()),
        "received": len(received),
        "missing": missing,
    }
    emit(
        args,
        result,
        f"LCM at {args.lcm_url}: {len(received)}/{len(channels.registry())} channel types "
        f"round-tripped" + (f"; missing {', '.join(missing)}" if missing else ""),
    )
    return 0 if not missing else 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "lcm-check", parents=[JSON_PARENT], help="round-trip every registered message type over LCM"
    )
    add_lcm_arguments(p)
    p.set_defaults(func=run)
