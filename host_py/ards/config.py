"""TOML -> dataclass configs, with errors that name the bad field and its value.

Every config in ARDS is a (possibly nested) dataclass with defaults. ``load_toml(Cls, path)``
reads a TOML file over those defaults; unknown keys, wrong types and values outside a field's
declared range are refused with ``ConfigError("section.field = value: reason")``.

A field may declare bounds in its metadata: ``field(default=0.4, metadata={"min": 0.0})``,
``{"max": ...}``, ``{"choices": (...)}``, ``{"finite": True}`` (no NaN or infinity; a bounded
field never takes NaN), and ``{"format": hex}``: how those errors show the value and the bounds
(default: as Python writes them). ``check_fields(obj)`` applies the same checks to a config built
in code.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A config value is missing, unknown, of the wrong type or out of range."""


def _type_ok(value: Any, tp: Any) -> tuple[bool, Any]:
    origin = typing.get_origin(tp)
    if tp is Any:
        return True, value
    if origin in (typing.Union, types.UnionType):
        for arg in typing.get_args(tp):
            ok, v = _type_ok(value, arg)
            if ok:
                return True, v
        return False, value
    if tp is type(None):
        return value is None, value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            return False, value
        return True, float(value)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool), value
    if tp in (str, bool):
        return isinstance(value, tp), value
    if origin in (list, tuple):
        if not isinstance(value, list | tuple):
            return False, value
        args = typing.get_args(tp)
        item_tp = args[0] if args else Any
        out = []
        for item in value:
            ok, v = _type_ok(item, item_tp)
            if not ok:
                return False, value
            out.append(v)
        return True, tuple(out) if origin is tuple else out
    if origin is dict:
        return isinstance(value, dict), value
    return isinstance(value, tp), value


def from_mapping(cls: type[T], data: dict[str, Any], where: str = "") -> T:
    """Build dataclass ``cls`` from ``data``; fields absent from ``data`` keep their defaults."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where or 'config'} = {data!r}: expected a table")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        key = f"{where}.{unknown[0]}" if where else unknown[0]
        raise ConfigError(
            f"{key} = {data[unknown[0]]!r}: unknown setting (known: {', '.join(fields)})"
        )
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        key = f"{where}.{name}" if where else name
        tp = hints[name]
        if dataclasses.is_dataclass(tp):
            kwargs[name] = from_mapping(tp, value, key)  # type: ignore[arg-type]
            continue
        kwargs[name] = _checked(key, value, tp, fields[name].metadata)
    obj = cls(**kwargs)
    check = getattr(obj, "validate", None)
    if callable(check):
        check()
    return obj


def read_toml(path: str | Path) -> dict[str, Any]:
    """The tables of a TOML file; a missing or malformed file is a ConfigError."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"config file {p} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None


def _checked(key: str, value: Any, tp: Any, meta: Any) -> Any:
    """``value`` converted to ``tp``, or ConfigError if of the wrong type or out of range."""
    ok, converted = _type_ok(value, tp)
    if not ok:
        raise ConfigError(f"{key} = {value!r}: expected {getattr(tp, '__name__', tp)}")
    show = meta.get("format", str)
    shown = show(converted) if "format" in meta else repr(value)
    # NaN passes every comparison, so a bounded or finite field refuses it explicitly.
    bounded = "min" in meta or "max" in meta
    if isinstance(converted, float) and (
        (meta.get("finite") and not math.isfinite(converted)) or (bounded and math.isnan(converted))
    ):
        raise ConfigError(f"{key} = {shown}: must be a finite number")
    if "min" in meta and converted < meta["min"]:
        raise ConfigError(f"{key} = {shown}: must be >= {show(meta['min'])}")
    if "max" in meta and converted > meta["max"]:
        raise ConfigError(f"{key} = {shown}: must be <= {show(meta['max'])}")
    if "choices" in meta and converted not in meta["choices"]:
        raise ConfigError(
            f"{key} = {shown}: must be one of {', '.join(map(show, meta['choices']))}"
        )
    return converted


def check_fields(obj: Any, where: str = "") -> None:
    """Check a dataclass built in code (not from TOML) as ``from_mapping`` checks TOML: types
    and declared ranges of its plain fields, with the same errors (for ``__post_init__``)."""
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        tp = hints[f.name]
        if not dataclasses.is_dataclass(tp):
            _checked(f"{where}.{f.name}" if where else f.name, getattr(obj, f.name), tp, f.metadata)


def load_toml(cls: type[T], path: str | Path | None, section: str | None = None) -> T:
    """Load ``cls`` from a TOML file (or its defaults when ``path`` is None)."""
    if path is None:
        return cls()
    p = Path(path)
    data = read_toml(p)
    if section is not None:
        data = data.get(section, {})
    try:
        return from_mapping(cls, data, section or "")
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None


def merge_tables(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over``'s keys over ``base``'s, table by table (TOML overrides over a config's mapping)."""
    out = dict(base)
    for k, v in over.items():
        nested = isinstance(v, dict) and isinstance(out.get(k), dict)
        out[k] = merge_tables(out[k], v) if nested else v
    return out


def to_mapping(obj: Any) -> dict[str, Any]:
    """The dataclass as plain data (for reports and --json)."""
    return dataclasses.asdict(obj)
