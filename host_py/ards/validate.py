"""Plausibility checks of what a process reads off the bus, before it acts on it.

A message that decodes is well-formed, not sane: a broken sensor, another rig on the network or a
bug can send NaN, infinities, absurd magnitudes, unknown enum values, negative counts or
megabyte strings. Each consumer calls the check of what it reads at the first line of its
handler; an answer other than None is the reason the message is refused (the consumer counts it
and drops it, so its watchdogs run on accepted messages only, and decides what else a refusal
means: the supervisor stops the arm on a refused FORCE or ARM_STATE).

Free text (an operator's note, a fault message) is clipped in place, never refused: a STOP is
never refused for the length of its note. The bounds are not tuning: no working device of this
rig can send a tip a metre from the drilling circle, a kilonewton on an egg, or a deflection of
a metre; within them, the consumers' own limits (the hard force limit, the floor) apply.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from functools import cache
from typing import Any

from ards.channels import message_class

log = logging.getLogger(__name__)

MAX_TEXT = 512  # characters of a free-text field kept
MAX_ABS_MM = 1000.0  # positions, depths and deflections, mm
MAX_ABS_MM_S = 1000.0  # tip velocities, mm/s
MAX_ABS_FORCE_N = 1000.0  # a load-cell reading, N
MAX_RATE_HZ = 100_000.0  # a sample rate asked of the sampler


@cache
def constants(type_name: str, prefix: str) -> frozenset[int]:
    """The values of a message type's ``PREFIX*`` constants (its enum), from the generated class."""
    cls = message_class(type_name)
    return frozenset(v for k, v in vars(cls).items() if k.startswith(prefix) and isinstance(v, int))


@cache
def _bits(type_name: str, prefix: str) -> int:
    out = 0
    for v in constants(type_name, prefix):
        out |= v
    return out


class Refusals:
    """Refused messages per channel, for one consumer; logged on the first and every 100th of a
    channel (a broken device can refuse at 128 Hz)."""

    def __init__(self, owner: str) -> None:
        self.owner = owner
        self.counts: Counter[str] = Counter()
        self.last: dict[str, str] = {}  # channel -> the latest reason

    def refused(self, channel: str, reason: str | None) -> bool:
        """Count and log a refusal; True if ``reason`` (a check's answer) refuses the message."""
        if reason is None:
            return False
        self.counts[channel] += 1
        self.last[channel] = reason
        n = self.counts[channel]
        if n == 1 or n % 100 == 0:
            log.warning("%s: %s refused (%d so far): %s", self.owner, channel, n, reason)
        return True


def clipped(text: str, limit: int = MAX_TEXT) -> str:
    if len(text) <= limit:
        return text
    return text[:limit] + f"... ({len(text) - limit} more characters)"


def clip_text(msg: Any, name: str, limit: int = MAX_TEXT) -> None:
    setattr(msg, name, clipped(getattr(msg, name), limit))


def _number(name: str, value: float, bound: float) -> str | None:
    if not math.isfinite(value):
        return f"{name} {value!r} is not finite"
    if abs(value) > bound:
        return f"{name} {value:.6g} is beyond any plausible value (|x| <= {bound:g})"
    return None


def _count(name: str, value: int, least: int = 0) -> str | None:
    return f"{name} {value} is negative" if value < least else None


def _enum(name: str, value: int, type_name: str, prefix: str) -> str | None:
    known = constants(type_name, prefix)
    return None if value in known else f"unknown {name} {value} (known: {sorted(known)})"


def _first(*reasons: str | None) -> str | None:
    return next((r for r in reasons if r is not None), None)


# --- the channels the supervisor reads ---------------------------------------------------------
def force_sample(msg: Any) -> str | None:
    """FORCE: a finite force within a load cell's reach, times and seq not negative, only the
    status bits this build knows (an unknown bit is a flag it cannot honour)."""
    unknown = msg.status & ~_bits("force_sample_t", "STATUS_")
    return _first(
        _number("force_n", msg.force_n, MAX_ABS_FORCE_N),
        _count("seq", msg.seq),
        _count("utime", msg.utime),
        _count("utime_sample", msg.utime_sample),
        f"unknown status bits {unknown:#x}" if unknown else None,
    )


def sampler_status(msg: Any) -> str | None:
    """SAMPLER_STATUS, the part the supervisor uses: the shunt step finite, not negative."""
    if not (math.isfinite(msg.shunt_n) and 0 <= msg.shunt_n <= MAX_ABS_FORCE_N):
        return f"shunt_n {msg.shunt_n!r} N is not a shunt step (0..{MAX_ABS_FORCE_N:g})"
    return None


def arm_state(msg: Any) -> str | None:
    """ARM_STATE: a finite tip and velocity within reach, a known mode; any fault code stands
    (an unknown fault is still a fault, and trips). The fault message is clipped."""
    clip_text(msg, "fault_message")
    return _first(
        *(_number(f"tip_mm[{i}]", v, MAX_ABS_MM) for i, v in enumerate(msg.tip_mm)),
        *(
            _number(f"tip_velocity_mm_s[{i}]", v, MAX_ABS_MM_S)
            for i, v in enumerate(msg.tip_velocity_mm_s)
        ),
        _enum("mode", msg.mode, "arm_command_t", "MODE_"),
        _count("utime", msg.utime),
        _count("seq_ack", msg.seq_ack, least=-1),  # -1: no command taken yet
    )


def deflection(msg: Any) -> str | None:
    """DEFLECTION: a known state; counts and times not negative; a valid result's means finite
    and within reach (an invalid one may carry NaN means: it is not acted on)."""
    reason = _first(
        _enum("state", msg.state, "deflection_t", "STATE_"),
        _count("utime", msg.utime),
        _count("utime_frame", msg.utime_frame),
        _count("frame_seq", msg.frame_seq),
        _count("inner_px", msg.inner_px),
        _count("outer_px", msg.outer_px),
    )
    if reason is not None or msg.state == message_class("deflection_t").STATE_INVALID:
        return reason
    return _first(
        _number("d_mean_mm", msg.d_mean_mm, MAX_ABS_MM),
        _number("inner_mean_mm", msg.inner_mean_mm, MAX_ABS_MM),
        _number("outer_mean_mm", msg.outer_mean_mm, MAX_ABS_MM),
    )


def supervisor_command(msg: Any) -> str | None:
    clip_text(msg, "arg")
    return _enum("command", msg.command, "supervisor_command_t", "COMMAND_")


# --- the sampler's and the vision service's commands -------------------------------------------
def sampler_command(msg: Any) -> str | None:
    """SAMPLER_COMMAND: a known command; a rate to set finite and positive (the source says
    which rates it can do)."""
    reason = _enum("command", msg.command, "sampler_command_t", "COMMAND_")
    if reason is None and msg.command == message_class("sampler_command_t").COMMAND_SET_RATE:
        rate = msg.arg
        if not (math.isfinite(rate) and 0 < rate <= MAX_RATE_HZ):
            reason = f"set_rate {rate!r} /s is not a rate (0 < rate <= {MAX_RATE_HZ:g})"
    shunt = message_class("sampler_command_t").COMMAND_SHUNT
    if reason is None and msg.command == shunt and msg.arg not in (0.0, 1.0):
        reason = f"shunt {msg.arg!r}: 1 (in) or 0 (out)"
    return reason


def vision_command(msg: Any) -> str | None:
    clip_text(msg, "arg")
    return _enum("command", msg.command, "vision_command_t", "COMMAND_")
