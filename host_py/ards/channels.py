"""The LCM channel registry: lcm_types/channels.csv, generated at build time into
``ards_msgs.channels`` (lcm_types/gen_python.py writes it and the C++ ``channels.hpp``).

``channels.FORCE`` is ``"FORCE"``: every channel is a constant a type checker sees (a channel
missing from the CSV is an error before anything runs).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from functools import cache
from typing import Any

from ards_msgs.channels import *  # noqa: F403  (the channel constants, generated)
from ards_msgs.channels import ROWS


@dataclass(frozen=True)
class Channel:
    name: str
    type_name: str
    rate_hz: float  # 0 = on demand or per cycle
    logged: bool
    authenticated: bool  # safety-relevant: HMAC-signed in a signed_t envelope (ards.auth)

    @property
    def msg_class(self) -> type[Any]:
        return message_class(self.type_name)


@cache
def registry() -> dict[str, Channel]:
    return {row[0]: Channel(*row) for row in ROWS}


def channel(name: str) -> Channel:
    try:
        return registry()[name]
    except KeyError:
        known = ", ".join(sorted(registry()))
        raise KeyError(f"unknown LCM channel {name!r}; registered channels: {known}") from None


def message_class(type_name: str) -> type[Any]:
    module = importlib.import_module(f"ards_msgs.{type_name}")
    return getattr(module, type_name)
