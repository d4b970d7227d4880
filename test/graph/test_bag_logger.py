"""bag_logger over real DDS: every vehicle topic recorded without loss; SIGKILL then recover."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from regen_suspension.bags.reader import Bag
from regen_suspension.ros_env import leaked_shm_segments, shm_segments
from test.conftest import Processes

PEERS = Path(__file__).parent / "bag_peers"
VENV_BIN = Path(sys.executable).parent
pytestmark = pytest.mark.graph


def _logger(procs: Processes, out: Path, *params: str) -> subprocess.Popen[str]:
    args = [str(VENV_BIN / "bag_logger"), "--ros-args", "-p", f"output:={out}"]
    for kv in params:
        args += ["-p", kv]
    p = procs.start(args)
    procs.wait_line(p, "recording to")
    return p


def _published(pub: subprocess.Popen[str]) -> dict[str, int]:
    stdout, stderr = pub.communicate(timeout=60)
    assert pub.returncode == 0, stderr
    counts: dict[str, int] = json.loads(stdout.strip().splitlines()[-1])["counts"]
    return counts


def test_every_vehicle_topic_recorded_and_decodes_everywhere(procs: Processes, tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "run"
    logger = _logger(procs, bag)
    pub = procs.python(PEERS / "vehicle_publisher.py", "500", "--wait-subscribers")  # 1 s at 500 Hz
    counts = _published(pub)
    logger.send_signal(signal.SIGINT)
    out, err = logger.communicate(timeout=20)
    assert logger.returncode == 0, err
    assert "no messages lost" in out, out
    assert "Traceback" not in err
    with AnyReader([bag]) as r:
        got: dict[str, int] = {}
        for c, _, raw in r.messages():
            r.deserialize(raw, c.msgtype)
            got[c.topic] = got.get(c.topic, 0) + 1
    for topic, n in counts.items():
        assert got.get(topic) == n, (topic, got.get(topic), n)
    got2: dict[str, int] = {}
    with open(bag / "run_0.mcap", "rb") as f:  # the mcap project's own ROS 2 decoder
        for _, channel, _, _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            got2[channel.topic] = got2.get(channel.topic, 0) + 1
    assert got2 == got
    with Bag(bag) as b:
        cols = b.read_fields("/fl/excitation", ["step"])
        assert np.array_equal(np.sort(cols["step"]), np.arange(500))


def test_sigkill_then_recover_loses_at_most_one_chunk(procs: Processes, tmp_path: Path) -> None:
    before = shm_segments()
    bag = tmp_path / "killed"
    logger = _logger(procs, bag, "chunk_size_kb:=32", "status_period_s:=0.0")
    pub = procs.python(PEERS / "vehicle_publisher.py", "1000", "--wait-subscribers")  # 2 s
    procs.wait_line(pub, "PUBLISHING")
    time.sleep(1.0)  # ~1 s of data
    os.killpg(logger.pid, signal.SIGKILL)
    t_kill = time.time_ns()
    logger.wait(timeout=10)
    _published(pub)
    # the SIGKILLed participant could not remove its shared-memory segments: clean up after it
    subprocess.run([str(VENV_BIN / "fastdds"), "shm", "clean"], capture_output=True, timeout=30)
    for name in leaked_shm_segments(before):
        Path("/dev/shm", name).unlink(missing_ok=True)
    r = subprocess.run(
        [str(VENV_BIN / "regen-suspension"), "bag", "info", str(bag)], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2 and "recover" in r.stderr and r.stderr.count("\n") == 1, r.stderr
    fixed = tmp_path / "fixed"
    r = subprocess.run(
        [str(VENV_BIN / "regen-suspension"), "bag", "recover", str(bag), "-o", str(fixed)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    assert "recovered" in r.stdout
    with Bag(fixed) as b:
        clock = b.read_fields("/fl/excitation", ["step"])
        steps = np.sort(clock["step"])
        assert len(steps) > 100
        assert np.array_equal(steps, np.arange(steps[0], steps[0] + len(steps)))  # no hole inside
        size = sum(os.path.getsize(f.path) for f in b.files)
        span = (b.end_ns - b.start_ns) * 1e-9
        ratio = sum(c.uncompressed_size for f in b.files for c in f.chunks) / max(size, 1)
        rate = size * ratio / max(span, 1e-3)  # uncompressed bytes per second recorded
        fill_s = 32 * 1024 / rate
        assert (t_kill - b.end_ns) * 1e-9 <= fill_s + 0.3, ((t_kill - b.end_ns) * 1e-9, fill_s)


def _gate(procs: Processes, out: Path, *probe: str, wait_s: str = "20.0") -> tuple[dict[str, float | None], str]:
    logger = _logger(procs, out, "clock_record:=true", "startup_topics:=['/fl/state']", f"startup_wait_s:={wait_s}")
    p = procs.python(PEERS / "gate_probe.py", *probe)
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 0, stderr
    logger.send_signal(signal.SIGINT)
    _out, err = logger.communicate(timeout=20)
    return json.loads(stdout.strip().splitlines()[-1]), err


def test_the_logger_subscribes_to_the_vehicles_records_only_once_matched_with_its_startup_topics(
    procs: Processes, tmp_path: Path
) -> None:
    """up --bag's start gate (startup_topics): a corner's state that appears after the vehicle's records holds
    the logger's records subscription, which the vehicle's first step waits for, until it is matched."""
    times, _ = _gate(procs, tmp_path / "bag", "--state-after", "2.0", "--until", "10")
    sub, state = times["records_subscribed_s"], times["state_publisher_s"]
    assert sub is not None and state is not None, times
    # not before the state's publisher; soon after it: the logger looks every 20 ms, and a new endpoint's
    # discovery and matching took 0.08 s or, about one time in three, 1.05 s (Fast DDS's discovery rounds)
    assert state <= sub < state + 3.0, times


def test_the_logger_records_without_a_startup_topic_that_never_appears_after_startup_wait_s(
    procs: Processes, tmp_path: Path
) -> None:
    times, err = _gate(procs, tmp_path / "bag", "--state-after", "100", "--until", "8", wait_s="1.0")
    assert times["records_subscribed_s"] is not None and times["state_publisher_s"] is None, times
    assert "recording without the start of /fl/state" in err, err[-2000:]
