"""``bag lockstep``: the lockstep's timing from a bag's excitations and replies (``bags.lockstep_timing``).

Validation on a bag written with known send and receive times: every figure is what the times
say, exactly; the CLI prints it and refuses a bag without a lockstep in one line.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from regen_suspension import topics
from regen_suspension.bags.lockstep_timing import lockstep_timing
from regen_suspension.bags.reader import Bag, BagError
from regen_suspension.bags.writer import BagWriter
from regen_suspension.nodes._cdr import encode_damper_force, encode_excitation

CLI = str(Path(sys.executable).parent / "regen-suspension")
T0 = 1_798_000_000_000_000_000  # wall clock of the recording [ns]
STEP_NS = 1_000_000  # a step every 1 ms of wall
SEND_GAP_NS = 10_000  # the excitations 10 µs apart, fl first
ROUND_TRIP_NS = (100_000, 150_000, 200_000, 250_000)  # fl, fr, rl, rr
STEPS = 30
MISSING = 25  # the step whose rr reply is not in the bag


def _write(path: Path, prefixes: tuple[str, ...] = ("",)) -> None:
    w = BagWriter(path)
    names = {p: topics.lockstep_record_topics(p) for p in prefixes}
    n_c = len(topics.CORNERS)
    for p in prefixes:
        for i, name in enumerate(names[p]):
            w.add_topic(name, "regen_suspension_msgs/msg/" + ("CornerExcitation" if i < n_c else "DamperForce"))
    for k in range(STEPS):
        sec, nsec = divmod(k * 2_000_000, 1_000_000_000)
        for p in prefixes:
            for i, c in enumerate(topics.CORNERS):
                sent = T0 + k * STEP_NS + i * SEND_GAP_NS
                w.write(names[p][i], sent, encode_excitation(sec, nsec, c, i, k, (0.002,) + (0.0,) * 6), sent)
                if k == MISSING and c == "rr":
                    continue
                got = sent + ROUND_TRIP_NS[i]
                reply = encode_damper_force(sec, nsec, c, i, k, 100.0, 1500.0, 1.0, 0.5, 2, False)
                w.write(names[p][n_c + i], got, reply, got)
    w.close()


def test_every_figure_is_what_the_times_say(tmp_path: Path) -> None:
    _write(tmp_path / "b")
    with Bag(tmp_path / "b") as bag:
        t = lockstep_timing(bag, skip_steps=10)
    assert t.prefix == "" and t.skipped_steps == 10
    assert t.steps == STEPS - 10 - 1  # step MISSING lacks a reply
    assert t.step.median_us == t.step.max_us == pytest.approx(1000.0)  # steps 24 -> 26 are not consecutive
    assert t.excitations_spread.max_us == pytest.approx(3 * SEND_GAP_NS / 1e3)
    last = 3 * SEND_GAP_NS + ROUND_TRIP_NS[3]  # rr, sent last, answers last
    assert t.corners_phase.median_us == pytest.approx(last / 1e3)
    assert t.vehicle_phase.median_us == pytest.approx((STEP_NS - last) / 1e3)
    for c, rt in zip(topics.CORNERS, ROUND_TRIP_NS, strict=True):
        assert t.round_trip[c].median_us == t.round_trip[c].p99_us == pytest.approx(rt / 1e3), c
    assert t.last_reply_share == {"fl": 0.0, "fr": 0.0, "rl": 0.0, "rr": 1.0}
    assert json.loads(json.dumps(t.as_dict()))["corners_phase"]["median_us"] == pytest.approx(last / 1e3)


def test_several_vehicles_need_a_namespace(tmp_path: Path) -> None:
    _write(tmp_path / "b", prefixes=("/car1", "/car2"))
    with Bag(tmp_path / "b") as bag:
        with pytest.raises(BagError, match=r"several vehicles in this bag \(/car1, /car2\)"):
            lockstep_timing(bag)
        assert lockstep_timing(bag, "car2").prefix == "/car2"
        with pytest.raises(BagError, match="no lockstep of namespace /car3"):
            lockstep_timing(bag, "/car3")


def test_the_command_prints_the_table_and_refuses_a_bag_without_a_lockstep(tmp_path: Path) -> None:
    _write(tmp_path / "b")
    r = subprocess.run([CLI, "bag", "lockstep", str(tmp_path / "b")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "lockstep of /: 19 steps (the first 10 left out)" in r.stdout
    assert "rr round trip" in r.stdout and "last reply in 100 % of the steps" in r.stdout
    r = subprocess.run([CLI, "bag", "lockstep", str(tmp_path / "b"), "--json"], capture_output=True, text=True)
    assert json.loads(r.stdout)["round_trip"]["fr"]["median_us"] == pytest.approx(150.0)
    w = BagWriter(tmp_path / "other")
    w.add_topic("/notes", "std_msgs/msg/String")
    w.close()
    r = subprocess.run([CLI, "bag", "lockstep", str(tmp_path / "other")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "no lockstep in this bag" in lines[0] and "Traceback" not in r.stderr, r.stderr


def test_the_bag_benchmark_keeps_it_in_its_details(tmp_path: Path) -> None:
    """``ros.vehicle_bag`` times each run's lockstep from its bag before the bag is removed; a bag
    that cannot be read (unfinished, none) gives None, not an error that would lose the benchmark."""
    from regen_suspension.benchmarks.ros_vehicle import _lockstep_timing

    _write(tmp_path / "b")
    d = _lockstep_timing(str(tmp_path / "b"))
    assert d is not None and d["steps"] == STEPS - 10 - 1
    assert d["round_trip"]["rl"]["median_us"] == pytest.approx(ROUND_TRIP_NS[2] / 1e3)
    assert _lockstep_timing(str(tmp_path / "no_such_bag")) is None
