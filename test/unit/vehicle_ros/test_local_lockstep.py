"""The in-process lockstep of ``--single-process`` (docs/performance.md, change 10).

``CornerControllerNode.lockstep_values`` (the excitation's values, no CDR) steps the corner
exactly as ``lockstep`` (the excitation bytes) does and returns the reply the bytes carry;
``damper_force`` is written only while someone subscribes.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import pytest


@pytest.fixture()
def two_corners(ros_domain: int) -> Iterator[tuple[Any, Any]]:
    import rclpy
    from rclpy.parameter import Parameter

    from regen_suspension.nodes.corner_controller import CornerControllerNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    over = [Parameter("use_sim_time", value=True)]
    a = CornerControllerNode(namespace="fl", context=ctx, parameter_overrides=over)
    b = CornerControllerNode(namespace="fl", context=ctx, parameter_overrides=over)
    try:
        yield a, b
    finally:
        a.destroy_node()
        b.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_lockstep_values_equal_the_excitation_bytes(two_corners: tuple[Any, Any]) -> None:
    from regen_suspension.nodes._cdr import CornerStateCodec, decode_damper_force, encode_excitation
    from regen_suspension.plant.lockstep import CornerReply

    by_bytes, by_values = two_corners
    by_values.use_local_lockstep()
    written: list[bytes] = []
    by_values.pub_force.publish = written.append
    by_values._force_out.pub.get_subscription_count = lambda: 0  # nobody listens: nothing is encoded
    states: dict[int, list[bytes]] = {0: [], 1: []}
    by_bytes.pub_state.publish = states[0].append
    by_values.pub_state.publish = states[1].append
    # state is built only for a reader (ListenedPublisher): one listens to each
    by_bytes.pub_state.get_subscription_count = lambda: 1
    by_values.pub_state.get_subscription_count = lambda: 1
    by_bytes.pub_diag.publish = lambda _m: None
    by_values.pub_diag.publish = lambda _m: None
    from regen_suspension.studies.uncertainty import LossSplitMeter

    meter = LossSplitMeter(1, "prototype")  # what run_batch_with_band books, beside the node's floats
    dt = 0.002
    for k in range(600):
        t = k * dt
        ns = round(t * 1e9)
        sec, nsec = ns // 1_000_000_000, ns % 1_000_000_000
        v = 0.3 * math.sin(2 * math.pi * 1.5 * t)
        a = 0.3 * 2 * math.pi * 1.5 * math.cos(2 * math.pi * 1.5 * t)
        x = -0.3 / (2 * math.pi * 1.5) * math.cos(2 * math.pi * 1.5 * t)
        raw = by_bytes.lockstep(encode_excitation(sec, nsec, "fl", 0, k, (dt, x, v, -a, 0.1 * a, 0.0, 13.9)))
        reply = by_values.lockstep_values(sec, nsec, k, dt, x, v, -a, 0.1 * a)
        assert raw is not None and reply is not None
        _s, _n, _f, _c, step, force, slope, p_d, p_dc, cs, failsafe = decode_damper_force(raw)
        assert reply == CornerReply(step, force, slope, p_d, p_dc, cs, failsafe)
        meter.record((by_bytes.unit.out,), dt)
    assert written == []
    assert states[0] == states[1] and len(states[0]) == 120
    assert by_values.sim_time_s == by_bytes.sim_time_s
    assert by_values._ls_switching_J == by_bytes._ls_switching_J > 0.0
    assert (by_bytes._ls_switching_J, by_bytes._ls_speed_J) == (meter.e_switching_J[0], meter.e_speed_J[0])
    assert by_bytes._ls_speed_J > 0.0 and by_bytes._ls_time_s == pytest.approx(meter.time_s, rel=1e-15)
    codec = CornerStateCodec()
    assert codec.decode(states[1][-1])[:2] == (1, 200_000_000)  # stamped on the 10 ms multiple


def test_local_state_reader_gets_what_the_ecu_decodes_from_the_cdr(two_corners: tuple[Any, Any]) -> None:
    """``--single-process`` hands the ECUs the state's fields by a direct call: the same numbers as the
    CDR of that state (both corners stepped alike: one publishes CDR, the other feeds a local reader)."""
    from regen_suspension.nodes._cdr import encode_excitation
    from regen_suspension.nodes.axle_ecu import _READ, _Channel

    by_cdr, local = two_corners
    cdr: list[bytes] = []
    by_cdr.pub_state.publish = cdr.append
    by_cdr.pub_state.get_subscription_count = lambda: 1  # a reader of the CDR (the distributed ECU)
    handed: list[tuple[int, int, int, tuple[Any, ...]]] = []
    local.add_local_state_reader(lambda sec, nsec, cs, values: handed.append((sec, nsec, cs, values)))
    local._state_out.pub.get_subscription_count = lambda: 0  # nobody else listens: no CDR is built
    written: list[bytes] = []
    local.pub_state.publish = written.append
    for node in two_corners:
        node.pub_diag.publish = lambda _m: None
    dt = 0.002
    for k in range(600):
        t = k * dt
        ns = round(t * 1e9)
        v = 0.3 * math.sin(2 * math.pi * 1.5 * t)
        a = 0.3 * 2 * math.pi * 1.5 * math.cos(2 * math.pi * 1.5 * t)
        x = -0.3 / (2 * math.pi * 1.5) * math.cos(2 * math.pi * 1.5 * t)
        raw = encode_excitation(ns // 1_000_000_000, ns % 1_000_000_000, "fl", 0, k, (dt, x, v, -a, 0.1 * a, 0.0, 13.9))
        by_cdr.lockstep(raw)
        local.lockstep(raw)
        if k == 300:
            for node in two_corners:  # a fault on the way: its flags travel both ways alike
                node.corner.inject_fault(1, 0.2)
    assert written == [] and len(handed) == len(cdr) == 120
    decoded = [_READ(b) for b in cdr]
    assert [(s, n, c) for s, n, c, _v in handed] == [(s, n, c) for s, n, c, _v in decoded]
    assert any(int(v[3]) for _s, _n, _c, v in decoded), "no fault flag in the run"
    # what the ECU keeps of each: the same mirror and energy book either way
    via_call, via_cdr = _Channel("fl"), _Channel("fl")
    fields = ("control_state", "fault_flags", "pump_speed", "current_q_ref")
    for h, d in zip(handed, decoded, strict=True):
        via_call.update_values(*h)
        via_cdr.update_values(*d)
        books = [(c.t_ns, c.book.energy_dc_J, c.book.energy_damper_J) for c in (via_call, via_cdr)]
        assert books[0] == books[1]
        assert via_call.state is not None and via_cdr.state is not None
        assert [getattr(via_call.state, f) for f in fields] == [getattr(via_cdr.state, f) for f in fields]


def test_state_is_built_for_a_reader_only_and_a_new_reader_gets_the_next_one(two_corners: tuple[Any, Any]) -> None:
    """The distributed corner looks the readers up at every state (a plain publisher's semantics): no
    state while nobody listens, and one that starts listening gets the very next state."""
    from regen_suspension.nodes._cdr import CornerStateCodec, encode_excitation

    node = two_corners[0]
    got: list[bytes] = []
    node.pub_state.publish = got.append
    node.pub_diag.publish = lambda _m: None
    readers = [0]
    node.pub_state.get_subscription_count = lambda: readers[0]
    dt = 0.002
    for k in range(100):
        ns = round(k * dt * 1e9)
        x, v = 0.01 * math.sin(0.05 * k), 0.1 * math.cos(0.05 * k)
        if k == 52:
            readers[0] = 1  # the state due at the end of step 54 (110 ms) is the first one published
        node.lockstep(
            encode_excitation(ns // 1_000_000_000, ns % 1_000_000_000, "fl", 0, k, (dt, x, v, 0.0, 0.0, 0.0, 13.9))
        )
    assert len(got) == 10  # 110, 120, ..., 200 ms
    assert CornerStateCodec().decode(got[0])[:2] == (0, 110_000_000)
