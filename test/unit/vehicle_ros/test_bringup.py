"""The node table, the launch file generated from it, console scripts and the parameter file."""

from __future__ import annotations

import ast
from pathlib import Path

from regen_suspension import bringup, topics
from regen_suspension.config import load_yaml

REPO = Path(__file__).resolve().parents[3]


def _launch_nodes() -> list[dict[str, object]]:
    """The launch file's node table (its ``NODES`` literal)."""
    tree = ast.parse((REPO / "launch" / "vehicle.launch.py").read_text())
    table = next(
        a.value
        for a in tree.body
        if isinstance(a, ast.Assign) and any(getattr(t, "id", None) == "NODES" for t in a.targets)
    )
    return [
        {"executable": e, "name": n, "namespace": ns, "conditional": opt} for e, n, ns, opt in ast.literal_eval(table)
    ]


def test_node_table_is_the_architecture_graph() -> None:
    fqns = [n.fqn for n in bringup.NODE_TABLE]
    assert fqns == [
        "/fl/corner_controller",
        "/fr/corner_controller",
        "/rl/corner_controller",
        "/rr/corner_controller",
        "/front/axle_ecu",
        "/rear/axle_ecu",
        "/road_vehicle",
        "/bag_logger",
    ]
    assert [n.fqn for n in bringup.vehicle_nodes(bag=False)] == fqns[:7]
    assert [n.fqn for n in bringup.vehicle_nodes(bag=True)] == fqns
    assert bringup.ros_args(bringup.NODE_TABLE[0], ["a.yaml", "b.yaml"]) == [
        "--ros-args",
        "-r",
        "__ns:=/fl",
        "--params-file",
        "a.yaml",
        "--params-file",
        "b.yaml",
    ]


def test_launch_file_matches_the_node_table() -> None:
    got = _launch_nodes()
    want = [
        {"executable": n.executable, "name": n.name, "namespace": n.namespace, "conditional": n.optional}
        for n in bringup.NODE_TABLE
    ]
    assert got == want
    # and it is what the generator writes (modulo formatting)
    assert ast.dump(ast.parse(bringup.render_launch_file())) == ast.dump(
        ast.parse((REPO / "launch" / "vehicle.launch.py").read_text())
    )


def test_every_node_has_a_console_script_and_main() -> None:
    import importlib

    setup_text = (REPO / "setup.py").read_text()
    for n in bringup.NODE_TABLE:
        if n.optional and not bringup.bag_logger_available():
            continue
        assert f'"{n.executable} = {n.module}:main"' in setup_text, n.executable
        assert callable(importlib.import_module(n.module).main)


def test_parameter_file_covers_every_declared_parameter() -> None:
    from regen_suspension.nodes.axle_ecu import ECU_PARAMETERS
    from regen_suspension.nodes.corner_controller import CORNER_PARAMETERS
    from regen_suspension.nodes.road_vehicle import ROAD_VEHICLE_PARAMETERS

    data = load_yaml(REPO / "config" / bringup.DEFAULT_PARAMS_FILE)
    sections = {
        f"/**/{topics.NODE_CORNER_CONTROLLER}": CORNER_PARAMETERS,
        f"/**/{topics.NODE_AXLE_ECU}": ECU_PARAMETERS,
        f"/{topics.NODE_ROAD_VEHICLE}": ROAD_VEHICLE_PARAMETERS,
    }
    assert data["/**"]["ros__parameters"]["use_sim_time"] is True
    for section, specs in sections.items():
        values = data[section]["ros__parameters"]
        assert set(values) == {s.name for s in specs}, section
        for s in specs:
            v = values[s.name]
            assert type(v) is type(s.default), f"{section} {s.name}: {v!r}"
            assert s.check(v) is None, s.check(v)
