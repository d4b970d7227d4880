"""Replay timing (pure): when each recorded message is due again, at a rate, optionally looping.

The rclpy side (publishers, /clock) is :mod:`regen_suspension.nodes.bag_player`;
this module only turns a bag's log times into wall-clock offsets so the timing
logic is testable without ROS.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from regen_suspension.bags.reader import Bag, BagError
from regen_suspension.topics import CLOCK, PARAMETER_EVENTS, ROSOUT

__all__ = ["NOT_REPLAYED_BY_DEFAULT", "ReplayItem", "ReplayTopics", "replay_schedule", "replay_topics", "sim_clock"]

#: topics a replay of the whole bag leaves out unless they are named with ``--topics``: the graph's own
#: event streams. Republished, a recorded parameter change would reach the live nodes' parameter
#: caches (the dashboard, ``up``'s monitor, a user's ``ParameterEventHandler``) as a change made now,
#: and recorded log lines would mix with the live ones under their old nodes' names.
NOT_REPLAYED_BY_DEFAULT: tuple[str, ...] = (PARAMETER_EVENTS, ROSOUT)


class ReplayTopics(NamedTuple):
    """What a replay publishes (``topics``, sorted) and what of the bag it leaves out by default (``left_out``)."""

    topics: tuple[str, ...]
    left_out: tuple[str, ...]


def replay_topics(
    bag_topics: Iterable[str],
    only: Sequence[str] | None = None,
    *,
    exclude: Sequence[str] = (),
    clock: bool = False,
) -> ReplayTopics:
    """The topics a replay publishes: ``only`` if given (each must be in the bag), else every topic of the
    bag but :data:`NOT_REPLAYED_BY_DEFAULT`; never those of ``exclude`` (each must be in the bag); never
    the recorded ``/clock`` when the player publishes its own (``clock``).

    Raises BagError naming the option and the topic for a topic the bag does not hold.
    """
    present = set(bag_topics)
    for option, names in (("--topics", only or ()), ("--exclude", exclude)):
        for t in names:
            if t not in present:
                raise BagError(f"{option}: the bag has no topic {t!r} (it has {', '.join(sorted(present))})")
    if only:
        chosen = set(only)
        left_out: tuple[str, ...] = ()
    else:
        left_out = tuple(t for t in NOT_REPLAYED_BY_DEFAULT if t in present and t not in exclude)
        chosen = present - set(left_out)
    chosen -= set(exclude)
    if clock:
        chosen.discard(CLOCK)
    return ReplayTopics(tuple(sorted(chosen)), left_out)


def sim_clock(bag: Bag) -> Callable[[int], int] | None:
    """Bag (log) time [ns] -> the recorded sim time [ns], from the bag's ``/clock``; None without one.

    What ``replay --clock`` publishes: the last ``/clock`` recorded at or before that log time
    (what a subscriber saw then; the sim time before the first one is that first value).
    """
    if CLOCK not in bag.topics or bag.topics[CLOCK].count == 0:
        return None
    d = bag.read_fields(CLOCK, ["clock.sec", "clock.nanosec"])
    log = np.asarray(d["log_time"], dtype=np.int64)
    sim = np.asarray(d["clock.sec"], dtype=np.int64) * 1_000_000_000 + np.asarray(d["clock.nanosec"], dtype=np.int64)
    # monotonic in log time: a reordered message never runs the clock backwards
    sim = np.maximum.accumulate(sim)

    def at(log_ns: int) -> int:
        i = int(np.searchsorted(log, log_ns, side="right")) - 1
        return int(sim[max(i, 0)])

    return at


@dataclass(frozen=True)
class ReplayItem:
    """One message to publish ``due_s`` seconds after playback started."""

    due_s: float
    topic: str
    log_time_ns: int
    data: bytes
    loop: int


def replay_schedule(
    bag: Bag,
    topics: Iterable[str] | None = None,
    *,
    rate: float = 1.0,
    loop: bool = False,
    max_loops: int | None = None,
    start_offset_s: float = 0.0,
) -> Iterator[ReplayItem]:
    """Yield the bag's messages in log-time order with their playback offsets.

    Parameters
    ----------
    rate
        Playback speed factor (2.0 plays twice as fast).
    loop
        Start again after the end (each pass shifted by the bag's duration plus one
        mean message interval), until ``max_loops`` passes if given.
    start_offset_s
        Skip the first seconds of the bag.
    """
    if not (rate > 0 and math.isfinite(rate)):
        raise ValueError(f"rate: must be > 0 and finite, got {rate}")
    chosen = list(topics) if topics is not None else None
    t0 = bag.start_ns + int(start_offset_s * 1e9)
    span = max(bag.end_ns - t0, 0) * 1e-9
    n = bag.message_count
    gap = span / n if n > 1 else 0.0
    k = 0
    while True:
        base = k * (span + gap)
        sent = 0
        for topic, lt, _, data in bag.messages(chosen):
            if lt < t0:
                continue
            sent += 1
            yield ReplayItem((base + (lt - t0) * 1e-9) / rate, topic, lt, data, k)
        k += 1
        if not loop or (max_loops is not None and k >= max_loops):
            return
        if sent == 0:  # looping over nothing would spin forever
            raise BagError("--loop: no messages to replay (empty bag, topics or offset)")
