"""``commands._graph.settle``: a graph answer is taken once it stopped changing; an empty one only at the timeout
when asked (``node list``: the first participant can take longer than ``min_s`` to be discovered)."""

from __future__ import annotations

import time
from collections.abc import Callable

from regen_suspension.commands._graph import settle


def _arrives_after(delay_s: float, value: list[str]) -> Callable[[], list[str]]:
    t0 = time.monotonic()
    return lambda: value if time.monotonic() - t0 >= delay_s else []


def test_a_stable_answer_is_taken_after_the_quiet_time() -> None:
    t0 = time.monotonic()
    assert settle(lambda: ["/a"], 5.0, quiet_s=0.2, min_s=0.3) == ["/a"]
    assert 0.25 < time.monotonic() - t0 < 2.0


def test_an_empty_answer_settles_unless_told_otherwise() -> None:
    late = _arrives_after(2.0, ["/fl/corner_controller"])
    t0 = time.monotonic()
    assert settle(late, 5.0, quiet_s=0.2, min_s=0.3) == []  # taken as "no nodes" before they arrive
    assert time.monotonic() - t0 < 2.0
    late = _arrives_after(2.0, ["/fl/corner_controller"])
    assert settle(late, 5.0, quiet_s=0.2, min_s=0.3, empty_settles=False) == ["/fl/corner_controller"]
    t0 = time.monotonic()
    assert settle(list, 0.6, quiet_s=0.1, min_s=0.1, empty_settles=False) == []  # nothing: waited out
    assert time.monotonic() - t0 >= 0.6
