"""Hand-written CDR codec of the two per-step lockstep messages (``CornerExcitation``, ``DamperForce``).

``CornerStateCodec`` does the same for the 100 Hz ``CornerState`` (70 fields),
whose layout is derived from the generated message's field list, and
:func:`encode_vehicle_state` for the 100 Hz ``VehicleState`` of the time master
(fixed layout: empty frame_id, 4-element arrays), whose message object was
the largest publishing cost left in ``road_vehicle`` (docs/performance.md).

The lockstep sends 4 excitations and 4 replies every vehicle step; building a
Python message object on receipt (``__init__`` of the message, its Header and
Time, field by field) costs several times more than the step's physics.
Profiling showed it, so these two fixed-layout messages are published and
received as serialized bytes (``publish(bytes)``, ``raw=True`` subscriptions),
encoded and decoded with ``struct``. The bytes are ordinary XCDR1 little-endian
CDR, identical to what ``rclpy.serialization`` produces (a unit test checks both
directions), so typed subscribers, the bag logger and ROS tools see normal
messages.
"""

from __future__ import annotations

import operator
import struct
from collections.abc import Callable, Sequence
from functools import lru_cache
from typing import Any

__all__ = [
    "ECU_STATE_FIELDS",
    "CornerStateCodec",
    "ExcitationFields",
    "LocalStateReader",
    "ReplyFields",
    "as_delivered",
    "decode_damper_force",
    "decode_excitation",
    "encode_axle_power",
    "encode_clock",
    "encode_damper_force",
    "encode_excitation",
    "encode_vehicle_state",
]

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR little-endian, options 0
# stamp.sec, stamp.nanosec, frame_id, corner.id, step, 7 float64
ExcitationFields = tuple[int, int, str, int, int, float, float, float, float, float, float, float]
# stamp.sec, stamp.nanosec, frame_id, corner.id, step, force, force_slope, power_damper, power_dc,
# control_state.value, failsafe
ReplyFields = tuple[int, int, str, int, int, float, float, float, float, int, bool]


def as_delivered(data: bytes) -> bytes:
    """A message's CDR as a raw subscriber takes it: Fast DDS carries the serialized payload padded with
    zeros to a multiple of 4 bytes (a DamperForce of 62 bytes arrives as 64; ``serialize_message`` and
    the encoders here give the 62). What a bag records of a message the vehicle did not receive over DDS."""
    pad = -len(data) % 4
    return data + b"\0" * pad if pad else data


def _pad_after_string(n: int) -> int:
    # payload offset after sec, nanosec, length (12) + n bytes incl. NUL, + corner byte; align to 8
    end = 12 + n + 1
    return (-end) % 8


_CLOCK = struct.Struct("<iI")


def encode_clock(ns: int) -> bytes:
    """The CDR of a ``rosgraph_msgs/Clock`` at ``ns`` nanoseconds (builtin_interfaces/Time: int32 sec,
    uint32 nanosec), as ``rclpy.serialization`` writes it: the bag logger's /clock from a ClockRecord."""
    return _ENCAPSULATION + _CLOCK.pack(*divmod(ns, 1_000_000_000))


@lru_cache(maxsize=32)
def _excitation_struct(n: int) -> struct.Struct:
    return struct.Struct(f"<iII{n}sB{_pad_after_string(n)}xQ7d")


@lru_cache(maxsize=32)
def _reply_struct(n: int) -> struct.Struct:
    return struct.Struct(f"<iII{n}sB{_pad_after_string(n)}xQ4dB?")


def encode_excitation(
    sec: int, nanosec: int, frame_id: str, corner: int, step: int, values: tuple[float, ...]
) -> bytes:
    """CornerExcitation bytes; ``values`` = dt, stroke, stroke_velocity, hub_acceleration,
    body_acceleration, road_height, vehicle_speed."""
    fid = frame_id.encode() + b"\0"
    return _ENCAPSULATION + _excitation_struct(len(fid)).pack(sec, nanosec, len(fid), fid, corner, step, *values)


def decode_excitation(buf: bytes) -> ExcitationFields:
    """Fields of CornerExcitation bytes (see :data:`ExcitationFields`)."""
    (n,) = struct.unpack_from("<I", buf, 12)
    sec, nsec, _n, fid, corner, step, *vals = _excitation_struct(n).unpack_from(buf, 4)
    return (sec, nsec, fid[:-1].decode(), corner, step, *vals)


def encode_damper_force(
    sec: int,
    nanosec: int,
    frame_id: str,
    corner: int,
    step: int,
    force: float,
    force_slope: float,
    power_damper: float,
    power_dc: float,
    control_state: int,
    failsafe: bool,
) -> bytes:
    """DamperForce bytes."""
    fid = frame_id.encode() + b"\0"
    return _ENCAPSULATION + _reply_struct(len(fid)).pack(
        sec, nanosec, len(fid), fid, corner, step, force, force_slope, power_damper, power_dc, control_state, failsafe
    )


def decode_damper_force(buf: bytes) -> ReplyFields:
    """Fields of DamperForce bytes (see :data:`ReplyFields`)."""
    (n,) = struct.unpack_from("<I", buf, 12)
    sec, nsec, _n, fid, corner, step, f, s, pd, pdc, cs, fs = _reply_struct(n).unpack_from(buf, 4)
    return (sec, nsec, fid[:-1].decode(), corner, step, f, s, pd, pdc, cs, fs)


# VehicleState: stamp, frame_id "" (length 1, NUL), step, 10 float64 scalars, 11 float64[4],
# 2 bool[4], real_time_factor; offsets in the payload: step at 16, the last double at 464
_VEHICLE_STATE = struct.Struct("<iII1s3xQ10d44d8?d")


def encode_vehicle_state(
    sec: int,
    nanosec: int,
    step: int,
    scalars: tuple[float, ...],
    arrays: list[float],
    flags: list[bool],
    real_time_factor: float,
) -> bytes:
    """VehicleState bytes with an empty frame_id.

    ``scalars`` = dt, speed, distance, heave, pitch, roll, heave_velocity, pitch_rate,
    roll_rate, heave_acceleration; ``arrays`` = the 11 float64[4] fields in message order
    (body_position ... tyre_force), 44 values; ``flags`` = tyre_contact then
    corner_failsafe, 8 values.
    """
    return _ENCAPSULATION + _VEHICLE_STATE.pack(
        sec, nanosec, 1, b"\0", step, *scalars, *arrays, *flags, real_time_factor
    )


@lru_cache(maxsize=8)
def _axle_power_struct(n: int) -> struct.Struct:
    # stamp, frame_id (length, n bytes incl. NUL), axle, left.id, right.id, pad to 8, 9 float64,
    # state_left, state_right, dissipative_load, pad to 4, fault_flags_left/right
    end = 12 + n + 3
    return struct.Struct(f"<iII{n}sBBB{(-end) % 8}x9dBB?xII")


def encode_axle_power(
    sec: int,
    nanosec: int,
    frame_id: str,
    ids: tuple[int, int, int],
    values: tuple[float, ...],
    states: tuple[int, int],
    dissipative_load: bool,
    fault_flags: tuple[int, int],
) -> bytes:
    """AxlePower bytes (``ids`` = axle, left corner id, right corner id; ``values`` = the nine float64
    fields in message order, power_left ... eta_g; ``states`` = state_left, state_right)."""
    fid = frame_id.encode() + b"\0"
    return _ENCAPSULATION + _axle_power_struct(len(fid)).pack(
        sec, nanosec, len(fid), fid, *ids, *values, *states, dissipative_load, *fault_flags
    )


_PRIMITIVES = {"double": ("d", 8), "boolean": ("?", 1), "uint64": ("Q", 8), "uint32": ("I", 4), "uint8": ("B", 1)}


#: the ``CornerState`` fields an axle ECU reads (``AxleEcuNode``: decoded from the CDR over DDS, or taken
#: from the corner's output by name in ``--single-process``), each a ``CornerOutput`` attribute of that name
ECU_STATE_FIELDS: tuple[str, ...] = ("step", "energy_dc", "energy_damper", "fault_flags", "pump_speed", "current_q_ref")

#: ``--single-process``: a corner's state handed to its ECU by a direct call, ``(sec, nanosec,
#: control_state, the ECU_STATE_FIELDS values)``: what the ECU's picker decodes from the CDR
LocalStateReader = Callable[[int, int, int, tuple[Any, ...]], None]


class CornerStateCodec:
    """CDR of ``CornerState``: header, corner, control_state, damping_mode, then primitive fields.

    ``encode(sec, nanosec, frame_id, corner, control_state, damping_mode, values)`` with
    ``values`` in :attr:`names` order; ``decode(buf)`` returns ``(sec, nanosec, frame_id,
    corner, control_state, damping_mode, values)``.
    """

    def __init__(self) -> None:
        from regen_suspension_msgs.msg import CornerState

        fields = list(CornerState.get_fields_and_field_types().items())
        head = [n for n, _ in fields[:4]]
        if head != ["header", "corner", "control_state", "damping_mode"]:
            raise RuntimeError(f"CornerState layout changed: {head}")
        self.names = tuple(n for n, _ in fields[4:])
        self.kinds = tuple(_PRIMITIVES[t] for _, t in fields[4:])
        self._cache: dict[tuple[int, int, frozenset[str] | None], struct.Struct] = {}

    def _struct(self, n_frame: int, n_mode: int, keep: frozenset[str] | None = None) -> struct.Struct:
        """The layout for these string lengths; fields not in ``keep`` (if given) are skipped as padding."""
        key = (n_frame, n_mode, keep)
        st = self._cache.get(key)
        if st is not None:
            return st
        parts = ["<"]
        off = 0

        def add(code: str, size: int) -> None:
            nonlocal off
            pad = (-off) % size
            if pad:
                parts.append(f"{pad}x")
            parts.append(code)
            off += pad + size

        add("i", 4)
        add("I", 4)
        add("I", 4)
        parts.append(f"{n_frame}s")
        off += n_frame
        add("B", 1)  # corner.id
        add("B", 1)  # control_state.value
        add("I", 4)
        parts.append(f"{n_mode}s")
        off += n_mode
        for name, (code, size) in zip(self.names, self.kinds, strict=True):
            add(code if keep is None or name in keep else f"{size}x", size)
        st = struct.Struct("".join(parts))
        self._cache[key] = st
        return st

    def encode(
        self,
        sec: int,
        nanosec: int,
        frame_id: str,
        corner: int,
        control_state: int,
        damping_mode: str,
        values: list[float | int | bool],
    ) -> bytes:
        fid = frame_id.encode() + b"\0"
        mode = damping_mode.encode() + b"\0"
        st = self._struct(len(fid), len(mode))
        return _ENCAPSULATION + st.pack(sec, nanosec, len(fid), fid, corner, control_state, len(mode), mode, *values)

    def picker(self, names: Sequence[str]) -> Callable[[bytes], tuple[int, int, int, tuple[Any, ...]]]:
        """A decoder of only ``names``: ``buf -> (sec, nanosec, control_state, values in names order)``.

        The other fields are skipped (a reader of a few of the 70 fields, the axle ECU).
        """
        keep = frozenset(names)
        unknown = keep.difference(self.names)
        if unknown:
            raise KeyError(f"CornerState has no field {sorted(unknown)[0]!r}")
        in_order = [n for n in self.names if n in keep]
        reorder = operator.itemgetter(*(in_order.index(n) for n in names))
        one = len(names) == 1
        cache: dict[tuple[int, int], struct.Struct] = {}
        unpack_from = struct.unpack_from

        def decode(buf: bytes) -> tuple[int, int, int, tuple[Any, ...]]:
            (n_frame,) = unpack_from("<I", buf, 12)
            o = 12 + n_frame + 2  # payload offset of the damping_mode length, before alignment
            o += (-o) % 4
            (n_mode,) = unpack_from("<I", buf, 4 + o)
            st = cache.get((n_frame, n_mode))
            if st is None:
                st = cache[(n_frame, n_mode)] = self._struct(n_frame, n_mode, keep)
            vals = st.unpack_from(buf, 4)
            picked = vals[8:]
            return vals[0], vals[1], vals[5], ((reorder(picked),) if one else reorder(picked))

        return decode

    def decode(self, buf: bytes) -> tuple[int, int, str, int, int, str, tuple[float | int | bool, ...]]:
        (n_frame,) = struct.unpack_from("<I", buf, 12)
        o = 12 + n_frame + 2  # payload offset of the damping_mode length, before alignment
        o += (-o) % 4
        (n_mode,) = struct.unpack_from("<I", buf, 4 + o)
        vals = self._struct(n_frame, n_mode).unpack_from(buf, 4)
        sec, nsec, _n, fid, corner, cs, _m, mode = vals[:8]
        return sec, nsec, fid[:-1].decode(), corner, cs, mode[:-1].decode(), vals[8:]
