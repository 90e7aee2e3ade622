"""The small LCM layer every ARDS process uses.

* ``--lcm-url`` and a channel suffix (so parallel test runs do not cross-talk);
* typed publish and subscribe against the channel registry;
* decode failures counted per channel and reported, never raised into the process;
* a one-line error that names the fix when LCM cannot be opened.
"""

from __future__ import annotations

import argparse
import logging
import os
import select
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import lcm

from ards import channels

DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
MULTICAST_FIX = "ip link set lo multicast on && ip route add 239.255.0.0/16 dev lo"

log = logging.getLogger(__name__)


def lcm_tool(name: str) -> str:
    """Path of one of the lcm wheel's programs (lcm-logger, lcm-logplayer, lcm-gen).

    The wheel's console scripts are Python wrappers that start the real binary as a child, so
    a signal to the wrapper would orphan it; run the binary itself."""
    from pathlib import Path

    path = Path(lcm.__file__).resolve().parent.parent / "bin" / name
    if not path.exists():
        raise FileNotFoundError(f"{name} is not in the lcm wheel at {path}")
    return str(path)


class LcmOpenError(RuntimeError):
    """LCM could not be opened at the given URL; the message says how to fix it."""


def add_lcm_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--lcm-url",
        default=os.environ.get("ARDS_LCM_URL", DEFAULT_LCM_URL),
        help=f"LCM provider URL (default {DEFAULT_LCM_URL}; ttl=1 on the robot LAN)",
    )
    parser.add_argument(
        "--channel-suffix",
        default=os.environ.get("ARDS_CHANNEL_SUFFIX", ""),
        help="appended to every channel name, so parallel runs do not cross-talk",
    )


def open_lcm(url: str) -> lcm.LCM:
    # liblcm prints its reason to fd 2 and raises a bare RuntimeError; catch the text so the user
    # sees one line with the reason and the fix.
    with tempfile.TemporaryFile() as err:
        saved = os.dup(2)
        os.dup2(err.fileno(), 2)
        try:
            return lcm.LCM(url)
        except Exception:
            os.dup2(saved, 2)
            err.seek(0)
            reason = " ".join(err.read().decode(errors="replace").split()) or "no reason given"
            hint = ""
            if url.startswith("udpm://"):
                hint = (
                    f"; is loopback multicast routed? as root: {MULTICAST_FIX} (or `ards doctor`)"
                )
            raise LcmOpenError(f"cannot open LCM at {url!r}: {reason}{hint}") from None
        finally:
            os.dup2(saved, 2)
            os.close(saved)


@dataclass
class Subscription:
    channel: str
    full_name: str
    handler: Callable[[Any], None]
    msg_class: type[Any]
    raw: Any = None


@dataclass
class BusStats:
    received: Counter[str] = field(default_factory=Counter)
    published: Counter[str] = field(default_factory=Counter)
    decode_errors: Counter[str] = field(default_factory=Counter)
    handler_errors: Counter[str] = field(default_factory=Counter)


class Bus:
    """Typed LCM publish/subscribe on the registered channels."""

    def __init__(
        self,
        url: str = DEFAULT_LCM_URL,
        suffix: str = "",
        *,
        lc: lcm.LCM | None = None,
        clock: Callable[[], float] = time.time,
        on_handler_error: Callable[[Subscription, Exception], None] | None = None,
    ) -> None:
        self.url = url
        self.suffix = suffix
        self.lc = lc if lc is not None else open_lcm(url)
        self.stats = BusStats()
        # A handler's exception is logged with its traceback, counted per channel and passed to
        # these hooks, never raised into the process's loop; each owner of handlers on this bus
        # appends its own and acts on its own subscriptions (``sub.handler``): the supervisor
        # stops the arm.
        self.handler_error_hooks: list[Callable[[Subscription, Exception], None]] = (
            [on_handler_error] if on_handler_error is not None else []
        )
        self._subs: list[Subscription] = []
        self._routes: dict[str, tuple[str, str]] = {}  # channel -> (full name, message type)
        self._clock = clock

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Bus:
        return cls(args.lcm_url, args.channel_suffix)

    def now_utime(self) -> int:
        return int(self._clock() * 1e6)

    def full_name(self, channel: str) -> str:
        channels.channel(channel)  # unknown channels fail loudly
        return channel + self.suffix

    def publish(self, channel: str, msg: Any) -> None:
        route = self._routes.get(channel)
        if route is None:  # looked up once per channel: the lockstep runtime publishes ~250/s
            route = self._routes[channel] = (
                self.full_name(channel),
                channels.channel(channel).type_name,
            )
        full_name, expected = route
        if type(msg).__name__ != expected:
            raise TypeError(f"channel {channel} carries {expected}, not {type(msg).__name__}")
        self.lc.publish(full_name, msg.encode())
        self.stats.published[channel] += 1

    def subscribe(self, channel: str, handler: Callable[[Any], None]) -> Subscription:
        sub = Subscription(
            channel, self.full_name(channel), handler, channels.channel(channel).msg_class
        )
        sub.raw = self.lc.subscribe(sub.full_name, lambda _ch, data: self._dispatch(sub, data))
        self._subs.append(sub)
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        self.lc.unsubscribe(sub.raw)
        self._subs.remove(sub)

    def _dispatch(self, sub: Subscription, data: bytes) -> None:
        try:
            msg = sub.msg_class.decode(data)
        except Exception as exc:  # a foreign or malformed packet must never kill a process
            self.stats.decode_errors[sub.channel] += 1
            n = self.stats.decode_errors[sub.channel]
            if n == 1 or n % 100 == 0:
                log.warning("%s: %d undecodable packet(s) skipped (%s)", sub.full_name, n, exc)
            return
        self.stats.received[sub.channel] += 1
        try:
            sub.handler(msg)
        except Exception as exc:  # a handler's bug must not kill the loop with the arm moving
            self.stats.handler_errors[sub.channel] += 1
            n = self.stats.handler_errors[sub.channel]
            if n == 1 or n % 100 == 0:
                log.error("%s: the handler raised (%d so far)", sub.full_name, n, exc_info=exc)
            for hook in self.handler_error_hooks:
                try:
                    hook(sub, exc)
                except Exception:
                    log.exception("%s: the handler-error hook %r failed", sub.full_name, hook)

    def handle(self, timeout_s: float = 0.0) -> bool:
        """Dispatch at most one message; wait up to ``timeout_s``. True if one was handled."""
        try:
            if timeout_s <= 0:
                readable, _, _ = select.select([self.lc.fileno()], [], [], 0)
                if not readable:
                    return False
                self.lc.handle()
                return True
            return self.lc.handle_timeout(int(timeout_s * 1000)) > 0
        except (OSError, InterruptedError):
            # A signal (SIGTERM, Ctrl-C) interrupts the wait: lcm reports -1; not a bus fault.
            return False

    def drain(self, max_messages: int = 10_000) -> int:
        """Dispatch every message already waiting; returns how many were handled."""
        n = 0
        while n < max_messages and self.handle(0.0):
            n += 1
        return n

    def fileno(self) -> int:
        return self.lc.fileno()

    def decode_error_report(self) -> str:
        if not self.stats.decode_errors:
            return "no undecodable packets"
        return ", ".join(f"{ch}: {n}" for ch, n in sorted(self.stats.decode_errors.items()))
