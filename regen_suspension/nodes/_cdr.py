"""Hand-written CDR codec of the two per-step lockstep messages (``CornerExcitation``, ``DamperForce``).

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

import struct
from functools import lru_cache

__all__ = [
    "ExcitationFields",
    "ReplyFields",
    "decode_damper_force",
    "decode_excitation",
    "encode_damper_force",
    "encode_excitation",
]

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR little-endian, options 0
# stamp.sec, stamp.nanosec, frame_id, corner.id, step, 7 float64
ExcitationFields = tuple[int, int, str, int, int, float, float, float, float, float, float, float]
# stamp.sec, stamp.nanosec, frame_id, corner.id, step, force, force_slope, power_damper, power_dc,
# control_state.value, failsafe
ReplyFields = tuple[int, int, str, int, int, float, float, float, float, int, bool]


def _pad_after_string(n: int) -> int:
    # payload offset after sec, nanosec, length (12) + n bytes incl. NUL, + corner byte; align to 8
    end = 12 + n + 1
    return (-end) % 8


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
