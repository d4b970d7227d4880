"""Bags every tool reads (issue 11, item 5): ``rosbags-convert`` (an independent reader) converts our bags.

A bag with topics that never published (``/faults`` of a run without faults,
``/parameter_events``) used to fail with ``TypesysError: Type ... is unknown``: the
writer now emits channel and schema records when a topic is declared.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from regen_suspension.bags.synthetic import SyntheticRun, write_synthetic_bag
from regen_suspension.bags.writer import BagWriter

CONVERT = str(Path(sys.executable).parent / "rosbags-convert")


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("convert")
    path = root / "run"
    write_synthetic_bag(path, SyntheticRun(duration_s=2.0))
    # and a bag whose topics never publish, as /faults of a run without faults
    empty = root / "quiet"
    with BagWriter(empty) as w:
        w.add_topic("/faults", "regen_suspension_msgs/msg/Fault")
        w.add_topic("/parameter_events", "rcl_interfaces/msg/ParameterEvent")
    return root


@pytest.mark.parametrize("name", ["run", "quiet"])
@pytest.mark.parametrize("dst", ["sqlite3", "ros1"])
def test_rosbags_convert_reads_our_bags(bag: Path, name: str, dst: str, tmp_path: Path) -> None:
    if dst == "sqlite3":
        args = ["--dst", str(tmp_path / "out"), "--dst-storage", "sqlite3"]
    else:
        args = ["--dst", str(tmp_path / "out.bag")]
    p = subprocess.run([CONVERT, "--src", str(bag / name), *args], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    assert (tmp_path / ("out" if dst == "sqlite3" else "out.bag")).exists()
