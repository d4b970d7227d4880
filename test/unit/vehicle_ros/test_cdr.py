"""The hand-written lockstep CDR codec equals rclpy's serialization both ways."""

from __future__ import annotations

import pytest
from rclpy.serialization import deserialize_message, serialize_message

from regen_suspension.nodes._cdr import (
    decode_damper_force,
    decode_excitation,
    encode_axle_power,
    encode_clock,
    encode_damper_force,
    encode_excitation,
    encode_vehicle_state,
)
from regen_suspension_msgs.msg import AxlePower, ControlState, CornerExcitation, CornerId, DamperForce, VehicleState


@pytest.mark.parametrize("frame_id", ["fl", "rr", "", "a_longer_frame"])
def test_excitation_matches_rclpy(frame_id: str) -> None:
    m = CornerExcitation()
    m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = 12, 345_678_901, frame_id
    m.corner.id = 3
    m.step = 2**40 + 5
    m.dt, m.stroke, m.stroke_velocity = 0.002, -0.0123, 0.456
    m.hub_acceleration, m.body_acceleration, m.road_height, m.vehicle_speed = 9.1, -1.2, 0.003, 13.9
    ref = serialize_message(m)
    vals = (m.dt, m.stroke, m.stroke_velocity, m.hub_acceleration, m.body_acceleration, m.road_height, m.vehicle_speed)
    mine = encode_excitation(12, 345_678_901, frame_id, 3, m.step, vals)
    assert deserialize_message(mine, CornerExcitation) == m
    assert decode_excitation(ref) == (12, 345_678_901, frame_id, 3, m.step, *vals)


@pytest.mark.parametrize("frame_id", ["fl", "", "xyz"])
def test_damper_force_matches_rclpy(frame_id: str) -> None:
    m = DamperForce()
    m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = 7, 9, frame_id
    m.corner.id = 1
    m.step = 123456
    m.force, m.force_slope, m.power_damper, m.power_dc = 812.5, 3100.0, 45.25, -3.5
    m.control_state.value = 3
    m.failsafe = True
    ref = serialize_message(m)
    mine = encode_damper_force(7, 9, frame_id, 1, 123456, 812.5, 3100.0, 45.25, -3.5, 3, True)
    assert deserialize_message(mine, DamperForce) == m
    assert decode_damper_force(ref) == (7, 9, frame_id, 1, 123456, 812.5, 3100.0, 45.25, -3.5, 3, True)


@pytest.mark.parametrize(("frame_id", "mode"), [("fl", "constant_ceq"), ("", "linear"), ("abc", "")])
def test_corner_state_codec_matches_rclpy(frame_id: str, mode: str) -> None:
    from regen_suspension.nodes._cdr import CornerStateCodec
    from regen_suspension_msgs.msg import CornerState

    codec = CornerStateCodec()
    m = CornerState()
    m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = 4, 200, frame_id
    m.corner.id, m.control_state.value, m.damping_mode = 2, 3, mode
    values: list[float | int | bool] = []
    for i, (name, (code, _size)) in enumerate(zip(codec.names, codec.kinds, strict=True)):
        v: float | int | bool = (i % 2 == 0) if code == "?" else (i * 7 if code in "QIB" else i * 0.5 - 3.25)
        setattr(m, name, v)
        values.append(v)
    mine = codec.encode(4, 200, frame_id, 2, 3, mode, values)
    assert deserialize_message(mine, CornerState) == m
    sec, nsec, fid, corner, cs, got_mode, got = codec.decode(serialize_message(m))
    assert (sec, nsec, fid, corner, cs, got_mode) == (4, 200, frame_id, 2, 3, mode)
    assert list(got) == values


_VS_SCALARS = (
    "dt",
    "speed",
    "distance",
    "heave",
    "pitch",
    "roll",
    "heave_velocity",
    "pitch_rate",
    "roll_rate",
    "heave_acceleration",
)
_VS_ARRAYS = (
    "body_position",
    "body_acceleration",
    "hub_position",
    "hub_velocity",
    "hub_acceleration",
    "road_height",
    "stroke",
    "stroke_velocity",
    "damper_force",
    "spring_force",
    "tyre_force",
)


def test_vehicle_state_matches_rclpy() -> None:
    m = VehicleState()
    m.header.stamp.sec, m.header.stamp.nanosec = 3, 250_000_000
    m.step = 1625
    scalars = tuple(0.1 * (i + 1) - 0.37 for i in range(len(_VS_SCALARS)))
    for name, v in zip(_VS_SCALARS, scalars, strict=True):
        setattr(m, name, v)
    arrays: list[float] = []
    for j, name in enumerate(_VS_ARRAYS):
        vals = [j + 0.25 * i - 1.5 for i in range(4)]
        setattr(m, name, vals)
        arrays += vals
    m.tyre_contact, m.corner_failsafe = [True, False, True, True], [False, False, True, False]
    m.real_time_factor = 2.75
    flags = [*m.tyre_contact, *m.corner_failsafe]
    mine = encode_vehicle_state(3, 250_000_000, 1625, scalars, arrays, flags, 2.75)
    assert deserialize_message(mine, VehicleState) == m
    assert len(mine) == len(serialize_message(m))  # same layout (rclpy leaves its padding bytes unset)


_AP_VALUES = (
    "power_left",
    "power_right",
    "power_sum",
    "energy_left",
    "energy_right",
    "energy_sum",
    "power_damper_sum",
    "energy_damper_sum",
    "eta_g",
)


@pytest.mark.parametrize(("frame_id", "axle", "ids"), [("front", 0, (0, 1)), ("rear", 1, (2, 3)), ("", 1, (3, 255))])
@pytest.mark.parametrize("dissipative", [False, True])
def test_axle_power_matches_rclpy(frame_id: str, axle: int, ids: tuple[int, int], dissipative: bool) -> None:
    m = AxlePower()
    m.header.stamp.sec, m.header.stamp.nanosec = 12, 980_000_000
    m.header.frame_id = frame_id
    m.axle = axle
    m.left, m.right = CornerId(id=ids[0]), CornerId(id=ids[1])
    values = tuple(1.5 * i - 2.25 for i in range(len(_AP_VALUES)))
    for name, v in zip(_AP_VALUES, values, strict=True):
        setattr(m, name, v)
    m.state_left, m.state_right = ControlState(value=2), ControlState(value=3)
    m.dissipative_load = dissipative
    m.fault_flags_left, m.fault_flags_right = 0, (1 << 7) | (1 << 2)
    mine = encode_axle_power(12, 980_000_000, frame_id, (axle, *ids), values, (2, 3), dissipative, (0, 132))
    assert deserialize_message(mine, AxlePower) == m
    assert len(mine) == len(serialize_message(m))


@pytest.mark.parametrize("ns", [0, 2_000_000, 999_999_999, 1_000_000_000, 59_998_000_000, 1_798_155_581_401_093_208])
def test_clock_matches_rclpy(ns: int) -> None:
    """The bag logger's /clock from a ClockRecord is the bytes the road vehicle's /clock publisher sends."""
    from rosgraph_msgs.msg import Clock

    m = Clock()
    m.clock.sec, m.clock.nanosec = divmod(ns, 1_000_000_000)
    assert encode_clock(ns) == bytes(serialize_message(m))
    back = deserialize_message(encode_clock(ns), Clock)
    assert back.clock.sec * 1_000_000_000 + back.clock.nanosec == ns


def test_as_delivered_pads_a_message_as_fast_dds_delivers_it() -> None:
    from regen_suspension.nodes._cdr import as_delivered

    reply = encode_damper_force(7, 9, "fl", 1, 123456, 812.5, 3100.0, 45.25, -3.5, 3, True)
    assert len(reply) == 62  # as serialize_message gives it; a raw subscriber takes 64 (test_bag_up.py)
    assert as_delivered(reply) == reply + b"\0\0"
    exc = encode_excitation(7, 9, "fl", 1, 5, (0.002, 0.01, 0.1, 1.0, 2.0, 0.001, 13.9))
    assert len(exc) % 4 == 0 and as_delivered(exc) == exc
