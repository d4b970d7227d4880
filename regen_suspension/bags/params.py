"""``/parameter_events`` of a bag: parameters set while it recorded (a damping change mid-run).

The bags layer decodes ``rcl_interfaces/msg/ParameterEvent`` itself: rclpy's serializer leaves
padding after the message that rosbags' exact-size check refuses, and rclpy is not a dependency
of this layer.
"""

from __future__ import annotations

import struct
from typing import Any

from regen_suspension import topics as T
from regen_suspension.bags.reader import Bag, BagError

__all__ = ["decode_parameter_event", "is_sim_stamp", "parameter_changes"]

#: stamps above this are wall-clock times (2001-09-09), not sim time [ns]
_WALL_CLOCK_NS = 1_000_000_000 * 1_000_000_000


def is_sim_stamp(stamp_ns: int) -> bool:
    """True for a stamp of sim time (a node on the bring-up's clock), False for a wall-clock time."""
    return stamp_ns < _WALL_CLOCK_NS


class _Cdr:
    """A reader of one CDR payload (after its 4-byte encapsulation header; alignment from there)."""

    def __init__(self, data: bytes) -> None:
        if len(data) < 4:
            raise ValueError("shorter than its CDR header")
        self.data = data
        self.end = "<" if data[1] & 1 else ">"
        self.pos = 4

    def take(self, fmt: str, size: int) -> Any:
        self.pos += -(self.pos - 4) % size  # align to the primitive's size
        (v,) = struct.unpack_from(self.end + fmt, self.data, self.pos)
        self.pos += size
        return v

    def string(self) -> str:
        n = self.take("I", 4)
        raw = self.data[self.pos : self.pos + n]
        if len(raw) != n or n == 0:
            raise ValueError("a string runs past the end")
        self.pos += n
        return raw[:-1].decode("utf-8")

    def sequence(self, read: Any) -> list[Any]:
        return [read() for _ in range(self.take("I", 4))]


def _parameter_value(r: _Cdr) -> Any:
    """rcl_interfaces/ParameterValue: its value by ``type`` (None when not set)."""
    kind = r.take("B", 1)
    values = [
        r.take("?", 1),
        r.take("q", 8),
        r.take("d", 8),
        r.string(),
        r.sequence(lambda: r.take("b", 1)),
        r.sequence(lambda: r.take("?", 1)),
        r.sequence(lambda: r.take("q", 8)),
        r.sequence(lambda: r.take("d", 8)),
        r.sequence(r.string),
    ]
    return values[kind - 1] if 1 <= kind <= len(values) else None


def decode_parameter_event(data: bytes) -> tuple[int, str, list[tuple[str, Any]], list[tuple[str, Any]]]:
    """A serialized rcl_interfaces/msg/ParameterEvent: (stamp [ns], node, changed, deleted), each a list of
    (name, value). Trailing padding is allowed (rclpy's serializer leaves some).

    Raises
    ------
    ValueError
        The bytes are not a ParameterEvent.
    """
    r = _Cdr(data)
    try:
        sec, nsec = r.take("i", 4), r.take("I", 4)
        node = r.string()

        def parameter() -> tuple[str, Any]:
            return r.string(), _parameter_value(r)

        r.sequence(parameter)  # new_parameters: declarations, not changes
        changed = r.sequence(parameter)
        deleted = r.sequence(parameter)
    except struct.error:
        raise ValueError("ends inside the message") from None
    except UnicodeDecodeError:
        raise ValueError("a name is not UTF-8") from None
    return sec * 1_000_000_000 + nsec, node, changed, deleted


def parameter_changes(bag: Bag, t0: int, use_header: bool) -> list[dict[str, Any]]:
    """Parameters changed or deleted while the bag recorded (``/parameter_events``), in time order.

    Declarations (``new_parameters``, a node starting) are not changes. ``t_s`` is the event's stamp
    (the node's clock: sim time on the bring-up) on the signals' time base when ``use_header`` and
    the stamp is not a wall-clock time (:func:`is_sim_stamp`), else the log time, both relative to
    ``t0`` [ns]; ``stamp_ns`` and ``log_time_ns`` are the raw times.
    """
    topic = T.PARAMETER_EVENTS
    if topic not in bag.topics or bag.topics[topic].count == 0:
        return []
    out: list[dict[str, Any]] = []
    for _, log_time, _, data in bag.messages([topic]):
        try:
            stamp, node, changed, deleted = decode_parameter_event(bytes(data))
        except ValueError as exc:
            raise BagError(f"{topic}: a message is not an rcl_interfaces/msg/ParameterEvent ({exc})") from None
        # a node on wall time stamps ~1.8e9 s: then the log time, as the signals without headers
        t = stamp if use_header and is_sim_stamp(stamp) else int(log_time)
        for kind, params in (("changed", changed), ("deleted", deleted)):
            for name, value in params:
                out.append(
                    {
                        "t_s": float((t - t0) * 1e-9),
                        "node": node,
                        "parameter": name,
                        "value": None if kind == "deleted" else value,
                        "change": kind,
                        "stamp_ns": stamp,
                        "log_time_ns": int(log_time),
                    }
                )
    return sorted(out, key=lambda c: c["t_s"])
