"""The LCM channel registry, read from the one file both Python and C++ use (channels.csv).

The CSV is installed inside the generated ``ards_msgs`` package, next to the types it names.
"""

from __future__ import annotations

import csv
import importlib
import io
from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import Any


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


def parse_registry(text: str) -> dict[str, Channel]:
    rows = [line for line in text.splitlines() if line.strip() and not line.startswith("#")]
    channels: dict[str, Channel] = {}
    for row in csv.reader(io.StringIO("\n".join(rows))):
        if len(row) != 5:
            raise ValueError(
                f"channels.csv: row {row!r} needs 5 columns: channel,type,rate_hz,logged,auth"
            )
        name, type_name, rate, logged, auth = (c.strip() for c in row)
        channels[name] = Channel(name, type_name, float(rate), logged == "1", auth == "1")
    return channels


@cache
def registry() -> dict[str, Channel]:
    text = resources.files("ards_msgs").joinpath("channels.csv").read_text()
    return parse_registry(text)


def channel(name: str) -> Channel:
    try:
        return registry()[name]
    except KeyError:
        known = ", ".join(sorted(registry()))
        raise KeyError(f"unknown LCM channel {name!r}; registered channels: {known}") from None


def message_class(type_name: str) -> type[Any]:
    module = importlib.import_module(f"ards_msgs.{type_name}")
    return getattr(module, type_name)


def __getattr__(attr: str) -> str:
    """``channels.FORCE`` is ``"FORCE"``, checked against the registry (names live in the CSV)."""
    if attr.isupper() and attr in registry():
        return attr
    raise AttributeError(f"module 'ards.channels' has no channel or attribute {attr!r}")
