"""The bag logger's topic selection and the start gates ``up --bag`` derives from it.

A gate on a topic the logger does not record can never open: the vehicle then waited its whole
``startup_timeout`` (30 s) and started with every corner counted as lost (fail-safe damping).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from regen_suspension import bringup, topics
from regen_suspension.bags.selection import TopicSelection
from regen_suspension.commands.up import UpOptions, _overrides
from regen_suspension.config import load_yaml
from regen_suspension.errors import UserError

REPO = Path(__file__).resolve().parents[3]
EXCITATIONS = [topics.corner_topic(c, topics.EXCITATION) for c in topics.CORNERS]
REPLIES = [topics.corner_topic(c, topics.DAMPER_FORCE) for c in topics.CORNERS]


def _logger(**values: object) -> dict[str, object]:
    return {"/bag_logger": {"ros__parameters": dict(values)}}


@pytest.mark.parametrize(
    ("values", "namespace", "topic", "recorded"),
    [
        ({}, "/", "/fl/excitation", True),
        ({}, "/", "/_hidden/x", False),
        ({"include_hidden": True}, "/", "/_hidden/x", True),
        ({"exclude": ["/clock"]}, "/", "/clock", False),
        ({"exclude": ["/clock"]}, "/", "/fl/excitation", True),
        ({"topics": ["/vehicle/state"]}, "/", "/vehicle/state", True),
        ({"topics": ["/vehicle/state"]}, "/", "/clock", False),
        ({"topics": ["/_h"], "include_hidden": False}, "/", "/_h", True),  # named topics are recorded
        ({"topics": ["/a"], "exclude": ["/a"]}, "/", "/a", False),  # exclude wins
        ({}, "/car1", "/car1/clock", True),
        ({}, "/car1", "/clock", False),  # a logger in a namespace records that vehicle only
        ({}, "/car1", "/car10/clock", False),
        ({"topics": [""], "exclude": [""]}, "/", "/clock", True),  # rclpy's typed empty lists
    ],
)
def test_topic_selection(values: dict[str, object], namespace: str, topic: str, recorded: bool) -> None:
    assert TopicSelection.from_parameters(values, namespace).records(topic) is recorded


@pytest.mark.parametrize(
    ("values", "key"),
    [({"topics": "/clock"}, "topics"), ({"exclude": [1]}, "exclude"), ({"include_hidden": "yes"}, "include_hidden")],
)
def test_a_bad_selection_is_refused_naming_the_parameter(values: dict[str, object], key: str) -> None:
    with pytest.raises(UserError, match=f"parameter {key}:"):
        TopicSelection.from_parameters(values)


def test_the_shipped_logger_records_every_lockstep_topic_so_every_gate_waits_for_it() -> None:
    gates = bringup.recording_gates(load_yaml(REPO / "config" / "nodes.yaml"))
    # /clock, the excitations and the replies from the vehicle's ClockRecords: the first step waits for
    # the record subscription, not for the logger on each excitation
    # ... and the logger subscribes to those records once matched with the publishers of the topics that
    # other processes publish from step 0 (the corners' state, the axles' power)
    published = ("/fl/state", "/fr/state", "/rl/state", "/rr/state", "/front/power", "/rear/power")
    assert gates == bringup.RecordingGates(
        1, 1, bringup.RECORDER_WINDOW_S, (), lockstep_record=True, startup_topics=published
    )
    assert gates.notes() == [] and gates.clock_record
    # in one process too: the in-process corners encode their replies for the vehicle's records
    in_process = bringup.recording_gates({}, "car1", in_process_corners=True)
    assert in_process == gates._replace(startup_topics=tuple(f"/car1{t}" for t in published))
    assert in_process.notes() == [] and in_process.clock_record
    # only the topics the logger records
    assert bringup.recording_gates(_logger(exclude=["/fr/state", "/rear/power"])).startup_topics == (
        "/fl/state",
        "/rl/state",
        "/rr/state",
        "/front/power",
    )


def test_a_left_out_excitation_opens_the_start_gate_without_the_logger() -> None:
    # without /clock there are no records: the logger subscribes to the lockstep topics it records
    no_clock = _logger(exclude=["/rr/excitation", "/clock"])
    gates = bringup.recording_gates(no_clock, in_process_corners=True)
    assert gates.startup_subscribers == 1 and gates.unrecorded == ("/clock", "/rr/excitation")
    assert not gates.lockstep_record and gates.battery_subscribers == 1
    assert any("/rr/excitation" in n for n in gates.notes()) and any("start late" in n for n in gates.notes())
    # with /clock, in one process or not: the other seven come in the vehicle's records, gated by their subscription
    for in_process in (False, True):
        gates = bringup.recording_gates(_logger(exclude=["/rr/excitation"]), in_process_corners=in_process)
        assert gates.lockstep_record and gates.startup_subscribers == 1
        assert gates.recorder_window_s == bringup.RECORDER_WINDOW_S
        assert [n for n in gates.notes() if "start late" in n] == []


def test_left_out_replies_matter_only_to_in_process_corners_without_records() -> None:
    no_clock = _logger(exclude=[*REPLIES[:1], "/clock"])
    assert bringup.recording_gates(no_clock, in_process_corners=True).startup_subscribers == 1
    assert bringup.recording_gates(no_clock).startup_subscribers == 2  # separate processes: not a gate
    # with records: the other seven from the vehicle's records, the first step gated by their subscription
    params = _logger(exclude=REPLIES[:1])
    for in_process in (False, True):
        gates = bringup.recording_gates(params, in_process_corners=in_process)
        assert gates.lockstep_record and gates.startup_subscribers == 1 and gates.notes()[1:] == []


def test_no_clock_in_the_bag_means_no_back_pressure() -> None:
    gates = bringup.recording_gates({"/**": {"ros__parameters": {"exclude": ["/car1/clock"]}}}, "car1")
    assert gates.recorder_window_s == 0.0 and gates.unrecorded == ("/car1/clock",) and not gates.clock_record
    assert gates.startup_subscribers == 2 and not gates.lockstep_record  # no records without /clock
    assert any("held back" in n for n in gates.notes())


def test_a_logger_of_a_few_topics_gates_nothing() -> None:
    gates = bringup.recording_gates(_logger(topics=["/vehicle/state", "/faults"]))
    assert gates.startup_subscribers == 1 and gates.battery_subscribers == 0 and gates.recorder_window_s == 0.0
    assert set(gates.unrecorded) == {topics.CLOCK, topics.VEHICLE_BATTERY, *EXCITATIONS, *REPLIES}


def test_up_writes_the_gates_of_the_users_logger_section() -> None:
    opts = UpOptions(bag="b", duration=1.0)
    summary = Path("/tmp/run/summary.json")
    default = _overrides(opts, summary, "b", gates=bringup.recording_gates(load_yaml(REPO / "config" / "nodes.yaml")))
    assert _overrides(opts, summary, "b") == default  # no gates given: a logger that records everything
    rv = default["/road_vehicle"]["ros__parameters"]
    assert rv["startup_subscribers"] == 1 and rv["recorder_window"] == bringup.RECORDER_WINDOW_S
    assert rv["startup_battery_subscribers"] == len(topics.AXLES) + 2  # the ECUs, up's monitor, the logger
    # both ends of the ClockRecord hand-over, or neither
    logger = default["/bag_logger"]["ros__parameters"]
    assert rv["clock_record"] is True and logger["clock_record"] is True
    assert rv["lockstep_record"] is True and logger["lockstep_record"] is True
    assert logger["startup_topics"] == [*topics.corner_topics(topics.CORNER_STATE), "/front/power", "/rear/power"]
    few = _overrides(opts, summary, "b", gates=bringup.recording_gates(_logger(topics=["/vehicle/state"])))
    rv = few["/road_vehicle"]["ros__parameters"]
    assert rv["startup_subscribers"] == 1 and rv["recorder_window"] == 0.0
    assert rv["startup_battery_subscribers"] == len(topics.AXLES) + 1
    assert few["/bag_logger"]["ros__parameters"] == {
        "output": "b",
        "clock_record": False,
        "lockstep_record": False,
        "startup_topics": [""],  # none (a string array parameter cannot be empty)
    }
    assert rv["clock_record"] is False and rv["lockstep_record"] is False


def test_up_refuses_a_logger_selection_that_is_not_a_list_before_starting_anything(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import yaml

    from regen_suspension.cli import main

    cfg = tmp_path / "nodes.yaml"
    cfg.write_text(yaml.safe_dump(_logger(topics="/vehicle/state")))
    assert main(["up", "--bag", str(tmp_path / "bag"), "--config", str(cfg), "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(cfg) in err and "bag_logger" in err and "parameter topics" in err, err
    assert not (tmp_path / "bag").exists()
