"""``/bag_player``: republish a bag with its recorded timing (thin rclpy adapter).

Publishes the recorded CDR bytes as they are (``publish(bytes)``), on publishers
of the recorded types with the recorded QoS (reliability, durability, depth),
at the due times of :func:`regen_suspension.bags.replay.replay_schedule`. With
``clock_hz`` > 0 it also publishes ``/clock`` at that rate (the recorded
``/clock`` topic is then not replayed) with the bag's sim time — the last
``/clock`` recorded by then (:func:`regen_suspension.bags.replay.sim_clock`)
— or, for a bag without ``/clock``, the log time (as ``ros2 bag play --clock``), so
nodes on ``use_sim_time`` follow the recording on its own time base: a recorded road run drives live corner controllers running another
damping law, hardware-in-the-loop style.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import Any

import yaml
from rclpy import ok as rclpy_ok
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from regen_suspension.bags.msgdefs import MessageDefinitionError, import_message_type
from regen_suspension.bags.reader import Bag, BagError
from regen_suspension.bags.replay import replay_schedule, replay_topics, sim_clock
from regen_suspension.topics import CLOCK

__all__ = ["BagPlayerNode"]

_SPIN_S = 0.0004  # busy-wait the last fraction of a millisecond for timing precision
_SLICE_S = 0.1  # longest sleep between checks of ok() (signals stop playback within this)
_CLOCK_MAX_NS = (2**31 - 1) * 1_000_000_000  # builtin_interfaces/Time.sec is an int32


def _qos(text: str) -> QoSProfile:
    try:
        profiles = yaml.safe_load(text) or []
    except yaml.YAMLError:
        profiles = []
    p = profiles[0] if profiles and isinstance(profiles[0], dict) else {}
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(int(p.get("depth", 10) or 10), 10),
        reliability=ReliabilityPolicy.BEST_EFFORT
        if p.get("reliability") == "best_effort"
        else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if p.get("durability") == "transient_local"
        else DurabilityPolicy.VOLATILE,
    )


class BagPlayerNode(Node):
    """Publishes a bag's messages; :meth:`play` runs the playback loop.

    ``topics``/``exclude`` choose what it publishes as :func:`regen_suspension.bags.replay.replay_topics`
    does (without ``topics``: the whole bag but ``/parameter_events`` and ``/rosout``).
    """

    def __init__(
        self,
        bag: Bag,
        topics: Iterable[str] | None = None,
        *,
        exclude: Iterable[str] = (),
        clock_hz: float = 0.0,
    ) -> None:
        super().__init__("bag_player")
        self.bag = bag
        chosen = replay_topics(bag.topics, list(topics) if topics else None, exclude=list(exclude), clock=clock_hz > 0)
        self.topics = list(chosen.topics)
        #: topics of the bag left out because they are the graph's own event streams (not named)
        self.left_out = chosen.left_out
        self.clock_hz = clock_hz
        self.pubs: dict[str, Any] = {}
        for name in self.topics:
            info = bag.topic(name)
            try:
                # checked against the installed interface packages before anything is imported
                cls = import_message_type(info.type)
            except MessageDefinitionError as exc:
                raise BagError(f"{name}: cannot replay it: {exc}") from None
            self.pubs[name] = self.create_publisher(cls, name, _qos(info.qos))
        self.sim_clock = sim_clock(bag) if clock_hz > 0 else None
        if clock_hz > 0 and self.sim_clock is None and bag.end_ns > _CLOCK_MAX_NS:
            raise BagError(
                f"--clock: the bag's log times reach {bag.end_ns} ns (after 2038), beyond what /clock "
                "(int32 seconds) can carry; replay without --clock"
            )
        self.clock_pub = self.create_publisher(Clock, CLOCK, 10) if clock_hz > 0 else None
        self.published = 0

    def wait_for_subscribers(self, timeout_s: float) -> bool:
        """Wait until every publisher (``/clock`` included) is matched (or the timeout passes)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and rclpy_ok():
            pubs = [*self.pubs.values(), *([self.clock_pub] if self.clock_pub is not None else [])]
            if all(p.get_subscription_count() > 0 for p in pubs):
                return True
            time.sleep(0.01)
        return False

    def _publish_clock(self, bag_ns: int) -> None:
        assert self.clock_pub is not None
        msg = Clock()
        bag_ns = min(max(bag_ns, 0), _CLOCK_MAX_NS)
        msg.clock.sec = bag_ns // 1_000_000_000
        msg.clock.nanosec = bag_ns % 1_000_000_000
        self.clock_pub.publish(msg)

    def play(
        self, *, rate: float = 1.0, loop: bool = False, max_loops: int | None = None, ok: Any = lambda: True
    ) -> int:
        """Publish until the end (or forever with ``loop``) or until ``ok()`` turns false.

        ``ok`` is checked before every message and at least every 0.1 s while waiting,
        so SIGINT/SIGTERM (which shut the rclpy context down) stop playback at once,
        also in a long gap between messages. Returns messages published.
        """
        start = time.perf_counter()
        clock_period = 1.0 / self.clock_hz if self.clock_hz > 0 else float("inf")
        next_clock = 0.0 if self.clock_pub is not None else float("inf")
        t0_ns = self.bag.start_ns
        for item in replay_schedule(self.bag, self.topics, rate=rate, loop=loop, max_loops=max_loops):
            while True:
                now = time.perf_counter() - start
                if self.clock_pub is not None and next_clock <= min(now, item.due_s):
                    bag_ns = t0_ns + int(next_clock * rate * 1e9)
                    self._publish_clock(self.sim_clock(bag_ns) if self.sim_clock is not None else bag_ns)
                    next_clock += clock_period
                    continue
                wait = min(item.due_s, next_clock) - now
                if wait <= 0:
                    break
                if wait > _SPIN_S:
                    time.sleep(min(wait - _SPIN_S, _SLICE_S))
                if not ok():
                    return self.published
            if not ok():
                return self.published
            self.pubs[item.topic].publish(item.data)
            self.published += 1
        return self.published
