"""The road vehicle's side of ``lockstep_record`` (``up --bag``): its ClockRecords carry every excitation
it sent, as the bytes it published, with per-topic running counts, and the last record asks to be
acknowledged. Real rclpy node and a real subscriber in this test's DDS domain, no corner processes (the
corners are lost, fail-safe damping, the excitations still go out every step)."""

from __future__ import annotations

import struct
import time
from pathlib import Path
from typing import Any

import pytest


def test_records_carry_every_excitation_sent_with_running_counts(ros_domain: int, tmp_path: Path) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from regen_suspension import topics
    from regen_suspension.nodes._cdr import decode_excitation
    from regen_suspension.nodes.road_vehicle import RoadVehicleNode
    from regen_suspension_msgs.msg import ClockRecord

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    over = [
        Parameter("duration", value=0.1),
        Parameter("startup_timeout", value=0.3),
        Parameter("startup_battery_subscribers", value=0),
        Parameter("exit_on_complete", value=False),
        Parameter("summary_path", value=str(tmp_path / "summary.json")),
        Parameter("clock_record", value=True),
        Parameter("lockstep_record", value=True),
    ]
    node = RoadVehicleNode(context=ctx, parameter_overrides=over)
    got: list[Any] = []
    listener = rclpy.create_node("record_listener", context=ctx)
    listener.create_subscription(
        ClockRecord,
        f"/{topics.CLOCK_RECORD_BY_VEHICLE}",
        got.append,
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
    )
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(listener)
    try:
        end = time.monotonic() + 30.0
        while not (node.finished and got and got[-1].acknowledge) and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        assert node.finished, f"stuck at step {node.plant.k}"
    finally:
        ex.remove_node(node)
        ex.remove_node(listener)
        node.destroy_node()
        listener.destroy_node()
        rclpy.try_shutdown(context=ctx)
    n_corners = len(topics.CORNERS)
    assert got and got[-1].acknowledge and not any(r.acknowledge for r in got[:-1])  # the end waits for it
    counts = [0] * len(topics.record_topics())
    steps: list[list[int]] = [[] for _ in range(n_corners)]
    states: list[int] = []
    clock = 0
    for rec in got:
        assert rec.index == clock  # the /clock values, none missing
        clock += len(rec.clock_ns)
        assert list(rec.message_index) == counts  # how many of each topic the records before carried
        data = bytes(rec.message_data)
        assert sum(rec.message_size) == len(data) and len(rec.message_time_ns) == len(rec.message_topic)
        start = 0
        for t, size in zip(rec.message_topic, rec.message_size, strict=True):
            if topics.record_topics()[t] == topics.VEHICLE_STATE:  # its own /vehicle/state (100 Hz)
                (k,) = struct.unpack_from("<Q", data, start + 20)  # the step, after the stamp and frame_id
                states.append(k)
                counts[t] += 1
                start += size
                continue
            assert t < n_corners  # excitations only: no corner replied
            _s, _ns, frame_id, corner, step, *_ = decode_excitation(data[start : start + size])
            assert (frame_id, corner) == (topics.CORNERS[t], t)
            # the vehicle's topic numbers are the logger's (topics.lockstep_record_topics, ClockRecord.msg)
            assert topics.lockstep_record_topics()[t] == topics.corner_topic(frame_id, topics.EXCITATION)
            steps[t].append(step)
            counts[t] += 1
            start += size
    assert clock == node.plant.k + 1  # t_0 .. t_N
    assert all(s == list(range(node.plant.k)) for s in steps), steps  # every step's excitation, once
    every = round(1.0 / (100.0 * node.dt))  # the 100 Hz of /vehicle/state, by step count
    assert states == list(range(every, node.plant.k + 1, every)), states  # each state once, in order


def test_lockstep_record_without_clock_record_is_refused(ros_domain: int) -> None:
    import rclpy
    from rclpy.parameter import Parameter

    from regen_suspension.errors import UserError
    from regen_suspension.nodes.road_vehicle import RoadVehicleNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        with pytest.raises(UserError, match="parameter lockstep_record: needs clock_record"):
            RoadVehicleNode(context=ctx, parameter_overrides=[Parameter("lockstep_record", value=True)])
    finally:
        rclpy.try_shutdown(context=ctx)


def test_lockstep_record_topics_are_numbered_as_clock_record_msg_says() -> None:
    from regen_suspension import topics

    names = topics.lockstep_record_topics("/car1")
    assert names[0] == "/car1/fl/excitation" and names[3] == "/car1/rr/excitation"
    assert names[4] == "/car1/fl/damper_force" and names[7] == "/car1/rr/damper_force" and len(names) == 8
    carried = topics.record_topics("/car1")
    assert carried[:8] == names and carried[8:] == ("/car1/vehicle/state",)
