"""A ``--params-file`` as ROS users write it: ``5`` for a double parameter is 5.0 (issue 10, item 12).

rclpy alone refuses an integer for a parameter declared as a double; the nodes
take it as the double (as ``param set`` does). A value of a really wrong type is
still refused in one line naming the node and the parameter. The nodes are built
in this process with the file passed as their own ``--ros-args --params-file``,
through rcl's parser, as on the command line.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

__all__: list[str] = []


def _node(kind: str, namespace: str, params: Path) -> Any:
    from regen_suspension.nodes.axle_ecu import AxleEcuNode
    from regen_suspension.nodes.corner_controller import CornerControllerNode
    from regen_suspension.nodes.road_vehicle import RoadVehicleNode

    cls = {"corner": CornerControllerNode, "ecu": AxleEcuNode, "vehicle": RoadVehicleNode}[kind]
    return cls(namespace=namespace, cli_args=["--ros-args", "--params-file", str(params)])


# (node kind, namespace, YAML section, parameter, integer written, expected double)
CASES = [
    ("corner", "fl", "/fl/corner_controller", "damping.ceq", 5, 5.0),
    ("corner", "fl", "/**/corner_controller", "damping.coefficient", 1500, 1500.0),
    ("ecu", "front", "/front/axle_ecu", "power_rate_hz", 25, 25.0),
    ("ecu", "front", "/front/axle_ecu", "fl.damping.ceq", 7, 7.0),
    ("vehicle", "", "/road_vehicle", "speed_kmh", 80, 80.0),
    ("vehicle", "", "/road_vehicle", "battery.initial_soc", 1, 1.0),
]


@pytest.mark.parametrize(("kind", "ns", "section", "name", "given", "expected"), CASES, ids=[c[3] for c in CASES])
def test_an_integer_for_a_double_is_taken_as_the_double(
    ros: None, tmp_path: Path, kind: str, ns: str, section: str, name: str, given: int, expected: float
) -> None:
    from rclpy.parameter import Parameter

    f = tmp_path / "p.yaml"
    f.write_text(f"{section}:\n  ros__parameters:\n    {name}: {given}\n")
    node = _node(kind, ns, f)
    try:
        p = node.get_parameter(name)
        assert p.type_ == Parameter.Type.DOUBLE
        assert p.value == expected and isinstance(p.value, float)
        assert node.params[name] == expected
    finally:
        node.destroy_node()


WRONG = [
    ("corner", "fl", "/fl/corner_controller", "damping.ceq", "fast"),
    ("corner", "fl", "/fl/corner_controller", "damping.ceq", "true"),
    ("corner", "fl", "/fl/corner_controller", "damping.ceq", 501),  # an integer, out of range
    ("vehicle", "", "/road_vehicle", "road.seed", 1.5),  # a double for an integer stays refused
]


@pytest.mark.parametrize(("kind", "ns", "section", "name", "given"), WRONG, ids=[f"{c[3]}={c[4]}" for c in WRONG])
def test_a_wrong_type_is_refused_in_one_line_naming_the_parameter(
    ros: None, tmp_path: Path, kind: str, ns: str, section: str, name: str, given: object
) -> None:
    from regen_suspension.errors import UserError

    f = tmp_path / "p.yaml"
    f.write_text(f"{section}:\n  ros__parameters:\n    {name}: {given}\n")
    with pytest.raises(UserError) as exc:
        _node(kind, ns, f)
    text = str(exc.value)
    assert name in text and "\n" not in text, text


RUN = [
    (["run", "road_vehicle", "--params-file", "{missing}"], "--params-file"),  # before --ros-args: was ignored
    (["run", "corner_controller", "-p", "damping.ceq:=5", "--ros-args", "-r", "__ns:=/fl"], "-p"),
    (["run", "road_vehicle", "--ros-args", "--params-file", "{missing}"], "missing.yaml"),
    (["run", "road_vehicle", "--ros-args", "--params-file", "{binary}"], "binary.yaml"),
]


@pytest.mark.parametrize("argv", [a for a, _ in RUN], ids=[" ".join(a) for a, _ in RUN])
def test_run_refuses_a_params_file_it_would_not_read(cli, tmp_path: Path, argv: list[str]) -> None:  # type: ignore[no-untyped-def]
    from test.robustness.conftest import assert_user_error

    (tmp_path / "binary.yaml").write_bytes(bytes(range(256)))
    files = {"missing": str(tmp_path / "missing.yaml"), "binary": str(tmp_path / "binary.yaml")}
    name = dict((tuple(a), n) for a, n in RUN)[tuple(argv)]
    code, _, err = cli(*[a.format(**files) for a in argv])
    assert_user_error(code, err, name)
