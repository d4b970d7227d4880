"""Road-test analysis on synthetic bags with a known road (thesis §6.3, Eq. 2.43)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from regen_suspension.bags.analysis import analyze_bag, default_mapping, load_mapping
from regen_suspension.bags.cdr import BatchEncoder
from regen_suspension.bags.msgdefs import message_definition, parse_definition
from regen_suspension.bags.reader import Bag
from regen_suspension.bags.report import write_report
from regen_suspension.bags.synthetic import SyntheticRun, _template, simulate_corners, write_synthetic_bag
from regen_suspension.bags.writer import BagWriter
from regen_suspension.cli import main as cli_main
from regen_suspension.errors import UserError

RUN = SyntheticRun(duration_s=240.0, road_class="C", damping_Nspm=1500.0, eta_regen=0.42, seed=3)


@pytest.fixture(scope="module")
def synthetic_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    path = tmp_path_factory.mktemp("syn") / "road_c"
    truth = write_synthetic_bag(path, RUN)
    return path, truth


def test_analysis_identifies_road_class_and_G_r(synthetic_bag: tuple[Path, dict], tmp_path: Path) -> None:
    path, truth = synthetic_bag
    out = tmp_path / "report"
    code = cli_main(["analyze", str(path), "--out", str(out), "--json", str(tmp_path / "a.json")])
    assert code == 0
    doc = json.loads((tmp_path / "a.json").read_text())
    assert doc["road_class"] == "C"
    assert doc["G_r"] == pytest.approx(truth["G_r"], rel=0.15)
    for c in ("fl", "fr", "rl", "rr"):
        r = doc["corners"][c]
        assert r["power_suspension_mean_W"] == pytest.approx(truth["power_suspension_mean_W"][c], rel=0.01)
        assert r["power_regen_mean_W"] == pytest.approx(truth["power_regen_mean_W"][c], rel=0.01)
        assert r["eta_g"] == pytest.approx(RUN.eta_regen, rel=0.01)
        assert r["G_r"] == pytest.approx(truth["G_r"], rel=0.15)
        fit = r["one_dof_model"]
        assert fit["r2"] > 0.95  # the 1-DOF body model explains the body acceleration
        assert fit["resonance_measured_Hz"] == pytest.approx(fit["natural_frequency_Hz"], rel=0.25)
        assert r["damping_estimate_Nspm"] == pytest.approx(RUN.damping_Nspm, rel=0.02)
        assert 0.1 < r["comfort_aw_rms_mps2"] < 3.0
        assert 0.0 < r["road_holding_rms"] < 1.0
    assert doc["axles"]["front"]["eta_g"] == pytest.approx(RUN.eta_regen, rel=0.01)
    assert doc["co2_saving_g_per_km"] > 0
    assert [f["name"] for f in doc["faults"]] == ["OVERTEMPERATURE", "OVERTEMPERATURE"]
    report = (out / "report.md").read_text()
    assert "class **C**" in report
    for png in ("powers.png", "one_dof_model.png", "operating_points.png", "faults.png"):
        assert (out / png).stat().st_size > 1000


def _imu_bag(path: Path) -> float:
    """A 'real car' bag: Imu accelerometers on body and hub of RR, a stroke sensor in mm, regen power."""
    from regen_suspension.physics.road import iso_class

    run = SyntheticRun(duration_s=240.0, road_class="D", seed=5)
    sim = simulate_corners(run)
    from scipy.signal import butter, sosfiltfilt

    aa = butter(6, 40.0, fs=500.0, output="sos")
    w = BagWriter(path)
    enc = {}
    for topic, typename, frame in (
        ("/imu/body_rr", "sensor_msgs/msg/Imu", "body"),
        ("/imu/hub_rr", "sensor_msgs/msg/Imu", "hub"),
        ("/sensors/stroke_rr", "std_msgs/msg/Float64", None),
        ("/ecu/rear/power_right", "std_msgs/msg/Float64", None),
    ):
        w.add_topic(topic, typename)
        tmpl = _template(typename, **({"header.frame_id": frame} if frame else {}))
        enc[topic] = BatchEncoder(parse_definition(typename, message_definition(typename)[0]), typename, tmpl)
    idx = np.arange(0, sim["t"].size, 2)  # 250 Hz data acquisition
    lt = 1_000_000_000_000 + np.round(sim["t"][idx] * 1e9).astype(np.int64)
    j = 3
    w.write_many(
        "/imu/body_rr",
        lt,
        enc["/imu/body_rr"].encode(idx.size, {"linear_acceleration.z": sosfiltfilt(aa, sim["a_s"][:, j])[idx]}),
    )
    w.write_many(
        "/imu/hub_rr",
        lt + 1000,
        enc["/imu/hub_rr"].encode(idx.size, {"linear_acceleration.z": sosfiltfilt(aa, sim["a_u"][:, j])[idx]}),
    )
    w.write_many(
        "/sensors/stroke_rr",
        lt + 2000,
        enc["/sensors/stroke_rr"].encode(idx.size, {"data": 1000.0 * sim["stroke"][idx, j]}),
    )
    w.write_many(
        "/ecu/rear/power_right",
        lt + 3000,
        enc["/ecu/rear/power_right"].encode(idx.size, {"data": sim["power_dc"][idx, j]}),
    )
    w.close()
    return iso_class("D").G_r


def test_mapping_file_points_analysis_at_other_topics(tmp_path: Path) -> None:
    G_r = _imu_bag(tmp_path / "car")
    mapping = tmp_path / "car.yaml"
    mapping.write_text(
        """
speed: 9.7222222           # m/s (cruise control, 35 km/h)
corners:
  rr:
    axle: rear
    body_acceleration: {topic: /imu/body_rr, field: linear_acceleration.z}
    hub_acceleration: {topic: /imu/hub_rr, field: linear_acceleration.z}
    stroke: {topic: /sensors/stroke_rr, field: data, scale: 0.001}   # mm -> m
    power_regen: {topic: /ecu/rear/power_right, field: data}
"""
    )
    with Bag(tmp_path / "car") as bag:
        res = analyze_bag(bag, load_mapping(mapping))
    doc = res.to_json()
    r = doc["corners"]["rr"]
    assert "1-DOF" in r["power_suspension_source"]
    assert doc["road_class"] == "D"
    assert doc["G_r"] == pytest.approx(G_r, rel=0.15)
    assert r["eta_g"] == pytest.approx(0.45, rel=0.1)
    assert r["one_dof_model"]["r2"] > 0.9


def test_bad_mapping_and_foreign_bag_are_one_line_errors(
    synthetic_bag: tuple[Path, dict], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = synthetic_bag
    bad = tmp_path / "bad.yaml"
    bad.write_text("corners:\n  rr:\n    stroke: {topic: /vehicle/state, field: nosuchfield}\n")
    typo = tmp_path / "typo.yaml"
    typo.write_text("corner: {}\n")
    other = tmp_path / "other"
    w = BagWriter(other)
    w.add_topic("/chatter", "std_msgs/msg/Float64")
    w.write("/chatter", 1, b"\x00\x01\x00\x00" + b"\x00" * 8)
    w.close()
    for args in (
        ["analyze", str(path), "--mapping", str(bad), "--out", str(tmp_path / "o")],
        ["analyze", str(path), "--mapping", str(typo), "--out", str(tmp_path / "o")],
        ["analyze", str(other), "--out", str(tmp_path / "o")],
        ["analyze", str(tmp_path / "missing"), "--out", str(tmp_path / "o")],
    ):
        assert cli_main(args) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err, err
    with pytest.raises(UserError):
        load_mapping(typo)


def test_parameter_changes_while_recording_are_listed_and_flagged(tmp_path: Path) -> None:
    """A damping change mid-run (``param set``) is in /parameter_events: the analysis names it, the
    report says the statistics mix the settings; the declarations at start-up are not changes."""
    run = SyntheticRun(
        duration_s=20.0,
        seed=5,
        parameter_events=(
            (7.5, "/fl/corner_controller", "damping.ceq", 8.0),
            (12.25, "/rr/corner_controller", "damping.ceq", 3.0),
        ),
    )
    write_synthetic_bag(tmp_path / "bag", run)
    with Bag(tmp_path / "bag") as bag:
        res = analyze_bag(bag, default_mapping())
    doc = res.to_json()
    changes = doc["parameter_changes"]
    assert [(c["node"], c["parameter"], c["value"], c["change"]) for c in changes] == [
        ("/fl/corner_controller", "damping.ceq", 8.0, "changed"),
        ("/rr/corner_controller", "damping.ceq", 3.0, "changed"),
    ]
    # on the signals' time base (header stamps = sim time from 0)
    assert [c["t_s"] for c in changes] == pytest.approx([7.5, 12.25], abs=0.01)
    assert any("2 parameter change(s) while recording" in w for w in doc["warnings"]), doc["warnings"]
    report = write_report(res, tmp_path / "out")
    text = report.read_text()
    assert "## Parameters changed during the recording" in text
    assert "| 7.50 | /fl/corner_controller | damping.ceq | 8.0 |" in text, text
    # bag info lists them too, on sim time
    from regen_suspension.bags.export import bag_info, format_info

    with Bag(tmp_path / "bag") as bag:
        info = bag_info(bag)
    assert [c["sim_time_s"] for c in info["parameter_changes"]] == pytest.approx([7.5, 12.25])
    shown = format_info(info)
    assert "Parameter changes: 2 (while recording)" in shown
    assert "  7.50 s sim  /fl/corner_controller damping.ceq = 8.0" in shown, shown


def test_a_parameter_event_decodes_whatever_serialized_it_and_a_damaged_one_is_named() -> None:
    from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterType, ParameterValue
    from rclpy.serialization import serialize_message

    from regen_suspension.bags.params import decode_parameter_event

    ev = ParameterEvent(node="/rr/corner_controller")
    ev.stamp.sec, ev.stamp.nanosec = 3, 250_000_000
    ev.new_parameters.append(Parameter(name="declared", value=ParameterValue(type=ParameterType.PARAMETER_BOOL)))
    for name, value in (
        ("damping.mode", ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="skyhook")),
        ("gains", ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[0.5, 2.0])),
        ("n", ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=-7)),
    ):
        ev.changed_parameters.append(Parameter(name=name, value=value))
    ev.deleted_parameters.append(Parameter(name="old"))
    data = bytes(serialize_message(ev))
    stamp, node, changed, deleted = decode_parameter_event(data)
    assert (stamp, node) == (3_250_000_000, "/rr/corner_controller")
    assert changed == [("damping.mode", "skyhook"), ("gains", [0.5, 2.0]), ("n", -7)]
    assert deleted == [("old", None)]
    with pytest.raises(ValueError, match=r"ends inside the message|runs past the end"):
        decode_parameter_event(data[:40])


#: a /parameter_events message as a running corner published it (rmw_fastrtps), recorded by ``up --bag``
#: while ``param set fl damping.ceq 8`` ran at 12.55 s of sim time
_RECORDED_EVENT = bytes.fromhex(
    "000100000c0000008055c820160000002f666c2f636f726e65725f636f6e74726f6c6c657200000000000000010000000c000000"
    "64616d70696e672e6365710003007a0000000000000000000000000000002040010000000000f03f000000000000000000000000"
    "000000000000000000000000"
)


def test_a_recorded_parameter_event_decodes() -> None:
    from regen_suspension.bags.params import decode_parameter_event

    assert decode_parameter_event(_RECORDED_EVENT) == (
        12_550_000_000,
        "/fl/corner_controller",
        [("damping.ceq", 8.0)],
        [],
    )
