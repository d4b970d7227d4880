"""End to end: `regen-suspension up --bag` records a real bring-up; the bag decodes everywhere, analyses,
and replays into a live corner controller running another damping law (hardware-in-the-loop style)."""

from __future__ import annotations

import json
import signal
import struct
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from regen_suspension import topics as T
from regen_suspension.bags.reader import Bag
from test.conftest import Processes

CLI = str(Path(sys.executable).parent / "regen-suspension")
pytestmark = [pytest.mark.graph, pytest.mark.slow]


def _step_of(topic: str, data: bytes) -> int:
    """The step of a lockstep message or of a /vehicle/state (its CDR read as the vehicle wrote it)."""
    from regen_suspension.nodes._cdr import decode_damper_force, decode_excitation

    if topic.endswith(T.VEHICLE_STATE):
        return int(struct.unpack_from("<Q", data, 20)[0])  # after the encapsulation, stamp and frame_id ""
    decode = decode_excitation if topic.endswith(T.EXCITATION) else decode_damper_force
    return int(decode(data)[4])


def test_up_bag_records_decodes_and_analyses(procs: Processes, tmp_path: Path, ros_domain: int) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    # a second logger beside up's, subscribed to the eight lockstep topics and /vehicle/state as any
    # recorder is, to check that the messages up's logger takes from the road vehicle's records are the
    # published ones
    lockstep = [*T.lockstep_record_topics(), T.VEHICLE_STATE]
    direct = tmp_path / "direct"
    logger_exe = str(Path(sys.executable).parent / "bag_logger")
    dl = procs.start([logger_exe, "--ros-args", "-p", f"output:={direct}", "-p", f"topics:=[{','.join(lockstep)}]"])
    procs.wait_line(dl, "recording to")
    bag = tmp_path / "run"
    # at real time: the direct logger, whose discovery the vehicle does not wait for, finds each corner's
    # topics up to about a second after they appear (a 0.25 s discovery period, and Fast DDS's discovery
    # rounds, 0.08 or 1.05 s); the run gives it 3 s of wall time, not the ~0.7 s of a run at full speed
    cmd = [
        CLI,
        "up",
        "--duration",
        "3",
        "--pace",
        "1",
        "--bag",
        str(bag),
        "--json",
        str(tmp_path / "up.json"),
        "--quiet",
    ]
    up = procs.start([*cmd, "--domain-id", str(ros_domain)])
    _, err = up.communicate(timeout=180)
    assert up.returncode == 0, err[-2000:]
    dl.send_signal(signal.SIGINT)
    dl.communicate(timeout=30)
    summary = json.loads((tmp_path / "up.json").read_text())
    expected = (
        {T.CLOCK, T.VEHICLE_STATE, T.VEHICLE_BATTERY, T.DIAGNOSTICS}
        | {T.corner_topic(c, n) for c in T.CORNERS for n in (T.EXCITATION, T.DAMPER_FORCE, T.CORNER_STATE)}
        | {f"/{a}/{T.AXLE_POWER}" for a in T.AXLES}
    )
    with AnyReader([bag]) as r:
        got: dict[str, int] = {}
        for c, _, raw in r.messages():
            r.deserialize(raw, c.msgtype)
            got[c.topic] = got.get(c.topic, 0) + 1
    assert expected <= set(got), expected - set(got)
    with open(next(bag.glob("*.mcap")), "rb") as f:  # the mcap project's own ROS 2 decoder
        n2 = sum(1 for _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert n2 == sum(got.values())
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    dropped = yaml.safe_load((meta.get("custom_data") or {}).get("dropped_messages", "{}") or "{}")
    steps = summary["steps"]
    with Bag(bag) as b:
        for c in T.CORNERS:
            topic = T.corner_topic(c, T.EXCITATION)
            s = np.unique(b.read_fields(topic, ["step"])["step"])
            assert s[-1] == steps - 1  # recorded to the last step
            gaps = int(s[-1] - s[0] + 1 - s.size)
            assert gaps == dropped.get(topic, 0), (topic, gaps, dropped)  # every loss is reported
            assert gaps <= 0.25 * steps  # losses only under CPU starvation of the shared machine
            # the excitations and replies come to the logger in the road vehicle's records (lockstep_record):
            # every one of the run, steps 0 .. N-1 once each and in log-time order, with the offered QoS
            reply = T.corner_topic(c, T.DAMPER_FORCE)
            for t in (topic, reply):
                got_steps = b.read_fields(t, ["step"])["step"]
                assert np.array_equal(got_steps, np.arange(steps)) or dropped.get(t), (t, got_steps[:5], steps)
                assert "reliable" in b.topics[t].qos, b.topics[t].qos
        # /clock comes to the logger in the road vehicle's ClockRecords (clock_record): every value of the
        # run, t_0 .. t_N, once and in log-time order, as the bytes /clock carries
        clock = b.read_fields(T.CLOCK, ["clock.sec", "clock.nanosec"])
        clock_ns = clock["clock.sec"].astype(np.int64) * 1_000_000_000 + clock["clock.nanosec"].astype(np.int64)
        dt_ns = round(summary["extra"]["config"]["dt_s"] * 1e9)
        assert np.array_equal(clock_ns, np.arange(steps + 1, dtype=np.int64) * dt_ns) or dropped.get(T.CLOCK)
        assert b.topics[T.CLOCK].type == "rosgraph_msgs/msg/Clock" and "reliable" in b.topics[T.CLOCK].qos
        with Bag(direct) as d:
            for t in lockstep:
                ours = {_step_of(t, data): data for _, _, _, data in b.messages([t])}
                theirs = {_step_of(t, data): data for _, _, _, data in d.messages([t])}
                # from the records: the vehicle's send or receive time is both its log and publish time
                assert all(log == pub for _, log, pub, _ in b.messages([t])), t
                both = ours.keys() & theirs.keys()
                every = 5 if t == T.VEHICLE_STATE else 1  # /vehicle/state at 100 Hz
                assert len(both) >= 0.5 * steps / every, (t, len(both))  # the direct logger may join late
                assert all(ours[k] == theirs[k] for k in both), t  # the same bytes, message by message
    r = procs.start([CLI, "analyze", str(bag), "--out", str(tmp_path / "a"), "--json", str(tmp_path / "a.json")])
    _, err = r.communicate(timeout=120)
    assert r.returncode == 0, err
    doc = json.loads((tmp_path / "a.json").read_text())
    assert doc["road_class"] in "ABCDEFGH" and doc["G_r"] > 0
    assert doc["parameter_changes"] == []  # nothing was set: the nodes' declarations are not changes
    for i, c in enumerate(T.CORNERS):
        pd = doc["corners"][c]["power_suspension_mean_W"]
        assert pd == pytest.approx(summary["mean_power_damper_W"][i], rel=0.3)
        assert "one_dof_model" in doc["corners"][c]
    # where the lockstep's steps went (bag lockstep), in the analysis and its report
    from regen_suspension.plant.lockstep import STARTUP_STEPS

    assert doc["lockstep_timing"]["steps"] == steps - STARTUP_STEPS, doc["lockstep_timing"]
    assert 0 < doc["lockstep_timing"]["corners_phase"]["median_us"] < doc["lockstep_timing"]["step"]["median_us"]
    assert "## Lockstep timing" in (tmp_path / "a" / "report.md").read_text()
    # hardware-in-the-loop style: the recorded road run drives a live corner controller with another law
    ctl = procs.start(
        [CLI, "run", "corner_controller", "--ros-args", "-r", "__ns:=/fl", "-p", "damping.mode:=short_circuit"]
    )
    hil = tmp_path / "hil"
    logger = procs.start(
        [
            logger_exe,
            "--ros-args",
            "-p",
            f"output:={hil}",
            "-p",
            "topics:=[/fl/damper_force]",
        ]
    )
    procs.wait_line(logger, "recording to")
    exc = T.corner_topic("fl", T.EXCITATION)
    rp = procs.start([CLI, "replay", str(bag), "--topics", exc, "--wait-for-subscribers", "20", "--delay", "1.0"])
    _, err = rp.communicate(timeout=120)
    assert rp.returncode == 0, err
    time.sleep(1.0)
    logger.send_signal(signal.SIGINT)
    logger.communicate(timeout=30)
    ctl.send_signal(signal.SIGINT)
    ctl.communicate(timeout=30)
    with Bag(bag) as b, Bag(hil) as h:
        sent = b.read_fields(exc, ["step"])["step"]
        rec_force = b.read_fields(T.corner_topic("fl", T.DAMPER_FORCE), ["step", "force"])
        live = h.read_fields(T.corner_topic("fl", T.DAMPER_FORCE), ["step", "force"])
    assert live["step"].size >= 0.95 * sent.size  # one reply per replayed excitation
    common, i_rec, i_live = np.intersect1d(rec_force["step"], live["step"], return_indices=True)
    assert common.size > 100
    assert not np.allclose(rec_force["force"][i_rec], live["force"][i_live])  # another damping law acted


def test_single_process_bag_takes_the_lockstep_from_the_vehicles_records(
    procs: Processes, tmp_path: Path, ros_domain: int
) -> None:
    """``up --single-process --bag``: the excitations and replies reach the logger in the road vehicle's
    records (the in-process corners encode each reply for them), not by subscriptions of its own.

    Run alone, nothing else subscribes to the eight topics, so nothing publishes them: every step of each
    is in the bag all the same. Run again, longer and paced, with a second logger subscribed to them (they
    are then also published; the vehicle does not wait for that logger, so it joins a few steps late),
    the bag has the same bytes as that logger, message by message, and as the first run over its steps
    (the lockstep is deterministic, and the same seed gives the same road whatever the duration).
    """

    lockstep = [*T.lockstep_record_topics(), T.VEHICLE_STATE]
    base = [CLI, "up", "--single-process", "--quiet", "--domain-id", str(ros_domain)]

    def run(name: str, *more: str) -> tuple[Path, dict]:
        bag = tmp_path / name
        up = procs.start([*base, *more, "--bag", str(bag), "--json", str(tmp_path / f"{name}.json")])
        _, err = up.communicate(timeout=180)
        assert up.returncode == 0, err[-2000:]
        summary = json.loads((tmp_path / f"{name}.json").read_text())
        assert summary["extra"]["dropped_messages"] and not any(summary["extra"]["dropped_messages"].values())
        return bag, summary

    def by_step(bag: Path, topic: str) -> dict[int, bytes]:
        with Bag(bag) as b:
            return {_step_of(topic, data): data for _, _, _, data in b.messages([topic])}

    alone, summary = run("alone", "--duration", "2")
    steps = summary["steps"]
    with Bag(alone) as b:
        for t in lockstep:
            every = 5 if t == T.VEHICLE_STATE else 1  # /vehicle/state at 100 Hz, after steps 5, 10, ...
            want = np.arange(every, steps + 1, every) if every > 1 else np.arange(steps)
            assert np.array_equal(b.read_fields(t, ["step"])["step"], want), t  # each once, in order
            assert "reliable" in b.topics[t].qos, b.topics[t].qos
            # from the records: the log time is the vehicle's send or receive time, and the publish time
            # the same (a subscription's message has the writer's source time, earlier than its receipt)
            assert all(log == pub for _, log, pub, _ in b.messages([t])), t
    direct = tmp_path / "direct"
    logger_exe = str(Path(sys.executable).parent / "bag_logger")
    dl = procs.start([logger_exe, "--ros-args", "-p", f"output:={direct}", "-p", f"topics:=[{','.join(lockstep)}]"])
    procs.wait_line(dl, "recording to")
    beside, _ = run("beside", "--duration", "6", "--pace", "2")  # 3 s of wall time
    dl.send_signal(signal.SIGINT)
    dl.communicate(timeout=30)
    with Bag(direct) as d:  # the positive control of the times above: a subscriber's messages
        n_direct = sum(1 for _ in d.messages(lockstep))
        # 8 lockstep messages a step and a /vehicle/state every 5: more than the first run's 1,000 steps
        # would give, so it heard the beside run past the first run's end
        assert n_direct > 8.2 * steps
        assert sum(log != pub for _, log, pub, _ in d.messages(lockstep)) > 0.9 * n_direct
    for t in lockstep:
        first, again, theirs = by_step(alone, t), by_step(beside, t), by_step(direct, t)
        if t != T.VEHICLE_STATE:  # (which carries the run's real-time factor: not the same in two runs)
            assert first == {k: again[k] for k in first}, t  # the same bytes whether the topics were published or not
        assert set(theirs) <= set(again) and all(again[k] == theirs[k] for k in theirs), t  # what a subscriber gets


def test_up_bag_recording_a_few_topics_starts_at_once_with_every_corner(procs: Processes, tmp_path: Path) -> None:
    """A bag logger told to record a few topics (``topics`` in --config) gates nothing it does not record.

    Negative control: before bringup.recording_gates, the vehicle waited for the logger on every
    excitation and on /vehicle/battery, gates it never opens; it started after ``startup_timeout`` (set
    to 120 s here) with all four corners counted as lost (fail-safe damping for the whole run).
    """
    params = yaml.safe_load((Path(__file__).resolve().parents[2] / "config" / "nodes.yaml").read_text())
    params["/bag_logger"]["ros__parameters"]["topics"] = [T.VEHICLE_STATE, T.FAULTS]
    params["/road_vehicle"]["ros__parameters"]["startup_timeout"] = 120.0
    config = tmp_path / "nodes.yaml"
    config.write_text(yaml.safe_dump(params))
    bag, out = tmp_path / "few", tmp_path / "up.json"
    cmd = [CLI, "up", "--config", str(config), "--duration", "3", "--bag", str(bag), "--json", str(out), "--quiet"]
    up = procs.start(cmd)
    _, err = up.communicate(timeout=240)
    assert up.returncode == 0, err[-2000:]
    assert "--bag: no /clock in the bag" in err and "does not record /clock" in err
    summary = json.loads(out.read_text())
    extra = summary["extra"]
    assert extra["bringup_wall_time_s"] < 60.0, extra["bringup_wall_time_s"]  # not the 120-s timeout
    assert summary["faults"] == {} and extra["node_lost_events"] == 0  # every corner in the lockstep
    assert extra["complete"] and extra["dropped_messages"] == {T.VEHICLE_STATE: 0, T.FAULTS: 0}
    assert "note" not in extra["uncertainty"], extra["uncertainty"]  # the band from the monitor instead
    with Bag(bag) as b:
        assert set(b.topics) == {T.VEHICLE_STATE, T.FAULTS}, b.topics  # what it was told to record
        # the 100 Hz states without a gap to the end of the 3-s run (the first step did not wait for the
        # logger, so it may have matched a few states late)
        st = b.read_fields(T.VEHICLE_STATE, ["header.stamp.sec", "header.stamp.nanosec"])
        t = st["header.stamp.sec"] + 1e-9 * st["header.stamp.nanosec"]
        end_s = summary["steps"] * extra["config"]["dt_s"]
        assert np.allclose(np.diff(t), 0.01) and end_s - 0.021 <= t[-1] <= end_s + 1e-9, (t[:3], t[-3:], end_s)
