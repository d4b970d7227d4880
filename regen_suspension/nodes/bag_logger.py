"""``/bag_logger``: record topics to a rosbag2-compatible MCAP bag (thin rclpy adapter).

Subscribes raw (``raw=True``: the serialized CDR bytes as received, never
deserialized), discovers new topics periodically, adapts its QoS to what the
publishers offer (as ``ros2 bag record`` does) and hands the bytes to
:class:`regen_suspension.bags.writer.BagWriter`. Lost messages are detected
from DDS publication sequence numbers (:mod:`regen_suspension.bags.drops`),
logged while recording and written into ``metadata.yaml`` (``custom_data``).
SIGINT/SIGTERM finalise the bag. Runs on the EventsExecutor for throughput.

Unless ``FASTRTPS_DEFAULT_PROFILES_FILE`` is set, the logger process uses a Fast
DDS profile with a large shared-memory port queue (16384 messages, 32 MiB
segment; the default 512 hold 0.1 s of the vehicle's traffic): on a busy machine
it then rides out seconds without CPU instead of milliseconds. Measured at
10,000 msg/s under load: 0.1 % lost instead of 13 %.

Parameters (all read-only after start): ``output`` (bag directory), ``topics``
(record only these; empty = all), ``exclude`` (never these), ``include_hidden``,
``discovery_period_s``, ``max_bag_size_mb``, ``max_bag_duration_s``,
``chunk_size_kb``, ``queue_depth``, ``status_period_s``, ``ack_period_s``, ``clock_record``
(``up --bag``: /clock from the road vehicle's ClockRecords, a few values a message, instead of a
/clock subscription; :class:`_ClockRecordSink`), ``lockstep_record`` (``up --bag``, the corners in their
own processes or in the vehicle's: the four excitations, the four damper_force replies and
/vehicle/state from those records too, the same bytes, instead of nine subscriptions of their own),
``startup_topics`` and ``startup_wait_s`` (``up --bag``: the records, which the vehicle's first step
waits for, are subscribed only once the logger is matched with these topics' publishers, the corners'
state and the axles' power, at most ``startup_wait_s`` after the road vehicle's records appeared).

In a namespace (``-r __ns:=/car1``, ``up --namespace car1``) the logger records only
the topics under it: one vehicle of a graph that may hold several.

Back-pressure: the logger publishes ``~/recorded`` (rosgraph_msgs/Clock, reliable,
transient local) with the latest ``/clock`` it has written to the bag, whenever
that sim time has advanced by ``ack_period_s``. The road vehicle's
``recorder_window`` waits on it (``up --bag`` sets it): the publishers of the
vehicle then never run so far ahead that a history overflows, and the bag loses
nothing on a starved machine; the run only gets slower. Publishers the logger
cannot slow down still lose messages when it falls behind, and those losses
are counted exactly from the sequence numbers.
"""

from __future__ import annotations

import inspect
import math
import struct
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rosgraph_msgs.msg import Clock as ClockMsg

from regen_suspension import topics
from regen_suspension.bags.drops import IndexGapCounter, SequenceGapCounter
from regen_suspension.bags.msgdefs import MessageDefinitionError, import_message_type, message_definition
from regen_suspension.bags.selection import TopicSelection
from regen_suspension.bags.writer import INFINITE_DURATION, BagWriter
from regen_suspension.errors import UserError
from regen_suspension.nodes._cdr import encode_clock
from regen_suspension.topics import NODE_BAG_LOGGER
from regen_suspension_msgs.msg import ClockRecord

__all__ = [
    "BAG_LOGGER_PARAMETERS",
    "FASTDDS_PROFILE",
    "PASS_SIM_S",
    "POLL_PERIOD_MAX_S",
    "POLL_PERIOD_S",
    "ZSTD_LEVEL",
    "BagLoggerNode",
    "main",
    "qos_to_dict",
    "use_logger_dds_profile",
]

#: the logger's parameters (declared in ``BagLoggerNode.__init__``, which refuses any other name)
BAG_LOGGER_PARAMETERS: tuple[str, ...] = (
    "output",
    "topics",
    "exclude",
    "include_hidden",
    "discovery_period_s",
    "max_bag_size_mb",
    "max_bag_duration_s",
    "chunk_size_kb",
    "queue_depth",
    "status_period_s",
    "ack_period_s",
    "clock_record",
    "lockstep_record",
    "startup_topics",
    "startup_wait_s",
)

# Fast DDS participant profile of the logger process: shared memory with a deep port
# queue plus UDP (discovery, other hosts). Loaded through FASTRTPS_DEFAULT_PROFILES_FILE.
FASTDDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>bag_logger_shm</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
      <port_queue_capacity>16384</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>bag_logger_udp</transport_id>
      <type>UDPv4</type>
      <receiveBufferSize>8388608</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="bag_logger" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>bag_logger_shm</transport_id>
        <transport_id>bag_logger_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""


def use_logger_dds_profile() -> str | None:
    """Point Fast DDS at :data:`FASTDDS_PROFILE` (before ``rclpy.init``) unless a profile is configured.

    Returns the profile path in use, or None when the user's own profile is kept.
    """
    import hashlib
    import os
    import tempfile
    from pathlib import Path

    if os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE") or os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE"):
        return None
    digest = hashlib.sha256(FASTDDS_PROFILE.encode()).hexdigest()[:12]
    path = Path(tempfile.gettempdir()) / f"regen_suspension_bag_logger_{digest}.xml"
    if not path.is_file():
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(FASTDDS_PROFILE)
        os.replace(tmp, path)
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(path)
    return str(path)


_INF_NS = INFINITE_DURATION["sec"] * 1_000_000_000 + INFINITE_DURATION["nsec"]


def _duration_dict(d: Any) -> dict[str, int]:
    ns = int(getattr(d, "nanoseconds", 0))
    if ns <= 0 or ns >= _INF_NS:
        return dict(INFINITE_DURATION)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_to_dict(q: QoSProfile) -> dict[str, Any]:
    """An rclpy QoS profile in the rosbag2 v9 ``offered_qos_profiles`` form."""

    def name(policy: Any) -> str:
        return str(getattr(policy, "name", policy)).lower()

    return {
        "history": name(q.history),
        "depth": int(q.depth),
        "reliability": name(q.reliability),
        "durability": name(q.durability),
        "deadline": _duration_dict(q.deadline),
        "lifespan": _duration_dict(q.lifespan),
        "liveliness": name(q.liveliness),
        "liveliness_lease_duration": _duration_dict(q.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(q.avoid_ros_namespace_conventions),
    }


def _import_type(typename: str) -> Any:
    """The message class of a type seen on the graph, checked against the ament index before importing."""
    return import_message_type(typename)


class _Sink:
    """Subscription callback that receives (bytes, message info) and writes them.

    The signature has two parameters so rclpy delivers the message info; the
    EventsExecutor of rclpy 7.1 passes ``(msg, info)`` as one tuple, the other
    executors as two arguments: both are accepted.
    """

    __signature__ = inspect.Signature(
        [
            inspect.Parameter("msg", inspect.Parameter.POSITIONAL_ONLY),
            inspect.Parameter("info", inspect.Parameter.POSITIONAL_ONLY),
        ]
    )

    def __init__(self, node: BagLoggerNode, topic: str) -> None:
        self.node = node
        self.topic = topic
        self.gaps = SequenceGapCounter()
        self.publisher_count: Callable[[], int] = lambda: 1
        self.publishers = 1  # refreshed by the discovery timer
        self.count = 0
        self.is_clock = topic == node.clock_topic
        # set once subscribed: the subscription's take (rclpy's ``handle.take_message``) and message type
        self.take: Callable[[Any, bool], Any] | None = None
        self.msg_type: Any = None

    def __call__(self, *args: Any) -> None:
        data, info = args[0] if len(args) == 1 else args
        t = info.get("received_timestamp") or time.time_ns()
        writer = self.node.writer
        if writer is None:
            return
        lost = self.gaps.update(info.get("publication_sequence_number"), self.publishers)
        if lost:
            writer.note_dropped(self.topic, lost)
        try:
            writer.write(self.topic, t, data, info.get("source_timestamp") or 0)
        except OSError as exc:
            self.node.fail(exc)
            return
        self.count += 1
        if self.is_clock:
            self.node.recorded_clock(data)

    def drain(self, limit: int) -> int:
        """Take what the subscription holds (at most ``limit``) and write it as one block; returns how many."""
        take, msg_type = self.take, self.msg_type
        if take is None:
            return 0
        r = take(msg_type, True)
        if r is None:
            return 0
        taken = []
        while r is not None:
            taken.append(r)
            if len(taken) >= limit:
                break
            r = take(msg_type, True)
        writer = self.node.writer
        if writer is None:
            return 0
        now = time.time_ns()
        datas = [d for d, _ in taken]
        infos = [i for _, i in taken]
        log_times = [i.get("received_timestamp") or now for i in infos]
        pub_times = [i.get("source_timestamp") or 0 for i in infos]
        lost = self.gaps.update_many([i.get("publication_sequence_number") for i in infos], self.publishers)
        return self._commit(writer, datas, log_times, pub_times, lost)

    def _commit(
        self, writer: BagWriter, datas: list[bytes], log_times: list[int], pub_times: list[int], lost: int
    ) -> int:
        """Write one block of this topic's messages (``lost`` found missing before them); returns how many."""
        if lost:
            writer.note_dropped(self.topic, lost)
        try:
            writer.write_batch(self.topic, log_times, datas, pub_times)
        except OSError as exc:
            self.node.fail(exc)
            return 0
        self.count += len(datas)
        if self.is_clock:
            self.node.recorded_clocks(datas)
        return len(datas)


class _ClockRecordSink(_Sink):
    """``/clock`` from the road vehicle's ClockRecords (``clock_record``): each value one /clock message.

    The bytes are those of a /clock publication (:func:`~regen_suspension.nodes._cdr.encode_clock`), the
    log and publish time the system time at which the vehicle had it due; lost records are counted
    exactly from the records' running ``index``.
    """

    def __init__(self, node: BagLoggerNode, topic: str) -> None:
        super().__init__(node, topic)
        self.is_clock = True
        self.index_gaps = IndexGapCounter()
        # lockstep_record: the carried messages' losses per topic t (ClockRecord.msg), from message_index
        self.message_gaps = [IndexGapCounter() for _ in node.record_topics]

    def __call__(self, *args: Any) -> None:
        msg, _info = args[0] if len(args) == 1 else args
        self._write([msg])
        self.node.ack_if_due()

    def drain(self, limit: int) -> int:
        take = self.take
        if take is None:
            return 0
        taken: list[Any] = []
        while len(taken) < limit:
            r = take(ClockRecord, False)
            if r is None:
                break
            taken.append(r[0])
        return self._write(taken) if taken else 0

    def _write(self, records: Sequence[Any]) -> int:
        writer = self.node.writer
        if writer is None:
            return 0
        datas: list[bytes] = []
        times: list[int] = []
        lost = 0
        n_topics = len(self.message_gaps)
        carried: list[tuple[list[bytes], list[int]]] = [([], []) for _ in range(n_topics)]
        carried_lost = [0] * n_topics
        for rec in records:
            if rec.acknowledge:  # the vehicle waits for this record's acknowledgement (back-pressure, the end)
                self.node.ack_requested = True
            lost += self.index_gaps.update(int(rec.index), len(rec.clock_ns))
            datas += [encode_clock(int(ns)) for ns in rec.clock_ns]
            times += [int(t) for t in rec.publish_time_ns]
            if len(rec.message_index) == n_topics:  # lockstep messages carried (ClockRecord.msg)
                data = bytes(rec.message_data)
                counts = [0] * n_topics
                start = 0
                for t, size, stamp in zip(rec.message_topic, rec.message_size, rec.message_time_ns, strict=True):
                    end = start + size
                    box = carried[t]
                    box[0].append(data[start:end])
                    box[1].append(int(stamp))
                    counts[t] += 1
                    start = end
                for t, gaps in enumerate(self.message_gaps):
                    carried_lost[t] += gaps.update(int(rec.message_index[t]), counts[t])
        n = 0
        for t, (t_datas, t_times) in enumerate(carried):
            if not (t_datas or carried_lost[t]):
                continue
            sink = self.node.record_sink(t)
            if sink is None:  # a topic this logger does not record (topics/exclude)
                continue
            if t_datas:
                n += sink._commit(writer, t_datas, t_times, t_times, carried_lost[t])
                if self.node.writer is None:  # writing failed (node.fail): the bag is closed
                    return n
            else:
                writer.note_dropped(sink.topic, carried_lost[t])
        return n + self._commit(writer, datas, times, times, lost)


_TYPE_OF = {
    topics.EXCITATION: "regen_suspension_msgs/msg/CornerExcitation",
    topics.DAMPER_FORCE: "regen_suspension_msgs/msg/DamperForce",
    topics.VEHICLE_STATE: "regen_suspension_msgs/msg/VehicleState",
}
#: the message types of a ClockRecord's carried topics, by topic number t (topics.record_topics)
_RECORD_TYPES = tuple(_TYPE_OF[k] for k in topics.LOCKSTEP_RECORD_KINDS for _ in topics.CORNERS) + tuple(
    _TYPE_OF[t] for t in topics.VEHICLE_RECORD_TOPICS
)

_MIN_PERIOD_S = 0.01  # shorter timer periods only burn CPU (a 0 period would be a busy loop)


def _check_param(name: str, value: Any, default: Any) -> Any:
    """The parameter's value if it has the default's type (an integer is taken for a double)."""
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, int | float) and not isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, str):
        ok = isinstance(value, str)
    else:
        ok = isinstance(value, list | tuple) and all(isinstance(v, str) for v in value)
    if not ok:
        kind = {bool: "a bool", float: "a number", int: "an integer", str: "a string"}.get(type(default), "strings")
        raise UserError(f"parameter {name}: expected {kind}, got {value!r}")
    return value


def _check_range(name: str, value: float, lo: float, hi: float, *, zero_ok: bool = False) -> None:
    if not (math.isfinite(value) and lo <= value <= hi):
        extra = " (or 0: off)" if zero_ok else ""
        raise UserError(f"parameter {name}: must be in [{lo:g}, {hi:g}]{extra}, got {value!r}")


#: zstd level of the chunks: level 1 compresses a 1 MiB chunk of the vehicle's topics in ~2.1 ms
#: instead of ~3.2 ms at 3 (ratio 1.80 instead of 1.84)
ZSTD_LEVEL = 1

#: wall period of the logger's topic discovery until it subscribes to the vehicle's records [s]
STARTUP_DISCOVERY_S = 0.02
#: wall period of the timer that may start a pass taking every recorded subscription's messages [s]
POLL_PERIOD_S = 0.005
#: longest wall time between two passes [s] (the subscriptions hold 1000 messages a topic)
POLL_PERIOD_MAX_S = 0.02
#: sim time a pass aims to cover at the speed the recorded /clock advances [s]: a fifth of
#: ``up``'s ``recorder_window`` (0.1 s), half an ``ack_period_s``
PASS_SIM_S = 0.02


class BagLoggerNode(Node):
    """Records every (or every configured) topic to an MCAP bag directory.

    The recorded topics' subscriptions are not dispatched by the executor one message
    at a time: a steady timer (:data:`POLL_PERIOD_S`, passes paced by :meth:`poll`) takes
    what each one holds and writes it as one block (:meth:`drain`), ``/clock`` last, then
    acknowledges the recorded sim time on ``~/recorded``. The subscriptions stay this node's (the graph
    shows them as before); :attr:`subscriptions` only hides them from executors.
    """

    def __init__(self, **kwargs: Any) -> None:
        self._polled: set[int] = set()  # id() of the recorded subscriptions, taken by drain()
        super().__init__(NODE_BAG_LOGGER, **kwargs)

        def param(name: str, default: Any, text: str) -> Any:
            if name not in BAG_LOGGER_PARAMETERS:
                raise AssertionError(f"bag_logger: parameter {name!r} missing from BAG_LOGGER_PARAMETERS")
            d = ParameterDescriptor(description=text, read_only=True, dynamic_typing=True)
            value = self.declare_parameter(name, default, d).value
            return _check_param(name, value, default)

        stamp = time.strftime("%Y_%m_%d-%H_%M_%S")
        self.output = str(param("output", f"rosbag2_{stamp}", "bag directory to create (must not exist)"))
        if not self.output.strip():
            raise UserError("parameter output: must be a directory path, got ''")
        only = param("topics", [""], "record only these topics (empty: all)")
        exclude = param("exclude", [""], "never record these topics")
        hidden = param("include_hidden", False, "also record hidden topics (/_...)")
        # one rule with up --bag's start gate and back-pressure (bringup.recording_gates)
        self.selection = TopicSelection.from_parameters(
            {"topics": only, "exclude": exclude, "include_hidden": hidden}, self.get_namespace()
        )
        period = float(param("discovery_period_s", 0.25, "topic discovery period [s]"))
        max_mb = float(param("max_bag_size_mb", 0.0, "split into a new .mcap at this size [MB] (0: never)"))
        max_s = float(param("max_bag_duration_s", 0.0, "split into a new .mcap after this long [s] (0: never)"))
        chunk_kb = int(param("chunk_size_kb", 1024, "uncompressed MCAP chunk size [KiB]"))
        self.depth = int(param("queue_depth", 1000, "subscription history depth [messages]"))
        status = float(param("status_period_s", 5.0, "period of the drop check and status log [s] (0: off)"))
        ack = float(
            param(
                "ack_period_s",
                0.04,
                "publish ~/recorded each time the recorded /clock advanced this much [s] (and at once when "
                "the road vehicle's ClockRecord asks: it waits)",
            )
        )
        _check_range("discovery_period_s", period, _MIN_PERIOD_S, 3600.0)
        _check_range("max_bag_size_mb", max_mb, 0.0, 1e9)
        _check_range("max_bag_duration_s", max_s, 0.0, 1e9)
        _check_range("chunk_size_kb", chunk_kb, 1, 256 * 1024)
        _check_range("queue_depth", self.depth, 1, 1_000_000)
        if status != 0.0:
            _check_range("status_period_s", status, _MIN_PERIOD_S, 86400.0, zero_ok=True)
        _check_range("ack_period_s", ack, 1e-6, 3600.0)
        self.ack_period_ns = round(ack * 1e9)
        self.clock_record = bool(
            param("clock_record", False, "take /clock from the road vehicle's ~/_clock_record (up --bag sets it)")
        )
        self.lockstep_record = bool(
            param(
                "lockstep_record",
                False,
                "take the excitations and damper_force replies from the road vehicle's records too "
                "(needs clock_record; up --bag sets it)",
            )
        )
        if self.lockstep_record and not self.clock_record:
            raise UserError("parameter lockstep_record: needs clock_record true")
        waited = param(
            "startup_topics",
            [""],
            "with clock_record: subscribe to the road vehicle's records (its first step waits for that) only once "
            "matched with the publishers of these topics, so the bag has them from step 0 (up --bag sets the "
            "corners' state and the axles' power)",
        )
        self.startup_topics = tuple(self.resolve_topic_name(str(t)) for t in waited if str(t).strip())
        self.startup_wait_s = float(
            param(
                "startup_wait_s",
                10.0,
                "wall time to wait for the startup_topics' publishers, from the road vehicle's appearance, before "
                "recording without them [s]",
            )
        )
        _check_range("startup_wait_s", self.startup_wait_s, 0.0, 3600.0)
        self._records_seen_s: float | None = None  # monotonic time the vehicle's records were first seen

        self.writer: BagWriter | None = BagWriter(
            self.output,
            max_bytes=int(max_mb * 1e6),
            max_duration_s=max_s,
            chunk_size=chunk_kb * 1024,
            zstd_level=ZSTD_LEVEL,
            custom_data={"recorder": "regen_suspension bag_logger"},
        )
        self.error: str | None = None
        self.sinks: dict[str, _Sink] = {}
        self._drain_order: list[_Sink] = []  # /clock last: its ack follows the other topics' messages
        self._skipped: set[str] = set()
        self._reported_drops = 0
        self._t0 = time.monotonic()
        # back-pressure (module docstring): the latest /clock of this namespace's vehicle written to the bag
        self.clock_topic = topics.in_namespace(self.get_namespace(), topics.CLOCK)
        self.recorded_topic = self.resolve_topic_name(f"~/{topics.RECORDED}")
        self.clock_record_topic = self.resolve_topic_name(topics.CLOCK_RECORD_BY_VEHICLE)
        # topic t of a ClockRecord's carried messages (ClockRecord.msg): excitations, replies, /vehicle/state
        ns = self.get_namespace()
        self.record_topics = topics.record_topics(ns)
        self._recorded_ns = -1
        self._acked_ns = -(2**62)
        self.ack_requested = False  # a ClockRecord asked for an acknowledgement (the vehicle waits)
        # pass pacing (:meth:`poll`): the wall time of the next pass, the last pass and its recorded /clock
        self._next_pass_ns = 0
        self._pass_wall_ns = time.monotonic_ns()
        self._pass_recorded_ns = -1
        self._pass_rate = 0.0
        self._ack_msg = ClockMsg()
        self.pub_recorded = self.create_publisher(
            ClockMsg,
            self.recorded_topic,
            QoSProfile(
                depth=1,
                history=HistoryPolicy.KEEP_LAST,
                reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL,
            ),
        )
        # wall-clock timers: with use_sim_time (the bring-up's /** section) a ROS-time timer would not
        # fire before the first /clock, and the vehicle sends none before the logger has subscribed
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(period, self.discover, clock=steady)
        # until the vehicle's records are subscribed (its first step waits for that), discovery at a short
        # period: the gate opens as soon as the startup topics' publishers are matched
        self._startup_timer = (
            self.create_timer(STARTUP_DISCOVERY_S, self._discover_until_recording, clock=steady)
            if self.clock_record and period > STARTUP_DISCOVERY_S
            else None
        )
        self.create_timer(POLL_PERIOD_S, self.poll, clock=steady)
        if status > 0:
            self.create_timer(status, self.status, clock=steady)
        self.discover()
        self.get_logger().info(f"recording to {self.output}")
        print(f"bag_logger: recording to {self.output}", flush=True)

    @property
    def subscriptions(self) -> Iterator[Subscription]:
        """This node's subscriptions an executor dispatches: all but the recorded topics' (see :meth:`drain`)."""
        polled = self._polled
        return (sub for sub in super().subscriptions if id(sub) not in polled)

    # -- recording ---------------------------------------------------------------
    def poll(self) -> int:
        """The timer's call (every :data:`POLL_PERIOD_S`): a :meth:`drain` pass when one is due; returns how many.

        Passes are paced by the speed of the recorded ``/clock``: each covers about
        :data:`PASS_SIM_S` of sim time (every timer call above ~2.9x real time, every second
        one from ~1.3x, every fourth at real time and below), at most :data:`POLL_PERIOD_MAX_S`
        apart (also without ``/clock``); a pass that finds the clock slower halves the speed
        used at most, so one slow moment does not hold a fast vehicle. At 2.7x real time a pass then takes ~13 steps'
        messages instead of ~7: fewer takes that find nothing, fewer acks (at most one a
        pass), less overhead per pass; the vehicle, at most ``recorder_window`` (0.1 s sim)
        ahead, does not wait for passes that cover 0.02-0.03 s.
        """
        now = time.monotonic_ns()
        if now < self._next_pass_ns:
            return 0
        n = self.drain()
        recorded, wall = self._recorded_ns, now - self._pass_wall_ns
        # the speed of the recorded /clock (sim s per wall s); one slow pass (a vehicle held or
        # busy for a moment) halves it at most, so that the next passes do not fall far behind
        rate = 0.5 * self._pass_rate
        if self._pass_recorded_ns >= 0 and recorded > self._pass_recorded_ns and wall > 0:
            rate = max(rate, (recorded - self._pass_recorded_ns) / wall)
        self._pass_rate = rate
        if rate > 0.0:
            interval = min(POLL_PERIOD_MAX_S, PASS_SIM_S / rate)
        else:  # no speed known yet: as often as the timer runs once /clock is recorded (a run starting)
            interval = POLL_PERIOD_S if recorded >= 0 else POLL_PERIOD_MAX_S
        self._pass_recorded_ns, self._pass_wall_ns = recorded, now
        # the timer runs every POLL_PERIOD_S: a pass due within half of it runs at the next call
        self._next_pass_ns = now + round(interval * 1e9) - round(POLL_PERIOD_S * 0.5e9)
        return n

    def drain(self) -> int:
        """Take and write every message the recorded subscriptions hold; returns how many.

        One pass when :meth:`poll` finds one due (and a last one in :meth:`finish`): each
        subscription's messages as one block (at most ``queue_depth`` of a topic a pass),
        ``/clock`` last, then ``~/recorded`` if the recorded sim time advanced ``ack_period_s``.
        """
        n = 0
        depth = self.depth
        for sink in self._drain_order:
            if self.writer is None:
                break
            n += sink.drain(depth)
        self.ack_if_due()
        return n

    # -- back-pressure -----------------------------------------------------------
    def recorded_clock(self, data: bytes) -> None:
        """A /clock message is in the bag: publish ``~/recorded`` once it advanced ``ack_period_s``."""
        self.recorded_clocks((data,))
        self.ack_if_due()

    def recorded_clocks(self, datas: Sequence[bytes]) -> None:
        """These /clock messages are in the bag: the latest recorded sim time (acknowledged by :meth:`drain`)."""
        latest = self._recorded_ns
        for data in datas:
            if len(data) < 12:
                continue
            # CDR: 4-byte encapsulation header, then builtin_interfaces/Time (int32 sec, uint32 nanosec)
            sec, nsec = struct.unpack_from("<iI" if data[1] else ">iI", data, 4)
            ns = sec * 1_000_000_000 + nsec
            if ns > latest:
                latest = ns
        self._recorded_ns = latest

    def ack_if_due(self) -> None:
        """:meth:`ack` once the recorded /clock advanced ``ack_period_s``, or at once when a ClockRecord
        asked for it (the vehicle waits: back-pressure, the end of the run)."""
        if self.ack_requested or self._recorded_ns - self._acked_ns >= self.ack_period_ns:
            self.ack()

    def ack(self) -> None:
        """Publish the latest recorded /clock on ``~/recorded`` (also at the end: nothing left waiting)."""
        self.ack_requested = False
        if self._recorded_ns < 0:
            return
        self._acked_ns = self._recorded_ns
        self._ack_msg.clock.sec, self._ack_msg.clock.nanosec = divmod(self._recorded_ns, 1_000_000_000)
        try:
            self.pub_recorded.publish(self._ack_msg)
        except Exception as exc:  # a publisher whose context shut down
            from regen_suspension.nodes._runtime import is_shutdown_error

            if not is_shutdown_error(exc):
                raise

    # -- discovery -------------------------------------------------------------
    def _wanted(self, topic: str) -> bool:
        if topic in self.sinks or topic in self._skipped:
            return False
        if topic in (self.recorded_topic, self.clock_record_topic):
            return False  # the logger's own progress and the vehicle's /clock for it, not the graph's data
        return self.selection.records(topic)

    def _qos_for(self, topic: str) -> tuple[QoSProfile, list[dict[str, Any]]]:
        infos = self.get_publishers_info_by_topic(topic)
        offered = [i.qos_profile for i in infos]
        reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
        latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self.depth,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        return qos, [qos_to_dict(q) for q in offered]

    def _discover_until_recording(self) -> None:
        if self.clock_topic in self.sinks or self.writer is None:
            if self._startup_timer is not None:
                self._startup_timer.cancel()
                self.destroy_timer(self._startup_timer)
                self._startup_timer = None
            return
        self.discover()

    def _startup_missing(self) -> list[str]:
        """The startup topics the logger records whose publishers it is not matched with yet."""
        return [
            t
            for t in self.startup_topics
            if self.selection.records(t) and not (t in self.sinks and self.sinks[t].publisher_count() > 0)
        ]

    def discover(self) -> None:
        """Subscribe to topics that appeared since the last call; refresh publisher counts."""
        if self.writer is None:
            return
        if self._recorded_ns > self._acked_ns:
            self.ack()  # the last /clock of a run, short of a full ack period
        for sink in self.sinks.values():
            sink.publishers = max(1, sink.publisher_count())
        for topic, types in self.get_topic_names_and_types():
            if not self._wanted(topic):
                continue
            if len(types) != 1:
                self.get_logger().warning(f"skipping {topic}: several types {types}")
                self._skipped.add(topic)
                continue
            typename = types[0]
            if not self.get_publishers_info_by_topic(topic):
                continue  # only subscribers so far; come back when a publisher exists
            try:
                msg_type = _import_type(typename)
                definition = message_definition(typename)
            except (ImportError, AttributeError, ValueError, MessageDefinitionError) as exc:
                self.get_logger().warning(f"skipping {topic} ({typename}): {exc}")
                self._skipped.add(topic)
                continue
            qos, offered = self._qos_for(topic)
            if self.clock_record and topic == self.clock_topic:
                # /clock from the road vehicle's records (module docstring): no /clock subscription
                if self.count_publishers(self.clock_record_topic) == 0:
                    continue  # come back when the vehicle's record publisher is discovered
                missing = self._startup_missing()
                if missing:
                    if self._records_seen_s is None:  # the wait runs from the vehicle's appearance
                        self._records_seen_s = time.monotonic()
                    if time.monotonic() - self._records_seen_s < self.startup_wait_s:
                        continue  # the first step waits for this subscription: not before they are matched
                    self.get_logger().warning(
                        f"recording without the start of {', '.join(missing)}: no publisher matched within "
                        f"startup_wait_s ({self.startup_wait_s:g} s) of the road vehicle's"
                    )
                self.writer.add_topic(topic, typename, offered or None, definition=definition)
                sink = _ClockRecordSink(self, topic)
                sub = self.create_subscription(ClockRecord, self.clock_record_topic, sink, qos)
                self._polled.add(id(sub))
                sink.take = sub.handle.take_message
                sink.msg_type = ClockRecord
                sink.publisher_count = sub.get_publisher_count
                self.sinks[topic] = sink
                self._drain_order = sorted(self.sinks.values(), key=lambda k: k.is_clock)
                self.get_logger().debug(f"recording {topic} from {self.clock_record_topic}")
                continue
            if self.lockstep_record and topic in self.record_topics:
                # written from the vehicle's records (_ClockRecordSink): no subscription of its own
                self._adopt(topic, typename, offered, definition)
                continue
            self.writer.add_topic(topic, typename, offered or None, definition=definition)
            sink = _Sink(self, topic)
            sub = self.create_subscription(msg_type, topic, sink, qos, raw=True)
            self._polled.add(id(sub))
            sink.take = sub.handle.take_message
            sink.msg_type = msg_type
            sink.publisher_count = sub.get_publisher_count
            sink.publishers = max(1, sub.get_publisher_count())
            self.sinks[topic] = sink
            self._drain_order = sorted(self.sinks.values(), key=lambda k: k.is_clock)
            self.get_logger().debug(f"recording {topic} ({typename})")

    def _adopt(self, topic: str, typename: str, offered: list[dict[str, Any]], definition: tuple[str, str]) -> _Sink:
        """A topic whose messages come in the vehicle's records (``lockstep_record``): in the bag, no subscription."""
        assert self.writer is not None
        self.writer.add_topic(topic, typename, offered or None, definition=definition)
        sink = _Sink(self, topic)  # take None: drain() finds nothing; _ClockRecordSink commits its messages
        self.sinks[topic] = sink
        self._drain_order = sorted(self.sinks.values(), key=lambda k: k.is_clock)
        self.get_logger().debug(f"recording {topic} from {self.clock_record_topic}")
        return sink

    def record_sink(self, t: int) -> _Sink | None:
        """The sink of topic t of the vehicle's records (adopted now if discovery has not seen it yet);
        None when this logger does not record it (``topics``/``exclude``)."""
        topic = self.record_topics[t]
        sink = self.sinks.get(topic)
        if sink is not None or self.writer is None or not self.selection.records(topic):
            return sink
        typename = _RECORD_TYPES[t]
        _qos, offered = self._qos_for(topic)
        return self._adopt(topic, typename, offered, message_definition(typename))

    def status(self) -> None:
        """Log new drops (warning) and the running totals (debug)."""
        if self.writer is None:
            return
        drops = self.writer.dropped
        total = sum(drops.values())
        if total > self._reported_drops:
            self.get_logger().warning(f"{total - self._reported_drops} messages lost since the last check: {drops}")
            self._reported_drops = total
        try:
            self.writer.flush()
        except OSError as exc:
            self.fail(exc)
            return
        n = sum(s.count for s in self.sinks.values())
        self.get_logger().debug(f"{n} messages on {len(self.sinks)} topics in {time.monotonic() - self._t0:.1f} s")

    def fail(self, exc: OSError) -> None:
        """Writing failed (disk full, medium gone): stop recording, say so in one line, shut down."""
        if self.error is None:
            self.error = f"writing {self.output} failed: {exc.strerror or exc}; recording stopped"
            self.get_logger().error(self.error)
        writer, self.writer = self.writer, None
        if writer is not None:
            try:
                writer.close()
            except OSError:
                writer.abort()
        rclpy.try_shutdown(context=self.context)

    def finish(self) -> dict[str, Any]:
        """Record what the subscriptions still hold, finalise the bag (idempotent); returns its metadata."""
        if self.writer is not None and self.context.ok():
            try:
                self.drain()
            except Exception as exc:  # a subscription whose context went away: the bag is closed anyway
                from regen_suspension.nodes._runtime import is_shutdown_error

                if not is_shutdown_error(exc):
                    raise
        writer, self.writer = self.writer, None
        if writer is None:
            return {}
        try:
            info = writer.close()
        except OSError as exc:
            self.error = self.error or f"writing {self.output} failed: {exc.strerror or exc}"
            writer.abort()
            return {}
        drops = writer.dropped
        summary = (
            f"bag_logger: wrote {info['message_count']} messages on {len(writer.topics)} topics "
            f"to {writer.directory} ({len(writer.files)} file(s)); "
            + (f"LOST {sum(drops.values())} messages: {drops}" if drops else "no messages lost")
        )
        print(summary, flush=True)
        return info


def main(args: list[str] | None = None) -> int:
    """Console script ``bag_logger``: record until SIGINT/SIGTERM.

    The signals only end the loop (rclpy's own handler would shut the context down at
    once): :meth:`BagLoggerNode.finish` then takes what the subscriptions still hold
    before it closes the bag.
    """
    import faulthandler
    import signal

    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions
    from rclpy.task import Future

    from regen_suspension.nodes._runtime import release_executor, shutdown_watchdog

    use_logger_dds_profile()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: stop.append(signum))
    faulthandler.register(signal.SIGUSR1, all_threads=True)  # the stacks into the log (as init_ros)
    node: BagLoggerNode | None = None
    executor: Any = None
    try:
        node = BagLoggerNode()
        executor = EventsExecutor()
        executor.add_node(node)
        never = Future()
        try:
            # EventsExecutor.spin() of rclpy 7.1 does not return on shutdown: spin in slices
            # (the callbacks run inside, none returns to this loop) and look at the flags between
            while not stop and rclpy.ok():
                executor.spin_until_future_complete(never, timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
    except UserError as exc:
        print(f"bag_logger: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.finish()
        with shutdown_watchdog():  # the bag is closed: taking the node down may not hang the process
            if node is not None:
                if executor is not None:
                    release_executor(executor, [node])
                node.destroy_node()
            rclpy.try_shutdown()
    if node is not None and node.error:
        print(f"bag_logger: error: {node.error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":  # pragma: no cover
    from regen_suspension.nodes._runtime import exit_process

    exit_process(main())  # without the interpreter's slow finalisation (up starts the nodes so)
