"""``bag_logger`` parameters: every bad value is refused with a reason naming it, before anything is created."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from test.robustness.conftest import isolated_env

BAD: list[tuple[str, Any]] = [
    ("discovery_period_s", 0.0),
    ("discovery_period_s", -1.0),
    ("discovery_period_s", math.nan),
    ("discovery_period_s", math.inf),
    ("discovery_period_s", 1e-9),
    ("discovery_period_s", "fast"),
    ("chunk_size_kb", -1),
    ("chunk_size_kb", 0),
    ("chunk_size_kb", 2.5),
    ("max_bag_size_mb", -1.0),
    ("max_bag_size_mb", math.nan),
    ("max_bag_duration_s", -5.0),
    ("max_bag_duration_s", math.inf),
    ("status_period_s", -1.0),
    ("status_period_s", 1e-6),
    ("queue_depth", -1),
    ("queue_depth", 0),
    ("include_hidden", "yes"),
    ("topics", "not-a-list"),
    ("lockstep_record", True),  # without clock_record: the records it would read are not asked for
]


@pytest.mark.parametrize(("name", "value"), BAD, ids=[f"{n}={v!r}" for n, v in BAD])
def test_bad_parameter_is_refused_before_the_bag_exists(ros: None, tmp_path: Path, name: str, value: Any) -> None:
    from rclpy.parameter import Parameter

    from regen_suspension.errors import UserError
    from regen_suspension.nodes.bag_logger import BagLoggerNode

    out = tmp_path / "bag"
    overrides = [Parameter("output", value=str(out)), Parameter(name, value=value)]
    with pytest.raises(UserError, match=f"parameter {name}:") as info:
        BagLoggerNode(parameter_overrides=overrides)
    assert "\n" not in str(info.value)
    assert not out.exists()


@pytest.mark.parametrize("where", ["proc", "file_parent", "non_empty", "empty_name"])
def test_unusable_output_is_refused_and_nothing_is_left(ros: None, tmp_path: Path, where: str) -> None:
    from rclpy.parameter import Parameter

    from regen_suspension.errors import UserError
    from regen_suspension.nodes.bag_logger import BagLoggerNode

    (tmp_path / "f").write_text("x")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    out = {"proc": "/proc/nope/bag", "file_parent": str(tmp_path / "f" / "bag"), "non_empty": str(tmp_path / "full")}
    with pytest.raises(UserError, match=r"output|bag directory"):
        BagLoggerNode(parameter_overrides=[Parameter("output", value=out.get(where, " "))])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f", "full"]


def test_good_parameters_are_accepted(ros: None, tmp_path: Path) -> None:
    from rclpy.parameter import Parameter

    from regen_suspension.nodes.bag_logger import BagLoggerNode

    node = BagLoggerNode(
        parameter_overrides=[
            Parameter("output", value=str(tmp_path / "bag")),
            Parameter("discovery_period_s", value=1),  # an integer for a double is fine
            Parameter("status_period_s", value=0.0),  # 0: off
            Parameter("queue_depth", value=1),
        ]
    )
    try:
        assert node.depth == 1
    finally:
        node.finish()
        node.destroy_node()
    assert (tmp_path / "bag" / "metadata.yaml").is_file()


def test_logger_process_exits_2_with_one_line(tmp_path: Path) -> None:
    """The console script: exit 2, one line naming the parameter, quickly (no busy loop), no directory."""
    out = tmp_path / "bag"
    t0 = time.monotonic()
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "regen_suspension.nodes.bag_logger",
            "--ros-args",
            "-p",
            "discovery_period_s:=0.0",
            "-p",
            f"output:={out}",
        ],
        env=isolated_env(tmp_path),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "discovery_period_s" in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert not out.exists()
    assert time.monotonic() - t0 < 30


def test_disk_full_while_recording_stops_with_one_error(
    ros: None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import errno

    from rclpy.parameter import Parameter

    from regen_suspension.bags.writer import BagWriter
    from regen_suspension.nodes.bag_logger import BagLoggerNode, _Sink

    node = BagLoggerNode(parameter_overrides=[Parameter("output", value=str(tmp_path / "bag"))])
    assert node.writer is not None
    node.writer.add_topic("/a", "std_msgs/msg/String")

    def full(self: BagWriter, *a: object, **k: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(BagWriter, "write", full)
    sink = _Sink(node, "/a")
    sink(b"\x00\x01\x00\x00\x01\x00\x00\x00\x00", {"received_timestamp": 1})
    assert node.writer is None and node.error is not None and "No space left" in node.error
    node.finish()
    node.destroy_node()


def test_disk_full_in_a_recording_pass_stops_with_one_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The same through the per-pass path (drain): the block write fails, recording stops.

    Its own context: the failure shuts the node's context down (the module's is gone after the test above).
    """
    import errno

    import rclpy
    from rclpy.parameter import Parameter

    from regen_suspension.bags.writer import BagWriter
    from regen_suspension.nodes.bag_logger import BagLoggerNode, _Sink

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx)
    node = BagLoggerNode(context=ctx, parameter_overrides=[Parameter("output", value=str(tmp_path / "bag"))])
    assert node.writer is not None
    node.writer.add_topic("/a", "std_msgs/msg/String")
    held = [(b"\x00\x01\x00\x00\x01\x00\x00\x00\x00", {"received_timestamp": i + 1}) for i in range(3)]

    def full(self: BagWriter, *a: object, **k: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(BagWriter, "write_batch", full)
    sink = _Sink(node, "/a")
    sink.take = lambda _type, _raw: held.pop(0) if held else None
    node.sinks["/a"] = sink
    node._drain_order = [sink]
    node.drain()
    assert node.writer is None and node.error is not None and "No space left" in node.error
    node.finish()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def test_clock_records_become_clock_messages_and_a_lost_record_is_counted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``clock_record``: the road vehicle's ClockRecords are written as /clock, value by value (its bytes
    rclpy's, its log time the time it was due); a record that never came counts its values as lost, and
    the recorded sim time the logger acknowledges is the latest value written."""
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock

    from regen_suspension import topics
    from regen_suspension.bags.drops import dropped_messages
    from regen_suspension.bags.reader import Bag
    from regen_suspension.nodes.bag_logger import BagLoggerNode, _ClockRecordSink
    from regen_suspension_msgs.msg import ClockRecord

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx)
    bag = tmp_path / "bag"
    node = BagLoggerNode(
        context=ctx, parameter_overrides=[Parameter("output", value=str(bag)), Parameter("clock_record", value=True)]
    )
    assert node.writer is not None and node.clock_record
    node.writer.add_topic(topics.CLOCK, "rosgraph_msgs/msg/Clock")
    dt, wall0 = 2_000_000, 1_798_000_000_000_000_000

    def record(index: int, n: int) -> ClockRecord:
        ks = range(index, index + n)
        return ClockRecord(index=index, clock_ns=[k * dt for k in ks], publish_time_ns=[wall0 + k * 1000 for k in ks])

    held: list[tuple[ClockRecord, dict[str, int]]] = [
        (record(0, 10), {}),
        (record(20, 10), {}),
    ]  # the record of values 10..19 was lost
    sink = _ClockRecordSink(node, topics.CLOCK)
    sink.take = lambda _type, _raw: held.pop(0) if held else None
    node.sinks[topics.CLOCK] = sink
    node._drain_order = [sink]
    node.drain()
    sink(record(30, 3), {})  # the subscription callback's path: the same write
    assert node._recorded_ns == 32 * dt
    node.finish()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    with Bag(bag) as b:
        got = [(t, deserialize_message(data, Clock).clock) for _, t, _, data in b.messages([topics.CLOCK])]
        assert (dropped_messages(b) or {}).get(topics.CLOCK) == 10
    want = [*range(0, 10), *range(20, 33)]
    assert [c.sec * 1_000_000_000 + c.nanosec for _, c in got] == [k * dt for k in want]
    assert [t for t, _ in got] == [wall0 + k * 1000 for k in want]


def test_lockstep_records_become_their_topics_messages_and_losses_are_counted_per_topic(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``lockstep_record``: the excitations and replies a ClockRecord carries are written as messages of
    their eight topics (the same bytes, the vehicle's send or receive time as log time), topics the
    logger was not told to record are left out, a topic is in the bag from its first carried message
    even before discovery saw it, and a lost record counts, per topic, the messages it carried."""
    import rclpy
    from rclpy.parameter import Parameter

    from regen_suspension import topics
    from regen_suspension.bags.drops import dropped_messages
    from regen_suspension.bags.reader import Bag
    from regen_suspension.nodes._cdr import encode_damper_force, encode_excitation
    from regen_suspension.nodes.bag_logger import BagLoggerNode, _ClockRecordSink
    from regen_suspension_msgs.msg import ClockRecord

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx)
    bag = tmp_path / "bag"
    left_out = topics.corner_topic("rr", topics.DAMPER_FORCE)
    overrides = [
        Parameter("output", value=str(bag)),
        Parameter("clock_record", value=True),
        Parameter("lockstep_record", value=True),
        Parameter("exclude", value=[left_out]),
    ]
    node = BagLoggerNode(context=ctx, parameter_overrides=overrides)
    assert node.writer is not None and node.lockstep_record
    node.writer.add_topic(topics.CLOCK, "rosgraph_msgs/msg/Clock")
    n_corners = len(topics.CORNERS)
    dt, wall0 = 2_000_000, 1_798_000_000_000_000_000
    sent: dict[str, list[tuple[int, bytes]]] = {t: [] for t in node.record_topics}
    counts = [0] * len(node.record_topics)  # the eight lockstep topics and /vehicle/state (none here)

    def message(t: int, k: int) -> bytes:
        c = topics.CORNERS[t % n_corners]
        sec, nsec = divmod(k * dt, 1_000_000_000)
        if t < n_corners:
            return encode_excitation(sec, nsec, c, t, k, (0.002, 0.01 * k, 0.1, 1.0, 0.5, 0.0, 13.9))
        return encode_damper_force(sec, nsec, c, t - n_corners, k, -100.0 * k, 1500.0, 20.0, 5.0, 2, False)

    def record(first: int, n: int) -> ClockRecord:
        """Steps first .. first+n-1: their /clock, four excitations each and the replies (fl's every other step)."""
        ks = range(first, first + n)
        msg = ClockRecord(index=first, clock_ns=[k * dt for k in ks], publish_time_ns=[wall0 + k * 1000 for k in ks])
        msg.message_index = list(counts)
        carried = [(t, k) for k in ks for t in range(2 * n_corners) if t != n_corners or k % 2 == 0]
        datas = [message(t, k) for t, k in carried]
        msg.message_topic = [t for t, _ in carried]
        msg.message_time_ns = [wall0 + k * 1000 + t for t, k in carried]
        msg.message_size = [len(d) for d in datas]
        msg.message_data = b"".join(datas)
        for (t, k), d in zip(carried, datas, strict=True):
            sent[node.record_topics[t]].append((wall0 + k * 1000 + t, d))
            counts[t] += 1
        return msg

    first, lost, last = record(0, 10), record(10, 10), record(20, 10)
    assert lost.index == 10
    # what the lost record carried of each topic (steps 10..19, stamped wall0 + k*1000 + t)
    lost_counts = {t: sum(1 for w, _ in sent[t] if wall0 + 10 * 1000 <= w < wall0 + 20 * 1000) for t in sent}
    held: list[tuple[ClockRecord, dict[str, int]]] = [(first, {}), (last, {})]
    sink = _ClockRecordSink(node, topics.CLOCK)
    sink.take = lambda _type, _raw: held.pop(0) if held else None
    node.sinks[topics.CLOCK] = sink
    node._drain_order = [sink]
    assert not set(node.record_topics) & set(node.sinks)  # no discovery yet: adopted on the first record
    node.drain()
    node.finish()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    with Bag(bag) as b:
        own = {"/rosout", "/parameter_events"}  # the logger's own node's, found by its first discovery
        lockstep = node.record_topics[: 2 * n_corners]  # the records here carry no /vehicle/state
        assert set(b.topics) - own == {topics.CLOCK, *lockstep} - {left_out}
        assert (
            b.topics[topics.corner_topic("fl", topics.EXCITATION)].type == "regen_suspension_msgs/msg/CornerExcitation"
        )
        assert b.topics[topics.corner_topic("fl", topics.DAMPER_FORCE)].type == "regen_suspension_msgs/msg/DamperForce"
        drops = dropped_messages(b) or {}
        for t in lockstep:
            if t == left_out:
                continue
            got = [(log, pub, data) for _, log, pub, data in b.messages([t])]
            want = [(w, d) for w, d in sent[t] if not wall0 + 10 * 1000 <= w < wall0 + 20 * 1000]
            assert [(log, data) for log, _, data in got] == want, t
            assert all(log == pub for log, pub, _ in got)
            assert drops.get(t) == lost_counts[t], (t, drops.get(t), lost_counts[t])
        assert drops.get(topics.CLOCK) == 10
    assert lost_counts[topics.corner_topic("fl", topics.DAMPER_FORCE)] == 5  # every other step
    assert lost_counts[topics.corner_topic("fr", topics.EXCITATION)] == 10


def test_a_clock_record_that_asks_is_acknowledged_at_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The road vehicle waits (the end of the run, back-pressure) and says so in its ClockRecord: the
    logger acknowledges what it wrote at the end of that pass, whatever ``ack_period_s``; records that do
    not ask are acknowledged only once the recorded /clock advanced ``ack_period_s``."""
    import rclpy
    from rclpy.parameter import Parameter

    from regen_suspension import topics
    from regen_suspension.nodes.bag_logger import BagLoggerNode, _ClockRecordSink
    from regen_suspension_msgs.msg import ClockRecord

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx)
    overrides = [
        Parameter("output", value=str(tmp_path / "bag")),
        Parameter("clock_record", value=True),
        Parameter("ack_period_s", value=1.0),
    ]
    node = BagLoggerNode(context=ctx, parameter_overrides=overrides)
    assert node.writer is not None
    node.writer.add_topic(topics.CLOCK, "rosgraph_msgs/msg/Clock")
    dt = 2_000_000
    acked: list[int] = []

    def ack() -> None:  # what BagLoggerNode.ack books, without publishing
        node.ack_requested = False
        acked.append(node._recorded_ns)

    node.ack = ack  # type: ignore[method-assign]
    held: list[tuple[ClockRecord, dict[str, int]]] = []
    sink = _ClockRecordSink(node, topics.CLOCK)
    sink.take = lambda _type, _raw: held.pop(0) if held else None
    node.sinks[topics.CLOCK] = sink
    node._drain_order = [sink]

    def record(first: int, n: int, acknowledge: bool) -> ClockRecord:
        ks = range(first, first + n)
        return ClockRecord(
            index=first, clock_ns=[k * dt for k in ks], publish_time_ns=[k for k in ks], acknowledge=acknowledge
        )

    held += [(record(0, 10, False), {}), (record(10, 10, False), {})]
    node.drain()
    assert acked == [19 * dt]  # the first values recorded: acknowledged at once (nothing acked before)
    node._acked_ns = 19 * dt
    held += [(record(20, 10, False), {})]
    node.drain()
    assert acked == [19 * dt]  # 20 ms of sim later: short of the 1-s ack period
    held += [(record(30, 3, True), {})]  # the run's last values: the vehicle waits for them
    node.drain()
    assert acked == [19 * dt, 32 * dt] and not node.ack_requested
    node.ack = BagLoggerNode.ack.__get__(node)  # type: ignore[method-assign]
    node.finish()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
