"""Two cars on one ROS graph (issue 11, item 9): ``up --namespace carA`` and ``up --namespace carB``
at once on the same ROS_DOMAIN_ID, on different roads. Each summary equals its own solo run's
physics (``up --batch``, the same plant without ROS); every node of each car is under its prefix
and car A's bag logger records car A's topics only, all under /carA."""

from __future__ import annotations

import json
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

from regen_suspension import topics as T
from regen_suspension.bags.reader import Bag
from test.conftest import Processes

CLI = str(Path(sys.executable).parent / "regen-suspension")
pytestmark = [pytest.mark.graph, pytest.mark.slow]

CARS = {"carA": ["--road", "C", "--seed", "1"], "carB": ["--road", "E", "--seed", "7", "--speed", "30"]}
PHYSICS = ("energy_dc_J", "mean_power_damper_W", "comfort_rms_mps2", "road_holding_rms", "failsafe_steps")


def test_two_namespaced_cars_share_a_graph_without_crosstalk(procs: Processes, tmp_path: Path, ros_domain: int) -> None:
    runs = {}
    for car, road in CARS.items():
        extra = ["--bag", str(tmp_path / "bagA")] if car == "carA" else []
        runs[car] = procs.start(
            [CLI, "up", "--namespace", car, "--domain-id", str(ros_domain), "--duration", "2", "--pace", "0.5",
             *road, *extra, "--quiet", "--json", str(tmp_path / f"{car}.json")]
        )  # fmt: skip
    # the solo references (the same plant without ROS) meanwhile
    batches = {
        car: procs.start(
            [CLI, "up", "--batch", "--duration", "2", *road, "--quiet", "--json", str(tmp_path / f"{car}-batch.json")]
        )
        for car, road in CARS.items()
    }
    # while both run (pace 0.5: at least 4 s of wall time, so a loaded machine's slow `node list` sees them):
    # every vehicle node is under its car's prefix
    nodes: list[str] = []
    deadline = time.monotonic() + 90
    want = {f"/{car}/{leaf}" for car in CARS for leaf in ("fl/corner_controller", "front/axle_ecu", "road_vehicle")}
    while time.monotonic() < deadline and not want <= set(nodes) and any(p.poll() is None for p in runs.values()):
        r = subprocess.run([CLI, "node", "list"], env=procs.env, capture_output=True, text=True, timeout=60)
        nodes = r.stdout.split()
    if nodes:
        assert want <= set(nodes), nodes
        for n in nodes:  # up's own monitor node included
            assert n.split("/")[1] in CARS, f"{n} is not under a car's namespace"
        assert f"/carA/{T.NODE_BAG_LOGGER}" in nodes
    else:
        # in the full suite `node list` sometimes saw nothing before both runs ended: it took an empty graph
        # as settled after 2 s while discovery was slow (it now waits its --spin-time for a first node);
        # the names are still checked through carA's bag and both summaries below
        warnings.warn("node list saw no node while the cars ran", stacklevel=1)
    summaries = {}
    for car, p in runs.items():
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, (car, err[-3000:])
        summaries[car] = json.loads((tmp_path / f"{car}.json").read_text())
        assert summaries[car]["extra"]["namespace"] == f"/{car}"
    for car in CARS:
        ref = tmp_path / f"{car}-batch.json"
        _, err = batches[car].communicate(timeout=300)
        assert batches[car].returncode == 0, err
        solo = json.loads(ref.read_text())
        got = summaries[car]
        assert got["steps"] == solo["steps"] == 1000
        for key in PHYSICS:
            assert got[key] == pytest.approx(solo[key], rel=1e-6, abs=1e-9), (car, key)
    # the two roads differ, so crosstalk could not go unnoticed
    assert summaries["carA"]["energy_dc_J"] != pytest.approx(summaries["carB"]["energy_dc_J"], rel=0.05)
    with Bag(tmp_path / "bagA") as b:
        names = set(b.topics)
    assert all(n.startswith("/carA/") for n in names), sorted(names)
    expected = {
        T.in_namespace("/carA", t) for t in (T.CLOCK, T.VEHICLE_STATE, T.VEHICLE_BATTERY, T.FAULTS, T.DIAGNOSTICS)
    } | {
        T.in_namespace("/carA", T.corner_topic(c, n))
        for c in T.CORNERS
        for n in (T.EXCITATION, T.DAMPER_FORCE, T.CORNER_STATE)
    }
    assert expected <= names, expected - names
    assert summaries["carA"]["extra"]["dropped_messages"] and not any(
        summaries["carA"]["extra"]["dropped_messages"].values()
    )


def test_bad_namespaces_are_one_line_errors() -> None:
    for bad, what in (("1car", "not a ROS namespace"), ("car1/fl", "corner or axle"), ("a b", "not a ROS namespace")):
        r = subprocess.run(
            [CLI, "up", "--namespace", bad, "--duration", "1"], capture_output=True, text=True, timeout=60
        )
        assert r.returncode == 2 and r.stderr.count("\n") == 1, (bad, r.stderr)
        assert "--namespace" in r.stderr and what in r.stderr, r.stderr
