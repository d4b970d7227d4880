"""Pure helpers of the graph verbs (topic, node, interface, param dump/load, run's -p) without a graph."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from regen_suspension.commands import _graph
from regen_suspension.errors import UserError

REPO = Path(__file__).resolve().parents[3]
CLI = [sys.executable, "-m", "regen_suspension.cli"]


def test_rate_window_gives_rate_min_max_and_std() -> None:
    w = _graph.RateWindow(5)
    assert w.stats() is None
    for t in (0.0, 0.1, 0.2, 0.3, 0.5, 0.7):  # window 5: 0.1 .. 0.7
        w.add(t)
    rate, lo, hi, std, n = w.stats() or (0, 0, 0, 0, 0)
    assert n == 5 and rate == pytest.approx(4 / 0.6) and lo == pytest.approx(0.1) and hi == pytest.approx(0.2)
    assert std == pytest.approx(0.05)
    text = _graph.format_rate((10.0, 0.1, 0.1, 0.0, 11))
    assert text == "average rate: 10.000\n\tmin: 0.100s max: 0.100s std dev: 0.00000s window: 11"
    same = _graph.RateWindow(3)
    same.add(1.0)
    same.add(1.0)
    assert same.stats() is None  # no time span (sim time that did not advance)


@pytest.mark.parametrize(
    ("pattern", "fqn", "hit"),
    [
        ("/**", "/road_vehicle", True),
        ("/**", "/fl/corner_controller", True),
        ("/**/corner_controller", "/fl/corner_controller", True),
        ("/**/corner_controller", "/corner_controller", True),
        ("/**/corner_controller", "/front/axle_ecu", False),
        ("/fl/corner_controller", "/fl/corner_controller", True),
        ("/fl/corner_controller", "/fr/corner_controller", False),
        ("/*/corner_controller", "/fl/corner_controller", True),
        ("/*/corner_controller", "/car/fl/corner_controller", False),
        ("/fl/*", "/fl/corner_controller", True),
        ("road_vehicle", "/road_vehicle", True),
        ("/road_vehicle", "/bag_logger", False),
    ],
)
def test_parameter_file_keys_match_like_rcl(pattern: str, fqn: str, hit: bool) -> None:
    assert _graph.node_pattern_matches(pattern, fqn) is hit


def test_parameters_nest_and_flatten_round_trip() -> None:
    flat = {"damping.ceq": 20.0, "damping.mode": "linear", "use_sim_time": True, "a": 1, "a.b": 2}
    nested = _graph.nest_parameters(flat)
    assert nested["damping"] == {"ceq": 20.0, "mode": "linear"} and nested["a"] == 1 and nested["a.b"] == 2
    assert _graph.flatten_parameters(nested) == flat


def test_messages_as_yaml_csv_and_fields() -> None:
    from sensor_msgs.msg import BatteryState

    from regen_suspension_msgs.msg import CornerState

    m = BatteryState(voltage=48.5, location="trunk")
    m.header.stamp.sec = 3
    m.cell_voltage = [3.5, 3.75]
    text = _graph.format_yaml(m)
    assert text.startswith("header:\n  stamp:\n    sec: 3\n    nanosec: 0\n  frame_id: ''\nvoltage: 48.5")
    assert "cell_voltage:\n- 3.5\n- 3.75" in text and "location: trunk" in text
    assert _graph.format_yaml(_graph.get_field(m, ["header", "stamp", "sec"])) == "3"
    assert _graph.format_yaml(_graph.get_field(m, ["cell_voltage", "1"])) == "3.75"
    row = _graph.csv_values(m)
    assert row[:4] == ["3", "0", "", "48.5"] and "trunk" in row
    _graph.check_field(CornerState, ["corner", "id"], "/fl/state")
    _graph.check_field(BatteryState, ["cell_voltage", "0"], "/b")
    with pytest.raises(UserError, match=r"--field corner\.nope: /fl/state \(corner\) has no field 'nope'"):
        _graph.check_field(CornerState, ["corner", "nope"], "/fl/state")
    with pytest.raises(UserError, match="force is a float, not a message"):
        _graph.check_field(CornerState, ["force", "x"], "/fl/state")
    with pytest.raises(UserError, match="not a field path"):
        _graph.field_path("a..b")


def test_split_and_join_node_names() -> None:
    assert _graph.split_fqn("/fl/corner_controller") == ("corner_controller", "/fl")
    assert _graph.split_fqn("/road_vehicle") == ("road_vehicle", "/")
    assert _graph.join_fqn("road_vehicle", "/") == "/road_vehicle"
    assert _graph.join_fqn("axle_ecu", "/front") == "/front/axle_ecu"
    assert _graph.is_hidden_node(f"/{_graph.CLI_NODE_PREFIX}_12") and not _graph.is_hidden_node("/up_monitor")


def test_interface_show_expands_nested_types() -> None:
    from regen_suspension.commands.interface import find_interface, list_interfaces

    full, path = find_interface("geometry_msgs/PoseStamped")
    assert full == "geometry_msgs/msg/PoseStamped" and path.name == "PoseStamped.msg"
    assert find_interface("rcl_interfaces/GetParameters")[0] == "rcl_interfaces/srv/GetParameters"
    found = list_interfaces()
    assert "regen_suspension_msgs/msg/CornerState" in found["msg"]
    assert "regen_suspension_msgs/srv/CornerCommand" in found["srv"]
    for bad in ("os/msg/system", "../etc/passwd", "std_msgs/msg/Nope", "a/b/c/d", "std_msgs/foo/String"):
        with pytest.raises(UserError, match="interface"):
            find_interface(bad)


def test_interface_show_text() -> None:
    r = subprocess.run(
        [*CLI, "interface", "show", "geometry_msgs/msg/PoseStamped"], capture_output=True, text=True, cwd=REPO
    )
    assert r.returncode == 0, r.stderr
    assert "std_msgs/Header header\n\tbuiltin_interfaces/Time stamp\n\t\tint32 sec\n" in r.stdout
    assert "Pose pose\n\tPoint position\n\t\tfloat64 x\n" in r.stdout
    r = subprocess.run([*CLI, "interface", "show", "os/msg/system"], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "os/msg/system" in r.stderr


def test_param_dump_document_and_load_values(tmp_path: Path) -> None:
    import array

    import yaml

    from regen_suspension.commands.param import dump_document, load_values

    text = dump_document("/fl/corner_controller", {"damping.ceq": 20.0, "xs": array.array("d", [1.0, 2.0])})
    assert yaml.safe_load(text) == {
        "/fl/corner_controller": {"ros__parameters": {"damping": {"ceq": 20.0}, "xs": [1.0, 2.0]}}
    }
    f = tmp_path / "p.yaml"
    f.write_text(
        "/**:\n  ros__parameters: {use_sim_time: true, damping: {ceq: 1.0}}\n"
        "/**/corner_controller:\n  ros__parameters: {damping: {ceq: 2.0}}\n"
        "/front/axle_ecu:\n  ros__parameters: {state_timeout: 1.0}\n"
    )
    assert load_values(str(f), "/fl/corner_controller") == {"use_sim_time": True, "damping.ceq": 2.0}
    assert load_values(str(f), "/rear/axle_ecu") == {"use_sim_time": True, "damping.ceq": 1.0}
    f.write_text("/**/corner_controller:\n  ros__parameters: {a: 1}\n/front/axle_ecu:\n  ros__parameters: {}\n")
    with pytest.raises(
        UserError, match=r"p\.yaml: no section for /rear/axle_ecu \(sections: /\*\*/corner_controller, /front"
    ):
        load_values(str(f), "/rear/axle_ecu")
    with pytest.raises(UserError, match=r"q\.yaml: no such file"):
        load_values(str(tmp_path / "q.yaml"), "/x/y")


def test_run_makes_p_win_over_every_params_file(tmp_path: Path) -> None:
    from regen_suspension.commands.run import prepare_ros_args

    f = tmp_path / "f.yaml"
    a, b, c = "damping.ceq", "damping.coefficient", "damping.shunt_resistance"
    f.write_text(
        f"/**:\n  ros__parameters: {{{a}: 1.0}}\n/**/corner_controller:\n  ros__parameters: {{{b}: 1.0}}\n"
        f"/fl/corner_controller:\n  ros__parameters: {{{c}: 1.0}}\n/**/**:\n  ros__parameters: {{}}\n"
    )
    args = ["--ros-args", "-r", "__ns:=/fl", "-p", f"{a}:=2.0", "--params-file", str(f), "-p", f"{b}:=2.0"]
    args += ["-p", f"{c}:=2.0"]
    new, extra = prepare_ros_args(args, tmp_path)
    assert extra is not None and new[:5] == ["--ros-args", "-r", "__ns:=/fl", "--params-file", str(f)]
    assert new[-3:] == ["--ros-args", "--params-file", str(extra)]
    import yaml

    assert yaml.safe_load(extra.read_text()) == {"/**/**/**": {"ros__parameters": {a: 2.0, b: 2.0, c: 2.0}}}
    assert prepare_ros_args(["--ros-args", "-p", "a:=1"], tmp_path) == (["--ros-args", "-p", "a:=1"], None)
    # what rclpy makes of it: -p wins over the file's /**, /**/corner_controller and /fl/corner_controller
    script = (
        "import sys, rclpy; from rclpy.node import Node\n"
        "rclpy.init(args=sys.argv)\n"
        "n = Node('corner_controller', namespace='fl')\n"
        f"print([n.declare_parameter(k, 0.0).value for k in {[a, b, c]!r}])\n"
        "rclpy.shutdown()\n"
    )
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": "101"}
    r = subprocess.run([sys.executable, "-c", script, *new], capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "[2.0, 2.0, 2.0]", (r.stdout, r.stderr)
    r = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, env=env, timeout=60)
    assert r.stdout.strip() == "[1.0, 1.0, 1.0]", r.stdout  # plain rcl: the file wins


def _run_node_with_params_file(node: str, path: str) -> subprocess.CompletedProcess[str]:
    """``regen-suspension run NODE --ros-args --params-file PATH`` from the repository."""
    cmd = [*CLI, "run", node, "--ros-args", "--params-file", path]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, timeout=60)


def test_run_refuses_a_params_file_with_an_unknown_parameter(tmp_path: Path) -> None:
    """rcl would ignore the misspelt value and run with the default: run refuses it, naming it."""
    typo = tmp_path / "typo.yaml"
    typo.write_text("/fl/corner_controller:\n  ros__parameters:\n    dampin.ceq: 30.0\n")
    r = _run_node_with_params_file("corner_controller", str(typo))
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "typo.yaml" in r.stderr and "'dampin.ceq'" in r.stderr and "did you mean 'damping.ceq'" in r.stderr


def test_run_refuses_a_missing_params_file_in_one_line(tmp_path: Path) -> None:
    r = subprocess.run(
        [*CLI, "run", "corner_controller", "--ros-args", "--params-file", "config/nodes.yaml"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        timeout=60,
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "--params-file config/nodes.yaml: no such file" in r.stderr and "config path nodes" in r.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("- a\n- b\n")
    r = _run_node_with_params_file("road_vehicle", str(bad))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "bad.yaml" in r.stderr, r.stderr


def test_config_path_prints_the_installed_config(tmp_path: Path) -> None:
    r = subprocess.run(
        [*CLI, "config", "path", "nodes"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        timeout=60,
    )
    assert r.returncode == 0 and Path(r.stdout.strip()).is_file() and r.stdout.strip().endswith("nodes.yaml")
    r = subprocess.run([*CLI, "config", "path"], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert r.returncode == 0 and (Path(r.stdout.strip()) / "vehicle.yaml").is_file()
    r = subprocess.run([*CLI, "config", "path", "nope"], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "nope" in r.stderr


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["topic", "info", "/a b"], "topic '/a b' is not a valid topic name"),
        (["topic", "echo", "//x", "--once"], "topic '//x' is not a valid topic name"),
        (["topic", "hz", "/x", "--window", "0"], "--window"),
        (["topic", "echo", "/x", "--field", ".a"], "--field: '.a' is not a field path"),
        (["interface", "show", "std_msgs"], "interface 'std_msgs': not a type name"),
        (["param", "dump", "fl", "extra"], "param dump: unexpected argument 'extra'"),
        (["param", "load", "fl"], "param load: FILE is required"),
        (["config", "path", "../x"], "config path: '../x'"),
    ],
)
def test_bad_graph_input_is_one_line_and_exit_2(args: list[str], fragment: str) -> None:
    env = {**os.environ, "ROS_DOMAIN_ID": "101", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    r = subprocess.run([*CLI, *args], capture_output=True, text=True, cwd=REPO, env=env, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    assert fragment in r.stderr, r.stderr
