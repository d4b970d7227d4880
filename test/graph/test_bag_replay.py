"""regen-suspension replay over real DDS: recorded timing reproduced within 1 ms (median)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from regen_suspension.bags.writer import BagWriter
from test.conftest import Processes

PEERS = Path(__file__).parent / "bag_peers"
CLI = str(Path(sys.executable).parent / "regen-suspension")
pytestmark = pytest.mark.graph


def _bag(path: Path) -> dict[str, np.ndarray]:
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    rng = np.random.default_rng(7)
    times = {
        "/a": np.cumsum(rng.uniform(0.004, 0.016, 150)),  # irregular ~100 Hz
        "/b": np.arange(40) / 37.0 + 0.003,
        "/clock": np.arange(100) * 0.015,
    }
    w = BagWriter(path)
    w.add_topic("/a", "std_msgs/msg/Float64")
    w.add_topic("/b", "std_msgs/msg/Float64")
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    ev = sorted((t, topic, i) for topic, ts in times.items() for i, t in enumerate(ts))
    t0 = 1_000_000_000_000
    for t, topic, i in ev:
        msg = Clock() if topic == "/clock" else Float64(data=float(i))
        w.write(topic, t0 + round(t * 1e9), serialize_message(msg))
    w.close()
    return {k: np.round(v * 1e9).astype(np.int64) for k, v in times.items()}


def _offsets(recv: list[int], rec: np.ndarray, rate: float) -> np.ndarray:
    r = np.asarray(recv, dtype=np.int64)
    assert len(r) == len(rec), (len(r), len(rec))
    return (r - r[0]) * 1e-9 - (rec - rec[0]) * 1e-9 / rate


@pytest.mark.parametrize("rate", [1.0, 2.0])
def test_replay_reproduces_recorded_timing(procs: Processes, tmp_path: Path, rate: float) -> None:
    rec = _bag(tmp_path / "timing")
    n = len(rec["/a"]) + len(rec["/b"])
    listener = procs.python(PEERS / "replay_listener.py", str(n), "/a=std_msgs/msg/Float64", "/b=std_msgs/msg/Float64")
    procs.wait_line(listener, "READY")
    player = procs.start(
        [
            CLI,
            "replay",
            str(tmp_path / "timing"),
            "--topics",
            "/a",
            "/b",
            "--rate",
            str(rate),
            "--wait-for-subscribers",
            "10",
            "--delay",
            "0.3",
        ]
    )
    out, err = player.communicate(timeout=60)
    assert player.returncode == 0, err
    assert f"replayed {n} messages" in out, out
    got = json.loads(listener.communicate(timeout=30)[0].strip().splitlines()[-1])
    for topic in ("/a", "/b"):
        # publication times (DDS source timestamps): what the player controls, within 1 ms (median)
        d = _offsets(got[topic + "#source"], rec[topic], rate)
        assert np.median(np.abs(d - np.median(d))) < 1e-3, (topic, np.median(np.abs(d - np.median(d))))
        # reception times add transport and the listener's scheduling on a shared machine
        d = _offsets(got[topic], rec[topic], rate)
        assert np.median(np.abs(d - np.median(d))) < 3e-3, (topic, np.median(np.abs(d - np.median(d))))
    # across topics too: the median offset of /b against /a
    off = {t: np.median(np.asarray(got[t + "#source"]) * 1e-9 - rec[t] * 1e-9 / rate) for t in ("/a", "/b")}
    assert abs(off["/b"] - off["/a"]) < 1e-3


def test_replay_clock_replaces_recorded_clock(procs: Processes, tmp_path: Path) -> None:
    _bag(tmp_path / "clock")
    listener = procs.python(
        PEERS / "replay_listener.py",
        "100000",
        "/clock=rosgraph_msgs/msg/Clock",
        "/a=std_msgs/msg/Float64",
        "/b=std_msgs/msg/Float64",
    )
    procs.wait_line(listener, "READY")
    player = procs.start(
        [CLI, "replay", str(tmp_path / "clock"), "--clock", "50", "--wait-for-subscribers", "10", "--delay", "0.3"]
    )
    out, err = player.communicate(timeout=60)
    assert player.returncode == 0, err
    assert "replayed 190 messages" in out, out  # /a + /b; the recorded /clock is not replayed
    got = json.loads(listener.communicate(timeout=30)[0].strip().splitlines()[-1])
    # 1.5 s of bag time at 50 Hz
    assert 60 <= len(got["/clock"]) <= 90, len(got["/clock"])


def test_replay_unknown_topic_is_one_line_error(tmp_path: Path) -> None:
    import subprocess

    _bag(tmp_path / "e")
    r = subprocess.run(
        [CLI, "replay", str(tmp_path / "e"), "--topics", "/nope"], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "/nope" in r.stderr, r.stderr


def _graph_event_bag(path: Path) -> None:
    """/a and /b (10 each), and a recorded /parameter_events and /rosout whose payloads carry a marker."""
    from rcl_interfaces.msg import Log, Parameter, ParameterEvent, ParameterValue
    from std_msgs.msg import Float64

    w = BagWriter(path)
    for topic, typename in (
        ("/a", "std_msgs/msg/Float64"),
        ("/b", "std_msgs/msg/Float64"),
        ("/parameter_events", "rcl_interfaces/msg/ParameterEvent"),
        ("/rosout", "rcl_interfaces/msg/Log"),
    ):
        w.add_topic(topic, typename)
    t0 = 1_000_000_000_000
    for i in range(10):
        t = t0 + i * 20_000_000
        w.write("/a", t, serialize_message(Float64(data=float(i))))
        w.write("/b", t + 1_000_000, serialize_message(Float64(data=-float(i))))
        event = ParameterEvent(
            node="/fl/RECORDED_MARKER",
            changed_parameters=[Parameter(name="ceq", value=ParameterValue(type=3, double_value=20.0))],
        )
        w.write("/parameter_events", t + 2_000_000, serialize_message(event))
        w.write("/rosout", t + 3_000_000, serialize_message(Log(name="RECORDED_MARKER", msg="recorded line")))
    w.close()


def _replay_and_listen(procs: Processes, bag: Path, *flags: str) -> tuple[str, dict[str, list[str]]]:
    # the player's own parameter declarations and log lines arrive before the replay starts: the listener
    # ends 1.5 s after the last /a (the recorded events come within 3 ms of an /a)
    listener = procs.python(
        PEERS / "replay_listener.py",
        "100000",
        "/a=std_msgs/msg/Float64",
        "/b=std_msgs/msg/Float64",
        "/parameter_events=rcl_interfaces/msg/ParameterEvent",
        "/rosout=rcl_interfaces/msg/Log",
        env={**procs.env, "REPLAY_LISTENER_QUIET_TOPIC": "/a"},
    )
    procs.wait_line(listener, "READY")
    player = procs.start([CLI, "replay", str(bag), *flags, "--wait-for-subscribers", "10", "--delay", "0.5"])
    out, err = player.communicate(timeout=60)
    assert player.returncode == 0, err
    got = json.loads(listener.communicate(timeout=30)[0].strip().splitlines()[-1])
    return out, got


def test_replay_leaves_the_graphs_event_streams_out_unless_named(procs: Processes, tmp_path: Path) -> None:
    """A whole-bag replay must not republish recorded parameter changes or log lines into the live graph
    (a live dashboard would show the recorded c_eq as the corner's value); named, they are replayed."""
    bag = tmp_path / "events"
    _graph_event_bag(bag)
    marker = b"RECORDED_MARKER".hex()

    def marked(got: dict[str, list[str]], topic: str) -> int:
        return sum(marker in h for h in got.get(topic + "#data", []))

    out, got = _replay_and_listen(procs, bag, "--exclude", "/b")
    assert "replayed 10 messages" in out, out  # /a only: /b excluded, the event streams left out
    assert "not replayed: /parameter_events, /rosout" in out, out
    assert len(got["/a"]) == 10 and got["/b"] == []
    assert marked(got, "/parameter_events") == 0 and marked(got, "/rosout") == 0
    # positive control: named, the recorded events do reach a subscriber (the listener works for them)
    out, got = _replay_and_listen(procs, bag, "--topics", "/a", "/parameter_events", "/rosout")
    assert "replayed 30 messages" in out and "not replayed" not in out, out
    assert marked(got, "/parameter_events") == 10 and marked(got, "/rosout") == 10
