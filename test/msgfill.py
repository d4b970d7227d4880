"""Fill any generated ROS message with distinctive values in every field (tests only).

Each leaf gets a value derived from a running counter, so two different fields
never hold the same value by accident and a round trip that drops, reorders or
truncates a field is caught by ``==``.
"""

from __future__ import annotations

import importlib
from typing import Any

import numpy as np
from rosidl_parser.definition import AbstractNestedType, AbstractString, Array, BasicType, NamespacedType

__all__ = ["fill"]

_INT_LIMITS = {
    "int8": 127,
    "uint8": 255,
    "int16": 32767,
    "uint16": 65535,
    "int32": 2**31 - 1,
    "uint32": 2**32 - 1,
    "int64": 2**63 - 1,
    "uint64": 2**64 - 1,
    "char": 255,
    "octet": 255,
    "byte": 255,
}


def _msg_class(t: NamespacedType) -> Any:
    mod = importlib.import_module(".".join(t.namespaces))
    return getattr(mod, t.name)


def _leaf(t: Any, k: int) -> Any:
    if isinstance(t, BasicType):
        name = t.typename
        if name == "boolean":
            return k % 2 == 1
        if name in ("float", "double"):
            return float(k) + 0.25 if name == "float" else float(k) * 1.000001 + 1e-9
        if name == "octet" or name == "byte":
            return bytes([k % 256])
        if name in _INT_LIMITS:
            lim = _INT_LIMITS[name]
            # exercise the top of the range for 64-bit step indices
            return lim - k if name in ("uint64", "int64") else k % (lim + 1)
        raise TypeError(name)
    if isinstance(t, AbstractString):
        return f"field-{k}-µ"  # non-ASCII on purpose
    if isinstance(t, NamespacedType):
        m = _msg_class(t)()
        return fill(m, k)
    raise TypeError(t)


def fill(msg: Any, start: int = 1) -> Any:
    """Set every field of ``msg`` (recursively) to distinctive values; returns ``msg``."""
    k = start
    for name, t in zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES, strict=True):
        if isinstance(t, AbstractNestedType):
            n = t.size if isinstance(t, Array) else 3
            vals = [_leaf(t.value_type, k + i) for i in range(n)]
            if isinstance(t.value_type, BasicType) and t.value_type.typename in ("float", "double"):
                setattr(msg, name, np.array(vals))
            else:
                setattr(msg, name, vals)
            k += n
        else:
            setattr(msg, name, _leaf(t, k))
            k += 1
    return msg
