"""Replay timing logic (pure): due times, rate, loop, topic choice."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64

from regen_suspension.bags.reader import Bag
from regen_suspension.bags.replay import replay_schedule
from regen_suspension.bags.writer import BagWriter


def _bag(path: Path) -> None:
    w = BagWriter(path)
    w.add_topic("/a", "std_msgs/msg/Float64")
    w.add_topic("/b", "std_msgs/msg/Float64")
    for i in range(10):
        w.write("/a", 5_000_000_000 + i * 100_000_000, serialize_message(Float64(data=float(i))))
        w.write("/b", 5_000_000_000 + i * 100_000_000 + 50_000_000, serialize_message(Float64(data=-float(i))))
    w.close()


def test_due_times_follow_log_times_and_rate(tmp_path: Path) -> None:
    _bag(tmp_path / "b")
    with Bag(tmp_path / "b") as bag:
        items = list(replay_schedule(bag))
        assert [i.topic for i in items[:3]] == ["/a", "/b", "/a"]
        assert [round(i.due_s, 6) for i in items[:3]] == [0.0, 0.05, 0.1]
        fast = list(replay_schedule(bag, ["/b"], rate=2.0))
        assert len(fast) == 10 and [f.due_s for f in fast[:2]] == pytest.approx([0.025, 0.075])  # from bag start
        looped = list(replay_schedule(bag, ["/a"], loop=True, max_loops=3))
        assert len(looped) == 30 and [i.loop for i in looped[::10]] == [0, 1, 2]
        assert all(b.due_s > a.due_s for a, b in itertools.pairwise(looped))
        with pytest.raises(ValueError, match="rate"):
            next(replay_schedule(bag, rate=0.0))


def test_replay_topics_leave_the_graph_event_streams_out_unless_named() -> None:
    from regen_suspension.bags.reader import BagError
    from regen_suspension.bags.replay import NOT_REPLAYED_BY_DEFAULT, replay_topics

    bag = ["/a", "/clock", "/parameter_events", "/rosout", "/b"]
    assert NOT_REPLAYED_BY_DEFAULT == ("/parameter_events", "/rosout")
    assert replay_topics(bag) == (("/a", "/b", "/clock"), ("/parameter_events", "/rosout"))
    assert replay_topics(bag, clock=True).topics == ("/a", "/b")  # the player's own /clock replaces it
    assert replay_topics(bag, exclude=["/b", "/rosout"]) == (("/a", "/clock"), ("/parameter_events",))
    # named: replayed, nothing left out by default
    assert replay_topics(bag, ["/parameter_events", "/a"]) == (("/a", "/parameter_events"), ())
    assert replay_topics(bag, ["/a", "/b"], exclude=["/b"]).topics == ("/a",)
    assert replay_topics(["/a"]) == (("/a",), ())  # a bag without them: nothing to say
    with pytest.raises(BagError, match=r"--topics: .*'/nope'"):
        replay_topics(bag, ["/nope"])
    with pytest.raises(BagError, match=r"--exclude: .*'/nope'"):
        replay_topics(bag, exclude=["/nope"])


def test_bag_modules_do_not_import_rclpy() -> None:
    import subprocess
    import sys

    mods = [
        "cdr",
        "drops",
        "export",
        "mcap_file",
        "msgdefs",
        "reader",
        "recover",
        "writer",
        "analysis",
        "report",
        "replay",
        "synthetic",
    ]
    code = "import importlib, sys\n" + "".join(f"importlib.import_module('regen_suspension.bags.{m}')\n" for m in mods)
    code += "print('rclpy' in sys.modules)\n"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False"  # the node files are the only rclpy adapters
