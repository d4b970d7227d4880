"""``bag export``: fields per topic group, checked before any file is written; the docs' example runs."""

from __future__ import annotations

import re
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from regen_suspension.bags.synthetic import SyntheticRun, write_synthetic_bag
from regen_suspension.cli import main
from test.conftest import REPO


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("export") / "runs" / "c35"
    write_synthetic_bag(path, SyntheticRun(duration_s=4.0))
    return path


def test_the_documented_example_works_as_written(bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    line = next(ln for ln in (REPO / "docs" / "bags.md").read_text().splitlines() if "bag export runs/c35" in ln)
    argv = line.split("regen-suspension", 1)[1].split()
    monkeypatch.chdir(bag.parent.parent)  # the example's runs/c35 and out/
    assert main(argv) == 0
    out = bag.parent.parent / "out"
    fl = pq.read_table(out / "fl__state.parquet").column_names
    vs = pq.read_table(out / "vehicle__state.parquet").column_names
    assert {"force", "stroke_velocity"} <= set(fl) and "heave" not in fl
    assert {"heave", "pitch"} <= set(vs) and "force" not in vs
    assert re.search(r"-f force,stroke_velocity -t /vehicle/state", line)


def test_a_bad_field_of_the_second_group_writes_nothing(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    argv = ["bag", "export", str(bag), "-t", "/fl/state", "-f", "force", "-t", "/vehicle/state", "-f", "force"]
    assert main([*argv, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "/vehicle/state has no field 'force'" in err and err.count("\n") == 1
    assert not out.exists() or not list(out.iterdir())


def test_fields_before_any_topic_are_refused(bag: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["bag", "export", str(bag), "-f", "force", "-t", "/fl/state"])
    assert exc.value.code == 2
