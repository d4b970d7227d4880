"""Bag directories with hostile ``metadata.yaml`` entries, and ``analyze --mapping`` values."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from regen_suspension.bags.reader import Bag
from regen_suspension.bags.writer import BagWriter
from test.robustness.conftest import assert_user_error

_PAYLOAD = b"\x00\x01\x00\x00\x02\x00\x00\x00x\x00"


def _bag(path: Path, n: int = 20) -> Path:
    w = BagWriter(path)
    w.add_topic("/a", "std_msgs/msg/String")
    for i in range(n):
        w.write("/a", 1_000_000_000 + i * 1000, _PAYLOAD)
    w.close()
    return path


def _edit_meta(bag: Path, files: list[str]) -> None:
    meta = bag / "metadata.yaml"
    info = yaml.safe_load(meta.read_text())
    info["rosbag2_bagfile_information"]["relative_file_paths"] = files
    meta.write_text(yaml.safe_dump(info))


def test_a_file_listed_twice_is_read_once(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    bag = _bag(tmp_path / "b")
    _edit_meta(bag, ["b_0.mcap", "b_0.mcap", "./b_0.mcap"])
    with Bag(bag) as b:
        assert b.message_count == 20 and len(b.files) == 1
        assert b.topics["/a"].count == 20
        assert sum(1 for _ in b.messages()) == 20
    code, out, _ = cli("bag", "info", str(bag), "--json")
    assert code == 0 and '"count": 20' in out and '"count": 40' not in out


@pytest.mark.parametrize("entry", ["../other/other_0.mcap", "/etc/passwd", "sub/../../other/other_0.mcap", "link.mcap"])
@pytest.mark.parametrize("command", ["info", "recover", "export"])
def test_paths_escaping_the_bag_are_refused(tmp_path: Path, cli, entry: str, command: str) -> None:  # type: ignore[no-untyped-def]
    _bag(tmp_path / "other")
    bag = _bag(tmp_path / "b")
    (bag / "link.mcap").symlink_to(tmp_path / "other" / "other_0.mcap")
    _edit_meta(bag, ["b_0.mcap", entry])
    argv = {
        "info": ["bag", "info", str(bag)],
        "recover": ["bag", "recover", str(bag), "-o", str(tmp_path / "rec")],
        "export": ["bag", "export", str(bag), "-t", "/a", "-o", str(tmp_path / "exp")],
    }[command]
    code, _, err = cli(*argv)
    assert_user_error(code, err, "relative_file_paths", "outside the bag directory")
    assert not (tmp_path / "rec").exists() and not (tmp_path / "exp").exists()


@pytest.mark.parametrize("value", [["b_0.mcap", 3], "b_0.mcap", [None]])
def test_malformed_file_lists_are_one_line(tmp_path: Path, cli, value: object) -> None:  # type: ignore[no-untyped-def]
    bag = _bag(tmp_path / "b")
    meta = bag / "metadata.yaml"
    info = yaml.safe_load(meta.read_text())
    info["rosbag2_bagfile_information"]["relative_file_paths"] = value
    meta.write_text(yaml.safe_dump(info))
    code, _, err = cli("bag", "info", str(bag))
    assert_user_error(code, err, "metadata.yaml")


def _mapping(tmp_path: Path, vehicle: object) -> Path:
    m = {
        "corners": {"fl": {"power_regen": {"topic": "/a", "field": "data"}}},
        "vehicle": vehicle,
    }
    p = tmp_path / "map.yaml"
    p.write_text(yaml.safe_dump(m))
    return p


@pytest.mark.parametrize(
    ("vehicle", "key"),
    [
        ({"front": {"m_s_kg": -416.5}}, "vehicle.front.m_s_kg"),
        ({"front": {"m_s_kg": 0}}, "vehicle.front.m_s_kg"),
        ({"rear": {"m_u_kg": 0.0}}, "vehicle.rear.m_u_kg"),
        ({"rear": {"k_s_Npm": ".nan"}}, "vehicle.rear.k_s_Npm"),
        ({"front": {"k_u_Npm": float("inf")}}, "vehicle.front.k_u_Npm"),
        ({"front": {"m_s_kg": "heavy"}}, "vehicle.front.m_s_kg"),
        ({"front": {"mass": 400}}, "vehicle.front.mass"),
        ({"middle": {"m_s_kg": 400}}, "vehicle.middle"),
        ([1, 2], "vehicle"),
    ],
)
def test_analyze_mapping_vehicle_values(tmp_path: Path, cli, vehicle: object, key: str) -> None:  # type: ignore[no-untyped-def]
    bag = _bag(tmp_path / "b")
    mp = _mapping(tmp_path, vehicle)
    code, _, err = cli("analyze", str(bag), "--mapping", str(mp), "--out", str(tmp_path / "an"), "--no-plots")
    assert_user_error(code, err, "map.yaml", key)
    assert not (tmp_path / "an").exists()


def test_recover_of_a_twice_listed_file_keeps_each_message_once(tmp_path: Path) -> None:
    from regen_suspension.bags.recover import recover_bag

    bag = _bag(tmp_path / "b")
    shutil.copy(bag / "b_0.mcap", bag / "copy.mcap")
    _edit_meta(bag, ["b_0.mcap", "b_0.mcap"])
    rep = recover_bag(bag, tmp_path / "r")
    assert rep.messages_kept == 20
