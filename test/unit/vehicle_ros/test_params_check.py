"""``up --config``: a parameter file with a name or section no node knows is refused (rcl would ignore it)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from regen_suspension.commands._params import check_params_file, node_parameter_names
from regen_suspension.config import find_config, load_yaml
from regen_suspension.errors import UserError


def test_the_shipped_file_passes() -> None:
    path = str(find_config("nodes.yaml"))
    check_params_file(load_yaml(path), path)


@pytest.mark.parametrize(
    "doc",
    [
        {"/car1/fl/corner_controller": {"ros__parameters": {"damping.ceq": 5.0}}},
        {"/**/axle_ecu": {"ros__parameters": {"power_rate_hz": 25.0, "use_sim_time": True}}},
        {"/fl/corner_controller": {"ros__parameters": {"damping": {"ceq": 31.5}}}},  # param dump's nested form
        {"/**": {"ros__parameters": {"state_rate_hz": 50.0, "qos_overrides./clock.publisher.depth": 10}}},
        {"/bag_logger": {"ros__parameters": {"queue_depth": 10}}, "/dashboard": {"ros__parameters": {"port": 8049}}},
    ],
)
def test_valid_sections(doc: dict[str, object]) -> None:
    check_params_file(doc, "x.yaml")


@pytest.mark.parametrize(
    ("doc", "needle"),
    [
        (
            {"/road_vehicle": {"ros__parameters": {"sped_kmh": 40.0}}},
            "unknown parameter 'sped_kmh' (did you mean 'speed_kmh'?)",
        ),
        ({"/**": {"ros__parameters": {"no_such_thing": 1}}}, "/**: unknown parameter 'no_such_thing'"),
        ({"/road_vehicel": {"ros__parameters": {"speed_kmh": 40.0}}}, "no node 'road_vehicel'"),
        ({"/fl/corner_controller": {"ros__parameters": {"damping": {"cq": 5}}}}, "unknown parameter 'damping.cq'"),
        ({"/road_vehicle": {"speed_kmh": 40.0}}, "expected a ros__parameters mapping"),
        (["not", "a", "mapping"], "expected node sections"),
    ],
)
def test_unknown_names_are_refused_naming_file_and_key(doc: object, needle: str) -> None:
    with pytest.raises(UserError, match=r"^x\.yaml: ") as e:
        check_params_file(doc, "x.yaml")
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_up_refuses_a_typo_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from regen_suspension.cli import main

    cfg = tmp_path / "typo.yaml"
    cfg.write_text(yaml.safe_dump({"/road_vehicle": {"ros__parameters": {"sped_kmh": 40.0}}}))
    assert main(["up", "--batch", "--config", str(cfg), "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "sped_kmh" in err and str(cfg) in err


def test_every_node_of_the_bring_up_has_its_table() -> None:
    from regen_suspension.bringup import DASHBOARD, NODE_TABLE

    known = node_parameter_names()
    assert {n.name for n in (*NODE_TABLE, DASHBOARD)} == set(known)
