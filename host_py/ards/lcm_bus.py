"""The small LCM layer every ARDS process uses.

* ``--lcm-url`` and a channel suffix (so parallel test runs do not cross-talk);
* typed publish and subscribe against the channel registry;
* decode failures counted per channel and reported, never raised into the process;
* authentication (ards.auth): a safety-relevant channel's messages are signed on publish and
  checked on receipt, before decoding; refused ones are counted per channel, reason and sender
  and never reach a handler, so whatever runs on handlers (the supervisor's watchdogs) runs on
  accepted messages only;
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
from ards.auth import (
    NO_KEY_HINT,
    PAYLOAD_START,
    TAG_BYTES,
    Authenticator,
    AuthError,
    ReplayGuard,
    authenticator_for,
    payload_of,
)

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
    parser.add_argument(
        "--key-file",
        help="the rig's key (mode 0600; `ards keygen FILE`) that signs and checks the "
        "safety-relevant channels (default: the config's key_file, then $ARDS_KEY_FILE)",
    )
    parser.add_argument(
        "--insecure",
        action="store_true",
        help="bench work only: no authentication (plain messages out, anything accepted)",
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
    guard: ReplayGuard | None = None  # on an authenticated channel: the counters taken


@dataclass
class BusStats:
    received: Counter[str] = field(default_factory=Counter)
    published: Counter[str] = field(default_factory=Counter)
    decode_errors: Counter[str] = field(default_factory=Counter)
    handler_errors: Counter[str] = field(default_factory=Counter)
    refused: Counter[tuple[str, str]] = field(default_factory=Counter)  # (channel, reason)
    refused_senders: Counter[tuple[str, int]] = field(default_factory=Counter)  # (ch, sender)
    accepted_senders: Counter[tuple[str, int]] = field(default_factory=Counter)  # authenticated

    def refused_total(self) -> int:
        return sum(self.refused.values())


class Bus:
    """Typed LCM publish/subscribe on the registered channels."""

    def __init__(
        self,
        url: str = DEFAULT_LCM_URL,
        suffix: str = "",
        *,
        lc: lcm.LCM | None = None,
        clock: Callable[[], float] = time.time,
        auth: Authenticator | None = None,
        on_handler_error: Callable[[Subscription, Exception], None] | None = None,
    ) -> None:
        """``auth``: the key and checks (ards.auth). None: an ephemeral in-memory key on
        memq:// (only this Bus hears it); on any other URL a key is required."""
        in_process = url.startswith("memq://")
        if auth is None:
            if not in_process:
                raise AuthError(f"LCM at {url}: {NO_KEY_HINT}")
            auth = Authenticator.ephemeral()
        if auth.clock is None:
            # The freshness window compares the sender's clock with ours: in one process (the
            # lockstep runtime's simulated clock) the Bus's own; across machines the wall clock,
            # which NTP keeps common to the Pi and the host (docs/security.md).
            auth.clock = clock if in_process else time.time
        self.url = url
        self.suffix = suffix
        self.auth = auth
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
        # channel -> (full name, message type, authenticated)
        self._routes: dict[str, tuple[str, str, bool]] = {}
        self._clock = clock

    @classmethod
    def from_args(
        cls,
        args: argparse.Namespace,
        *,
        clock: Callable[[], float] = time.time,
        key_file: str = "",
        ephemeral_ok: bool = False,
    ) -> Bus:
        """The Bus of a process's ``add_lcm_arguments`` options; ``key_file``: the config's
        key when the command line gives none; ``ephemeral_ok``: a process that talks only to
        itself (a round-trip check) may do without the rig's key."""
        auth = authenticator_for(
            args.key_file or key_file or None, args.insecure, ephemeral_ok=ephemeral_ok
        )
        return cls(args.lcm_url, args.channel_suffix, clock=clock, auth=auth)

    def auth_note(self) -> str:
        """For status lines: "auth on" (with refusals if any), or the insecure warning."""
        note = self.auth.note()
        n = self.stats.refused_total()
        return f"{note}, {n} refused" if n and self.auth.secure else note

    def now_utime(self) -> int:
        return int(self._clock() * 1e6)

    def full_name(self, channel: str) -> str:
        channels.channel(channel)  # unknown channels fail loudly
        return channel + self.suffix

    def _route(self, channel: str) -> tuple[str, str, bool]:
        route = self._routes.get(channel)
        if route is None:  # looked up once per channel: the lockstep runtime publishes ~250/s
            ch = channels.channel(channel)
            route = self._routes[channel] = (
                self.full_name(channel),
                ch.type_name,
                ch.authenticated,
            )
        return route

    def publish(self, channel: str, msg: Any) -> None:
        full_name, expected, authenticated = self._route(channel)
        if type(msg).__name__ != expected:
            raise TypeError(f"channel {channel} carries {expected}, not {type(msg).__name__}")
        data = msg.encode()
        self.lc.publish(full_name, self.auth.sign(full_name, data) if authenticated else data)
        self.stats.published[channel] += 1

    def publish_encoded(self, channel: str, data: bytes) -> None:
        """An already encoded message of the channel's type (a recorded one, replayed): signed
        with this Bus's key like any other."""
        full_name, _, authenticated = self._route(channel)
        self.lc.publish(full_name, self.auth.sign(full_name, data) if authenticated else data)
        self.stats.published[channel] += 1

    def subscribe(self, channel: str, handler: Callable[[Any], None]) -> Subscription:
        ch = channels.channel(channel)
        sub = Subscription(
            channel,
            self.full_name(channel),
            handler,
            ch.msg_class,
            guard=ReplayGuard() if ch.authenticated else None,
        )
        sub.raw = self.lc.subscribe(sub.full_name, lambda _ch, data: self._dispatch(sub, data))
        self._subs.append(sub)
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        self.lc.unsubscribe(sub.raw)
        self._subs.remove(sub)

    def _refuse(self, sub: Subscription, reason: str, sender: int) -> None:
        self.stats.refused[sub.channel, reason] += 1
        self.stats.refused_senders[sub.channel, sender] += 1
        n = self.stats.refused[sub.channel, reason]
        if n == 1 or n % 100 == 0:
            log.warning(
                "%s: %d message(s) refused: %s (sender %s)",
                sub.full_name, n, reason, f"{sender:016x}" if sender >= 0 else "none",
            )  # fmt: skip

    def _dispatch(self, sub: Subscription, data: bytes) -> None:
        if sub.guard is not None:
            auth = self.auth
            if auth.key is None:
                data = payload_of(data)  # insecure: envelopes unwrapped unchecked
            else:
                reason, sender, counter = auth.check(sub.full_name, data)
                if reason is None and not sub.guard.take(sender, counter):
                    reason = "replayed"
                if reason is not None:
                    self._refuse(sub, reason, sender)
                    return
                self.stats.accepted_senders[sub.channel, sender] += 1
                data = data[PAYLOAD_START:-TAG_BYTES]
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

    def refusal_report(self) -> str:
        """Refused messages per channel and reason, e.g. "ARM_COMMAND: bad_tag 3"."""
        if not self.stats.refused:
            return "none refused"
        per: dict[str, list[str]] = {}
        for (ch, reason), n in sorted(self.stats.refused.items()):
            per.setdefault(ch, []).append(f"{reason} {n}")
        return "; ".join(f"{ch}: {', '.join(r)}" for ch, r in per.items())

    def auth_summary(self) -> dict[str, Any]:
        """Refused and accepted messages per channel and sender, for summaries and doctor."""
        s = self.stats
        return {
            "authentication": "on" if self.auth.secure else "off (insecure)",
            "key": self.auth.origin,  # the key file, "ephemeral" or "insecure"
            "refused": {f"{ch}/{why}": n for (ch, why), n in sorted(s.refused.items())},
            "refused_by_sender": {
                f"{ch}/{snd:016x}" if snd >= 0 else f"{ch}/untagged": n
                for (ch, snd), n in sorted(s.refused_senders.items())
            },
            "accepted_by_sender": {
                f"{ch}/{snd:016x}": n for (ch, snd), n in sorted(s.accepted_senders.items())
            },
        }

    def decode_error_report(self) -> str:
        if not self.stats.decode_errors:
            return "no undecodable packets"
        return ", ".join(f"{ch}: {n}" for ch, n in sorted(self.stats.decode_errors.items()))
