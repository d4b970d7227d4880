"""What a lossless ``up --bag`` recording holds, counted from the steps the run made."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from regen_suspension import topics as T
from regen_suspension.bags.drops import dropped_messages
from regen_suspension.bags.reader import Bag

__all__ = ["assert_bag_holds_every_message"]


def assert_bag_holds_every_message(bag: Path, summary: dict[str, Any]) -> None:
    """The bag of a complete ``up --bag`` run holds every message each publisher sent, and the
    summary's ``dropped_messages`` (0 on every topic) is what the bag itself says."""
    steps = int(summary["steps"])
    drops = summary["extra"]["dropped_messages"]
    with Bag(bag) as b:
        assert drops == dropped_messages(b)
        assert set(drops) == set(b.topics) and not any(drops.values()), drops
        count = {name: t.count for name, t in b.topics.items()}
        # what the publishers sent, from the steps: one excitation and one reply per corner and step,
        # /clock t_0..t_N, the 100 Hz states and the 10 Hz battery on sim time
        for c in T.CORNERS:
            for name in (T.EXCITATION, T.DAMPER_FORCE):
                got = b.read_fields(T.corner_topic(c, name), ["step"])["step"]
                assert np.array_equal(np.sort(got), np.arange(steps)), (c, name)
            state = T.corner_topic(c, T.CORNER_STATE)
            if count[state] != steps // 5:  # which ones: their sim-time stamps, for the report
                stamps = b.read_fields(state, ["header.stamp.sec", "header.stamp.nanosec"])
                raise AssertionError(f"{state}: {count[state]} messages for {steps} steps: {stamps}")
        assert count[T.CLOCK] == steps + 1, count[T.CLOCK]
        assert count[T.VEHICLE_STATE] == steps // 5, count[T.VEHICLE_STATE]
        assert count[T.VEHICLE_BATTERY] == steps // 50, count[T.VEHICLE_BATTERY]
