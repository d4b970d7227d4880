"""Sim time without ``/clock`` (docs/performance.md): decimated corner outputs, listened publishers.

A corner node in this process is fed excitations through ``lockstep()`` (what the
in-process lockstep of ``--single-process`` calls, and what its excitation
callback calls): ``state`` comes out at 100 Hz of sim time with stamps on the
multiples of 10 ms, ``/diagnostics`` at 1 Hz, the node has no ``/clock``
subscription and its clock (``use_sim_time``) follows the excitations.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from regen_suspension.nodes._runtime import ListenedPublisher


class _FakePub:
    def __init__(self, count: int) -> None:
        self.count = count
        self.sent: list[Any] = []
        self.lookups = 0

    def get_subscription_count(self) -> int:
        self.lookups += 1
        return self.count

    def publish(self, data: Any) -> None:
        self.sent.append(data)


def test_listened_publisher_skips_while_nobody_listens_and_rechecks() -> None:
    pub = _FakePub(0)
    lp = ListenedPublisher(pub, every=10, startup=5)
    for i in range(3):
        lp.publish(i)
    assert pub.sent == [] and pub.lookups == 3  # at the start: a lookup per publication
    pub.count = 1  # a reader matching at the start gets every message from its match on
    lp.publish(3)
    assert pub.sent == [3]
    pub.count = 0
    for i in range(4, 30):
        lp.publish(i)
    # looked up at 4 (the last start-up one), then every 10: at 5, 15, 25
    assert pub.sent == [3] and pub.lookups == 8, (pub.sent, pub.lookups)
    pub.count = 1  # a subscriber matches later: served from the next lookup on
    for i in range(30, 40):
        lp.publish(i)
    assert pub.sent == [3, *range(35, 40)], pub.sent
    assert lp.get_subscription_count() == 1


@pytest.fixture()
def corner_node(ros_domain: int) -> Iterator[Any]:
    import rclpy
    from rclpy.parameter import Parameter

    from regen_suspension.nodes.corner_controller import CornerControllerNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    node = CornerControllerNode(
        namespace="fl", context=ctx, parameter_overrides=[Parameter("use_sim_time", value=True)]
    )
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_corner_state_and_diagnostics_by_decimation_on_sim_time(corner_node: Any) -> None:
    from regen_suspension.nodes._cdr import CornerStateCodec, decode_damper_force, encode_excitation

    node = corner_node
    assert node._time_source._clock_sub is None  # no /clock subscription
    states: list[bytes] = []
    diags: list[Any] = []
    node.pub_state.publish = states.append
    node.pub_state.get_subscription_count = lambda: 1  # a reader (the ECU): state is built for readers only
    node.pub_diag.publish = diags.append
    dt, n_steps = 0.002, 1100  # 2.2 s of sim time
    for k in range(n_steps):
        ns = round(k * dt * 1e9)
        raw = encode_excitation(
            ns // 1_000_000_000, ns % 1_000_000_000, "fl", 0, k, (dt, 0.001, 0.05, 0.0, 0.0, 0.0, 13.9)
        )
        reply = node.lockstep(raw)
        assert reply is not None and decode_damper_force(reply)[4] == k
    codec = CornerStateCodec()
    stamps = [(s * 1_000_000_000 + n) for s, n, *_ in (codec.decode(b) for b in states)]
    # 100 Hz: the state after the step ending at 10 ms, 20 ms, ... 2.2 s
    assert stamps == [10_000_000 * i for i in range(1, 221)], stamps[:5]
    assert len(diags) == 2  # 1 Hz: at 1 s and 2 s
    assert [d.header.stamp.sec for d in diags] == [1, 2]
    # the node clock is sim time (set where something is stamped)
    assert node.get_clock().now().nanoseconds == 2_200_000_000


def test_corner_state_reports_the_step_mean_force_and_diagnostics_the_loss_split(corner_node: Any) -> None:
    """``state.force`` is the corner's step-mean force F̄, not the reply's linearisation at v_k."""
    import math

    from regen_suspension.nodes._cdr import CornerStateCodec, decode_damper_force, encode_excitation
    from regen_suspension.studies.uncertainty import LOSS_SPLIT_KEYS

    node = corner_node
    states: list[bytes] = []
    diags: list[Any] = []
    node.pub_state.publish = states.append
    node.pub_state.get_subscription_count = lambda: 1  # a reader (the ECU): state is built for readers only
    node.pub_diag.publish = diags.append
    dt = 0.002
    for k in range(505):  # a 1.5 Hz sine of 0.3 m/s: up to 2.8 m/s² of stroke acceleration
        t = k * dt
        ns = round(t * 1e9)
        v = 0.3 * math.sin(2 * math.pi * 1.5 * t)
        a = 0.3 * 2 * math.pi * 1.5 * math.cos(2 * math.pi * 1.5 * t)
        x = -0.3 / (2 * math.pi * 1.5) * math.cos(2 * math.pi * 1.5 * t)
        raw = encode_excitation(ns // 1_000_000_000, ns % 1_000_000_000, "fl", 0, k, (dt, x, v, -a, 0.0, 0.0, 13.9))
        reply = node.lockstep(raw)
        assert reply is not None and decode_damper_force(reply)[4] == k
        if k == 504:  # the step ending at 1.01 s: the last state published is of this step
            out = node.unit.out
    codec = CornerStateCodec()
    values = codec.decode(states[-1])[6]
    assert values[codec.names.index("force")] == out.force_mean
    assert abs(out.force - out.force_mean) > 10.0  # the linearisation at v_k is another number
    kv = {x.key: x.value for x in diags[-1].status[0].values}
    assert all(k in kv for k in LOSS_SPLIT_KEYS), kv
    assert float(kv["loss_split_time_s"]) == pytest.approx(1.0, abs=dt)
    assert float(kv["loss_split_switching_J"]) > 0.0
