"""Detect lost messages from publication sequence numbers (pure).

DDS numbers every sample a writer sends (``publication_sequence_number`` in the
rclpy message info, 1, 2, 3, ... per publisher). A gap in what a subscription
receives is a message lost between the publisher and the recorder. The message
info carries no publisher id, so with several publishers on a topic each
number is attributed to the stream whose last number is the largest one below
it (exact for one publisher, a close estimate for several).
"""

from __future__ import annotations

import bisect
import operator
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import yaml

if TYPE_CHECKING:
    from regen_suspension.bags.reader import Bag

__all__ = ["IndexGapCounter", "SequenceGapCounter", "dropped_messages"]


def dropped_messages(bag: Bag) -> dict[str, int] | None:
    """Messages the recorder found lost, per topic of the bag (0 when none), from ``metadata.yaml``.

    The writer keeps them in ``custom_data["dropped_messages"]`` (a YAML mapping of the topics
    with losses). None when the bag has no ``metadata.yaml`` (a bare .mcap, or a recorder that
    was killed before it finished): then nothing is known about losses.
    """
    meta = bag.metadata_yaml()
    if meta is None:
        return None
    custom: Any = meta.get("custom_data") or {}
    text = custom.get("dropped_messages") if isinstance(custom, dict) else None
    lost = yaml.safe_load(text) if text else {}
    if not isinstance(lost, dict):
        lost = {}
    out = {name: 0 for name in sorted(bag.topics)}
    for name, n in lost.items():
        out[str(name)] = int(n)
    return out


class SequenceGapCounter:
    """Count messages missing from one topic's received sequence numbers.

    Parameters
    ----------
    max_streams
        Upper bound on publisher streams tracked at once (oldest dropped beyond it).
    """

    def __init__(self, max_streams: int = 64) -> None:
        self._heads: list[int] = []  # sorted last sequence number of each publisher stream
        self.max_streams = max_streams
        self.lost = 0
        self.received = 0

    def update(self, seq: int | None, publishers: int = 1) -> int:
        """Account for one received message; returns how many were newly found missing.

        ``publishers`` is the number of publishers currently matched: while fewer
        streams than that are known, a number that does not continue a stream
        starts a new one instead of counting as a gap.
        """
        self.received += 1
        if seq is None or seq <= 0:
            return 0
        heads = self._heads
        i = bisect.bisect_left(heads, seq) - 1  # largest head < seq
        gap = seq - heads[i] - 1 if i >= 0 else 0
        if i < 0 or (gap > 0 and len(heads) < publishers):
            # a new publisher (numbers restart near 1) or one that matched late
            bisect.insort(heads, seq)
            if len(heads) > self.max_streams:
                heads.pop(0)
            return 0
        del heads[i]
        bisect.insort(heads, seq)
        if gap > 0:
            self.lost += gap
        return max(gap, 0)

    def update_many(self, seqs: Sequence[int | None], publishers: int = 1) -> int:
        """:meth:`update` for each number in ``seqs`` in order; returns how many were newly found missing.

        The common case — one known stream, one publisher, the block continuing it in
        increasing order — is counted from the block's ends: (last - head) - len(block)
        numbers are missing, exactly what the per-message updates find. Anything else
        (several publishers, a restart, a missing number) goes message by message.
        """
        n = len(seqs)
        if n == 0:
            return 0
        heads = self._heads
        first, last = seqs[0], seqs[-1]
        if publishers <= 1 and len(heads) == 1 and first is not None and last is not None and heads[0] < first:
            try:
                increasing = n == 1 or all(map(operator.lt, seqs[:-1], seqs[1:]))  # type: ignore[arg-type]
            except TypeError:  # a None inside
                increasing = False
            if increasing:
                gap = last - heads[0] - n
                heads[0] = last
                self.received += n
                self.lost += gap
                return gap
        return sum(self.update(s, publishers) for s in seqs)


class IndexGapCounter:
    """Values lost from a stream of batches that each start at a running index (0, 1, 2, ... per value).

    The road vehicle's ClockRecords for the bag logger number their /clock values so: a record whose
    ``index`` is beyond the values received so far follows lost ones. A batch seen again (or out of
    order) loses nothing and adds nothing.
    """

    def __init__(self) -> None:
        self.next_index = 0

    def update(self, index: int, count: int) -> int:
        """A batch of ``count`` values starting at ``index``; returns how many values before it were lost."""
        lost = max(0, index - self.next_index)
        self.next_index = max(self.next_index, index + count)
        return lost
