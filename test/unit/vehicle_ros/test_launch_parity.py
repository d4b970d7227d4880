"""launch/vehicle.launch.py against ``up``: the same nodes, arguments and start-up gates, shutdown on road_vehicle's exit.

launch and launch_ros are not installable from the package index, so the generated
file runs here against small stand-ins of the launch classes that record what they
were given; what it builds is compared with ``up``'s node table and overrides.
"""

from __future__ import annotations

import re
import sys
import types
from pathlib import Path
from typing import Any

import pytest
import yaml

from regen_suspension import bringup

REPO = Path(__file__).resolve().parents[3]
LAUNCH_FILE = REPO / "launch" / "vehicle.launch.py"


class Recorded:
    """Any launch class: keeps its arguments."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args = args
        self.kwargs = kwargs


def _stub_classes() -> dict[str, Any]:
    return {
        name: type(name, (Recorded,), {})
        for name in (
            "DeclareLaunchArgument",
            "OpaqueFunction",
            "RegisterEventHandler",
            "Shutdown",
            "IfCondition",
            "OnProcessExit",
            "LaunchConfiguration",
            "Node",
            "LaunchDescription",
        )
    }


@pytest.fixture()
def launch_module(monkeypatch: pytest.MonkeyPatch) -> tuple[types.ModuleType, dict[str, Any]]:
    classes = _stub_classes()
    where = {
        "launch": ("LaunchDescription",),
        "launch.actions": ("DeclareLaunchArgument", "OpaqueFunction", "RegisterEventHandler", "Shutdown"),
        "launch.conditions": ("IfCondition",),
        "launch.event_handlers": ("OnProcessExit",),
        "launch.substitutions": ("LaunchConfiguration",),
        "launch_ros.actions": ("Node",),
        "launch_ros": (),
        "ament_index_python.packages": (),
    }
    for mod, names in where.items():
        m = types.ModuleType(mod)
        for n in names:
            setattr(m, n, classes[n])
        if mod == "ament_index_python.packages":
            m.get_package_share_directory = lambda pkg: f"/opt/share/{pkg}"  # type: ignore[attr-defined]
        monkeypatch.setitem(sys.modules, mod, m)
    module = types.ModuleType("vehicle_launch")
    exec(compile(LAUNCH_FILE.read_text(), str(LAUNCH_FILE), "exec"), module.__dict__)
    return module, classes


def _context(**config: str) -> Any:
    ctx = types.SimpleNamespace()
    ctx.launch_configurations = {"params_file": "/opt/share/regen_suspension/config/nodes.yaml", **config}
    return ctx


def test_the_launch_file_is_generated() -> None:
    assert LAUNCH_FILE.read_text() == _formatted(bringup.render_launch_file())


def _formatted(text: str) -> str:
    import subprocess

    ruff = Path(sys.executable).parent / "ruff"
    r = subprocess.run(
        [str(ruff), "format", "--stdin-filename", str(LAUNCH_FILE), "-"],
        input=text,
        text=True,
        capture_output=True,
        cwd=REPO,
        check=True,
    )
    return r.stdout


def test_launch_arguments_are_ups_options(launch_module: tuple[types.ModuleType, dict[str, Any]]) -> None:
    from regen_suspension.commands import up

    module, classes = launch_module
    desc = module.generate_launch_description()
    assert isinstance(desc, classes["LaunchDescription"])
    actions = desc.args[0]
    declared = {
        a.args[0]: a.kwargs["default_value"] for a in actions if isinstance(a, classes["DeclareLaunchArgument"])
    }
    assert {"road", "speed", "duration", "seed", "pace", "bag", "params_file", "summary_path"} <= set(declared)
    assert declared["params_file"] == "/opt/share/regen_suspension/config/nodes.yaml" and declared["bag"] == "false"
    # the overriding arguments are exactly up's: launch argument -> /road_vehicle parameter
    assert {a: n for a, n, _ in module.ROAD_VEHICLE_ARGUMENTS} == up._RV_OPTIONS
    assert all(declared[a] == "" for a in up._RV_OPTIONS)  # empty: the parameter file decides, as up without the flag


def _started(module: types.ModuleType, classes: dict[str, Any], **config: str) -> list[Any]:
    """What the launch description's one OpaqueFunction starts for these launch arguments."""
    actions = module.generate_launch_description().args[0]
    assert not [a for a in actions if isinstance(a, classes["Node"])]  # every node is built by the function
    (opaque,) = [a for a in actions if isinstance(a, classes["OpaqueFunction"])]
    started: list[Any] = opaque.kwargs["function"](_context(**config))
    return started


def _fqn(n: Any) -> str:
    ns = n.kwargs["namespace"]
    return f"/{ns}/{n.kwargs['name']}" if ns else f"/{n.kwargs['name']}"


@pytest.mark.parametrize("prefix", ["", "car1", "fleet/car2"])
def test_launch_nodes_are_ups_node_table_and_end_with_road_vehicle(
    launch_module: tuple[types.ModuleType, dict[str, Any]], prefix: str
) -> None:
    module, classes = launch_module
    from regen_suspension.config import find_config

    config = {"params_file": str(find_config(bringup.DEFAULT_PARAMS_FILE))} if prefix else {}
    started = _started(
        module, classes, bag="false", summary_path="s.json", namespace=f"/{prefix}" if prefix else "", **config
    )
    nodes = [a for a in started if isinstance(a, classes["Node"])]
    (handler,) = [a for a in started if isinstance(a, classes["RegisterEventHandler"])]
    on_exit = handler.args[0]
    rv = on_exit.kwargs["target_action"]
    assert isinstance(on_exit, classes["OnProcessExit"]) and rv.kwargs["name"] == "road_vehicle"
    assert [type(a).__name__ for a in on_exit.kwargs["on_exit"]] == ["Shutdown"]

    launched = {_fqn(n): n for n in nodes}
    table = {n.fqn: n for n in bringup.vehicle_nodes(bag=True, prefix=prefix)}
    assert set(launched) == set(table)
    for name, spec in table.items():
        n = launched[name]
        assert n.kwargs["executable"] == spec.executable and n.kwargs["package"] == bringup.PACKAGE
        assert ("condition" in n.kwargs) == spec.optional, name
    files = {n.kwargs["parameters"][0] for n in nodes}
    assert len(files) == 1  # one parameter file for every node
    if not prefix:
        assert files == {"/opt/share/regen_suspension/config/nodes.yaml"}


def test_a_namespaced_launch_moves_the_parameter_files_node_sections_as_up_does(
    launch_module: tuple[types.ModuleType, dict[str, Any]], tmp_path: Path
) -> None:
    from regen_suspension.config import find_config, load_yaml

    module, classes = launch_module
    installed = find_config(bringup.DEFAULT_PARAMS_FILE)
    started = _started(module, classes, params_file=str(installed), namespace="car1")
    (moved,) = {n.kwargs["parameters"][0] for n in started if isinstance(n, classes["Node"])}
    got = load_yaml(moved)
    assert got == bringup.namespaced_params(load_yaml(installed), "car1")
    assert "/car1/road_vehicle" in got and "/car1/bag_logger" in got and "/**/corner_controller" in got
    assert all(k.startswith(("/car1/", "/**")) for k in got)
    # the same file up --namespace writes into its run directory
    assert load_yaml(bringup.namespaced_params_file(str(installed), "car1", str(tmp_path))) == got


@pytest.mark.parametrize("bad", ["1car", "car1/fl", "a b"])
def test_a_bad_launch_namespace_is_refused_naming_it(
    launch_module: tuple[types.ModuleType, dict[str, Any]], bad: str
) -> None:
    module, classes = launch_module
    with pytest.raises(ValueError, match=re.escape(bad)):
        _started(module, classes, namespace=bad)


@pytest.mark.parametrize(
    ("options", "config", "bag", "logger"),
    [
        ({}, {}, False, None),
        (
            {"road": "D", "speed": 80.0, "duration": 5.0, "seed": 3, "pace": 1.0, "deadline": 0.2},
            {"road": "d", "speed": "80", "duration": "5", "seed": "3", "pace": "1", "deadline": "0.2"},
            False,
            None,
        ),
        ({"duration": 20.0}, {"duration": "20.0"}, True, None),
        # a logger that leaves out lockstep topics: neither gates on them (bringup.recording_gates)
        ({"duration": 20.0}, {"duration": "20.0"}, True, {"exclude": ["/clock", "/fl/excitation"]}),
        ({}, {"namespace": "car1"}, True, {"topics": ["/car1/vehicle/state"]}),
    ],
)
def test_road_vehicle_gets_the_values_and_gates_up_sets(
    launch_module: tuple[types.ModuleType, dict[str, Any]],
    options: dict[str, Any],
    config: dict[str, str],
    bag: bool,
    logger: dict[str, Any] | None,
    tmp_path: Path,
) -> None:
    from regen_suspension.commands.up import UpOptions, _overrides
    from regen_suspension.config import load_yaml

    module, _classes = launch_module
    summary = Path("/tmp/run/summary.json")
    params = load_yaml(REPO / "config" / "nodes.yaml")
    if logger:
        params["/bag_logger"]["ros__parameters"].update(logger)
    params_file = tmp_path / "nodes.yaml"
    params_file.write_text(yaml.safe_dump(params))
    prefix = config.get("namespace", "")
    # the same gates as up, less the subscriber up adds itself (its monitor): a launch has none
    opts = UpOptions(**options, bag="b" if bag else None)
    gates = bringup.recording_gates(params, prefix) if bag else None
    want = _overrides(opts, summary, "b" if bag else None, prefix, monitor=False, gates=gates)
    got = module.road_vehicle_overrides(
        {**config, "bag": "true" if bag else "false", "summary_path": str(summary), "params_file": str(params_file)}
    )
    if logger:
        assert got["startup_subscribers"] == 1 and got["recorder_window"] == 0.0
    # the logger's end of the ClockRecord hand-over, as up sets it
    logger_got = module.bag_logger_overrides(
        {**config, "bag": "true" if bag else "false", "params_file": str(params_file)}
    )
    logger_want = want.get(f"/{prefix}/bag_logger" if prefix else "/bag_logger", {}).get("ros__parameters", {})
    assert logger_got == {k: v for k, v in logger_want.items() if k != "output"}  # the launch has no output
    assert got == want[f"/{prefix}/road_vehicle" if prefix else "/road_vehicle"]["ros__parameters"]
    assert {type(v) for k, v in got.items() if k in ("speed_kmh", "duration", "pace")} <= {float}


def test_road_vehicle_exits_after_its_run_by_default() -> None:
    from regen_suspension.config import load_yaml
    from regen_suspension.nodes.road_vehicle import ROAD_VEHICLE_PARAMETERS

    spec = next(s for s in ROAD_VEHICLE_PARAMETERS if s.name == "exit_on_complete")
    assert spec.default is True and spec.read_only
    values = load_yaml(REPO / "config" / "nodes.yaml")["/road_vehicle"]["ros__parameters"]
    assert values["exit_on_complete"] is True
