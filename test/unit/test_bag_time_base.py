"""One time base (issue 11, item 6): bag info rates and the analysis mapping go by the messages' own
stamps (sim time on the vehicle's graph), whatever the real-time factor of the recording."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from regen_suspension.bags.analysis import load_mapping
from regen_suspension.bags.export import bag_info, format_info
from regen_suspension.bags.reader import Bag
from regen_suspension.bags.writer import BagWriter
from regen_suspension.cli import main as cli_main
from regen_suspension_msgs.msg import CornerState

T0_NS = 1_797_338_364_000_000_000  # wall clock of the recording


def _slow_recording(path: Path, rtf: float = 0.5, startup_s: float = 4.0, sim_s: float = 2.0) -> None:
    """/fl/state at 100 Hz and /clock at 500 Hz of sim time, recorded at real-time factor ``rtf``
    after ``startup_s`` of wall time with only the clock's first message (a bring-up's start)."""
    w = BagWriter(path)
    w.add_topic("/fl/state", "regen_suspension_msgs/msg/CornerState")
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    w.add_topic("/notes", "std_msgs/msg/String")
    from std_msgs.msg import String

    w.write("/clock", T0_NS, bytes(serialize_message(Clock())), T0_NS)
    for k in range(1, round(sim_s / 0.002) + 1):
        t_ns = k * 2_000_000
        log = T0_NS + int(startup_s * 1e9) + int(t_ns / rtf)
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(t_ns, 1_000_000_000)
        w.write("/clock", log, bytes(serialize_message(c)), log)
        if k % 5 == 0:
            m = CornerState()
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
            w.write("/fl/state", log + 1000, bytes(serialize_message(m)), log)
        if k % 100 == 0:  # unstamped: its rate is over the publish times (here 2.5 Hz of wall)
            w.write("/notes", log + 2000, bytes(serialize_message(String(data="x"))), log)
    w.close()


def test_bag_info_rates_are_over_sim_time_with_wall_time_beside(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "slow"
    _slow_recording(bag)
    with Bag(bag) as b:
        info = bag_info(b)
    topics = {t["name"]: t for t in info["topics"]}
    assert topics["/fl/state"]["rate_hz"] == pytest.approx(100.0, rel=1e-6)
    assert topics["/fl/state"]["time_base"] == "header"
    assert topics["/fl/state"]["wall_rate_hz"] == pytest.approx(50.0, rel=1e-3)
    assert topics["/clock"]["rate_hz"] == pytest.approx(500.0, rel=1e-6)  # t = 0 .. 2 s in 1001 messages
    assert topics["/clock"]["time_base"] == "clock"
    assert topics["/clock"]["wall_rate_hz"] < 150  # 4 s of start-up in the wall span
    assert topics["/notes"]["time_base"] == "publish"
    assert topics["/notes"]["rate_hz"] == pytest.approx(2.5, rel=1e-3)
    assert info["sim_duration_s"] == pytest.approx(2.0)
    assert info["duration_s"] == pytest.approx(8.0, abs=1e-3)
    text = format_info(info)
    assert "8.000 s wall, 2.000 s sim (/clock)" in text
    assert "Dropped:           none" in text
    row = next(line for line in text.splitlines() if "/fl/state" in line).split()
    assert row[-3:] == ["100.0", "header", "50.0"]
    assert cli_main(["bag", "info", str(bag), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["sim_duration_s"] == pytest.approx(2.0)


def test_a_mapping_file_uses_header_stamps_unless_it_says_log(tmp_path: Path) -> None:
    body = "corners:\n  fl:\n    stroke: {topic: /fl/state, field: stroke}\n"
    (tmp_path / "m.yaml").write_text(body)
    assert load_mapping(tmp_path / "m.yaml").time == "header"
    (tmp_path / "log.yaml").write_text(body + "time: log\n")
    assert load_mapping(tmp_path / "log.yaml").time == "log"


def test_replay_clock_is_the_recorded_sim_time(tmp_path: Path) -> None:
    from regen_suspension.bags.replay import sim_clock

    bag = tmp_path / "slow"
    _slow_recording(bag)
    with Bag(bag) as b:
        at = sim_clock(b)
        assert at is not None
        start = b.start_ns
    assert at(start) == 0  # the start-up: sim time 0 until the first step
    assert at(start + 3_000_000_000) == 0
    assert at(start + 4_000_000_000 + 2_000_000_000) == 1_000_000_000  # 2 s wall at RTF 0.5
    assert at(start + 4_000_000_000 + 3_000_000_000 + 3_000_000) == 1_500_000_000  # the last one recorded by then
    assert at(start + 60_000_000_000) == 2_000_000_000  # holds after the last /clock


def test_replay_clock_without_a_recorded_clock_is_the_log_time(tmp_path: Path) -> None:
    from regen_suspension.bags.replay import sim_clock

    w = BagWriter(tmp_path / "b")
    w.add_topic("/fl/state", "regen_suspension_msgs/msg/CornerState")
    w.write("/fl/state", T0_NS, bytes(serialize_message(CornerState())), T0_NS)
    w.close()
    with Bag(tmp_path / "b") as b:
        assert sim_clock(b) is None


def test_analysis_of_a_slower_recording_equals_the_real_time_one(tmp_path: Path) -> None:
    """The same road run recorded at real-time factor 1 and at 0.6 after 4 s of start-up: the default
    mapping goes by header stamps, so duration and powers agree (receive times gave 26.7 s vs 20 s)."""
    from regen_suspension.bags.analysis import analyze_bag
    from regen_suspension.bags.synthetic import SyntheticRun, write_synthetic_bag

    fast, slow = tmp_path / "rtf1", tmp_path / "rtf06"
    write_synthetic_bag(fast, SyntheticRun(duration_s=10.0))
    with Bag(fast) as b:
        w = BagWriter(slow)
        for name, t in b.topics.items():
            w.add_topic(name, t.type)
        t0 = b.start_ns
        for topic, lt, pt, data in b.messages():
            w.write(topic, t0 + 4_000_000_000 + round((lt - t0) / 0.6), data, pt)
        w.close()
        ref = analyze_bag(b).to_json()
    with Bag(slow) as b:
        got = analyze_bag(b).to_json()
    assert got["duration_s"] == pytest.approx(ref["duration_s"], rel=1e-6)
    for c in ref["corners"]:
        for key in ("power_regen_mean_W", "power_suspension_mean_W", "eta_g"):
            assert got["corners"][c][key] == pytest.approx(ref["corners"][c][key], rel=1e-6), (c, key)
