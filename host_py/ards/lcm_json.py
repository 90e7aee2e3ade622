"""LCM messages as JSON, and a JSON Schema per LCM type, both read off the generated classes.

lcm-gen's Python classes list their fields (``__slots__``), the LCM type of each
(``__typenames__``) and array dimensions (``__dimensions__``: None, or per dimension an int or
the name of the length field). Schemas and values follow those lists, so a new field or type
needs no change here. Constants (``PHASE_DRILLING = 2``) go into the field's description.
"""

from __future__ import annotations

import base64
from functools import cache
from typing import Any

from ards import channels

_INT_RANGES = {
    "int8_t": (-(2**7), 2**7 - 1),
    "int16_t": (-(2**15), 2**15 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
    "byte": (0, 255),
}
_PRIMITIVES = {**{k: "integer" for k in _INT_RANGES}, "float": "number", "double": "number"}
_PRIMITIVES |= {"boolean": "boolean", "string": "string"}


def _field_schema(typename: str) -> dict[str, Any]:
    if typename in _PRIMITIVES:
        out: dict[str, Any] = {"type": _PRIMITIVES[typename], "lcm_type": typename}
        if typename in _INT_RANGES:
            out["minimum"], out["maximum"] = _INT_RANGES[typename]
        return out
    return type_schema(typename.rsplit(".", 1)[-1], nested=True)


def _constants(cls: type) -> dict[str, Any]:
    return {
        k: v
        for k, v in vars(cls).items()
        if k.isupper() and not k.startswith("_") and isinstance(v, int | float)
    }


@cache
def type_schema(type_name: str, nested: bool = False) -> dict[str, Any]:
    """The JSON Schema of one LCM type (package ards_msgs)."""
    cls = channels.message_class(type_name)
    props: dict[str, Any] = {}
    consts = _constants(cls)
    for name, typename, dims in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__):
        schema = _field_schema(typename)
        for dim in reversed(dims or []):
            arr: dict[str, Any] = {"type": "array", "items": schema}
            if isinstance(dim, int):
                arr["minItems"] = arr["maxItems"] = dim
            else:
                arr["description"] = f"length: {dim}"
            schema = arr
        props[name] = schema
    schema = {
        "title": f"ards_msgs.{type_name}",
        "type": "object",
        "properties": props,
        "required": list(cls.__slots__),
        "additionalProperties": False,
    }
    if consts:
        schema["description"] = "constants: " + ", ".join(f"{k}={v}" for k, v in consts.items())
    if not nested:
        schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    return schema


def to_json(msg: Any) -> dict[str, Any]:
    """One decoded LCM message as JSON values (bytes as base64, nested types as objects)."""
    out: dict[str, Any] = {}
    for name, typename in zip(msg.__slots__, msg.__typenames__):
        out[name] = _value(getattr(msg, name), typename)
    return out


def _value(v: Any, typename: str) -> Any:
    if isinstance(v, list | tuple):
        if typename == "byte" and v and isinstance(v[0], int):
            return list(v)
        return [_value(x, typename) for x in v]
    if isinstance(v, bytes | bytearray):
        if typename == "byte":
            return list(v)
        return base64.b64encode(v).decode()
    if typename in _PRIMITIVES:
        return v
    return to_json(v)
