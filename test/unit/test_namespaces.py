"""Vehicle namespaces (issue 11, item 9): the prefix a node's namespace carries, valid prefixes, and
the parameter file moved under one (no ROS graph)."""

from __future__ import annotations

import pytest

from regen_suspension import bringup, topics


def test_a_node_namespace_splits_into_the_vehicle_prefix_and_its_corner_or_axle() -> None:
    assert topics.vehicle_prefix("/fl", topics.CORNERS) == ("", "fl")
    assert topics.vehicle_prefix("/car1/fl", topics.CORNERS) == ("/car1", "fl")
    assert topics.vehicle_prefix("/fleet/car1/rear/", topics.AXLES) == ("/fleet/car1", "rear")
    for bad in ("/", "/car1", "/fl/car1", "/front"):
        with pytest.raises(ValueError, match="must end in one of fl, fr, rl, rr"):
            topics.vehicle_prefix(bad, topics.CORNERS)
    assert topics.in_namespace("/car1", topics.CLOCK) == "/car1/clock"
    assert topics.in_namespace("/", topics.VEHICLE_STATE) == "/vehicle/state"
    assert topics.in_namespace("car1/", topics.corner_topic("fl", topics.CORNER_STATE)) == "/car1/fl/state"


def test_vehicle_namespaces_are_checked_and_move_every_node() -> None:
    assert bringup.check_namespace("/car1/") == "car1"
    assert bringup.check_namespace("fleet/car_2") == "fleet/car_2"
    for bad in ("", "/", "1car", "car 1", "car1//x", "car1/fl", "front"):
        with pytest.raises(ValueError):
            bringup.check_namespace(bad)
    nodes = bringup.vehicle_nodes(bag=True, prefix="car1")
    assert {n.fqn for n in nodes} == {f"/car1{n.fqn}" for n in bringup.vehicle_nodes(bag=True)}
    assert {n.label for n in nodes} == {n.label for n in bringup.vehicle_nodes(bag=True)}  # log file names
    corner = next(n for n in nodes if n.namespace == "fl")
    assert bringup.ros_args(corner, ["p.yaml"]) == ["--ros-args", "-r", "__ns:=/car1/fl", "--params-file", "p.yaml"]


def test_the_parameter_file_moves_under_the_prefix_but_wildcards_stay() -> None:
    params = {
        "/**": {"ros__parameters": {"use_sim_time": True}},
        "/**/corner_controller": {"ros__parameters": {"calibration": "prototype"}},
        "/road_vehicle": {"ros__parameters": {"duration": 5.0}},
        "/fl/corner_controller": {"ros__parameters": {"damping.mode": "linear"}},
    }
    moved = bringup.namespaced_params(params, "car1")
    assert set(moved) == {"/**", "/**/corner_controller", "/car1/road_vehicle", "/car1/fl/corner_controller"}
    assert moved["/car1/road_vehicle"] == params["/road_vehicle"]
