"""Table-driven user mistakes for ``road``, ``bag info|recover|export`` and ``analyze``.

Every case: exit 2, one line naming the option or file, no internal error, no
traceback, and no output file or directory left behind (half-written or not).
"""

from __future__ import annotations

import errno
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from regen_suspension.bags.writer import BagWriter
from test.robustness.conftest import assert_user_error

_PAYLOAD = b"\x00\x01\x00\x00\x02\x00\x00\x00x\x00"


@pytest.fixture
def files(tmp_path: Path) -> dict[str, str]:
    w = BagWriter(tmp_path / "bag")
    w.add_topic("/a", "std_msgs/msg/String")
    for i in range(20):
        w.write("/a", 1_000_000_000 + i * 1_000_000, _PAYLOAD)
    w.close()
    (tmp_path / "empty.yaml").write_text("")
    (tmp_path / "binary.yaml").write_bytes(bytes(range(256)) * 4)
    (tmp_path / "binary.mcap").write_bytes(bytes(range(256)) * 4)
    (tmp_path / "empty.mcap").write_bytes(b"")
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    return {
        "bag": str(tmp_path / "bag"),
        "empty": str(tmp_path / "empty.yaml"),
        "binary": str(tmp_path / "binary.yaml"),
        "binmcap": str(tmp_path / "binary.mcap"),
        "emptymcap": str(tmp_path / "empty.mcap"),
        "missing": str(tmp_path / "missing.yaml"),
        "out": str(tmp_path / "out"),
        "under_file": str(tmp_path / "afile" / "out"),
        "adir": str(tmp_path / "adir"),
    }


ROAD = [
    (["--speed", "1e308"], "--speed"),
    (["--speed", "nan"], "--speed"),
    (["--speed", "-3"], "--speed"),
    (["--duration", "inf"], "--duration"),
    (["--duration", "1e6"], "--duration"),
    (["--duration", "86400", "--dt", "1e-5"], "--duration/--dt"),
    (["--seed", "-1"], "--seed"),
    (["--seed", "1.5"], "--seed"),
    (["--seed", "99999999999999"], "--seed"),
    (["--dt", "1e-300"], "--dt"),
    (["--dt", "0"], "--dt"),
    (["--track", "1e308"], "--track"),
    (["--class", "Z"], "--class"),
    (["--method", "bogus"], "--method"),
    (["--out", "/proc/nope/road.csv"], "--out"),
    (["--out", "{under_file}"], "--out"),
    (["--out", "{adir}"], "--out"),
    (["--out", "/dev/full"], "--out"),
]


@pytest.mark.parametrize(("extra", "name"), ROAD, ids=[" ".join(a) for a, _ in ROAD])
def test_road(cli, files: dict[str, str], tmp_path: Path, extra: list[str], name: str) -> None:  # type: ignore[no-untyped-def]
    argv = ["road", "--duration", "1", "--out", str(tmp_path / "r.csv"), *[a.format(**files) for a in extra]]
    code, _, err = cli(*argv)
    assert_user_error(code, err, name)
    assert not (tmp_path / "r.csv").exists()
    assert not list(tmp_path.glob(".r.csv.*"))


def test_road_out_on_a_full_disk_leaves_nothing(cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:  # type: ignore[no-untyped-def]
    real = np.savetxt

    def full(fname: Any, *a: object, **k: object) -> None:
        if hasattr(fname, "write"):  # rows written block by block to an open file
            fname.write("0.0,0.0,1.")  # a half-written row, then the disk is full
        else:
            with open(fname, "w") as f:
                f.write("t_s,dist")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savetxt", full)
    code, _, err = cli("road", "--duration", "1", "--out", str(tmp_path / "r.csv"))
    monkeypatch.setattr(np, "savetxt", real)
    assert_user_error(code, err, "--out", "No space left")
    assert list(tmp_path.iterdir()) == []


def test_road_good_run_writes_the_file(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    code, _, err = cli("road", "--duration", "1", "--out", str(tmp_path / "r.csv"))
    assert code == 0, err
    assert (tmp_path / "r.csv").read_text().startswith("t_s,distance_m")
    assert [p.name for p in tmp_path.iterdir()] == ["r.csv"]


BAG = [
    (["bag", "info", "{missing}"], "missing.yaml"),
    (["bag", "info", "{binmcap}"], "binary.mcap"),
    (["bag", "info", "{emptymcap}"], "empty.mcap"),
    (["bag", "info", "{adir}"], "adir"),
    (["bag", "recover", "{binmcap}", "-o", "{out}"], "binary.mcap"),
    (["bag", "recover", "{emptymcap}", "-o", "{out}"], "empty.mcap"),
    (["bag", "recover", "{bag}", "-o", "/proc/nope/out"], "--output"),
    (["bag", "recover", "{bag}", "-o", "{under_file}"], "--output"),
    (["bag", "recover", "{bag}", "-o", "{bag}"], "--output"),
    (["bag", "export", "{bag}", "-t", "/a", "-o", "/proc/nope/x"], "-o/--out"),
    (["bag", "export", "{bag}", "-t", "/a", "-o", "{under_file}"], "-o/--out"),
    (["bag", "export", "{bag}", "-t", "/a", "-o", "/dev/full"], "-o/--out"),
    (["bag", "export", "{bag}", "-t", "/nope", "-o", "{out}"], "/nope"),
    (["bag", "export", "{bag}", "-t", "/a", "-f", "data[-5]", "-o", "{out}"], "data[-5]"),
    (["bag", "export", "{bag}", "-t", "/a", "-f", "nofield", "-o", "{out}"], "nofield"),
    (["analyze", "{bag}", "--skip", "1e9", "--out", "{out}", "--no-plots"], "--skip"),
    (["analyze", "{bag}", "--skip", "nan", "--out", "{out}", "--no-plots"], "--skip"),
    (["analyze", "{bag}", "--out", "/proc/nope/an", "--no-plots"], "--out"),
    (["analyze", "{bag}", "--out", "{under_file}", "--no-plots"], "--out"),
    (["analyze", "{bag}", "--json", "/proc/nope/s.json", "--out", "{out}", "--no-plots"], "--json"),
    (["analyze", "{bag}", "--mapping", "{empty}", "--out", "{out}"], "empty.yaml"),
    (["analyze", "{bag}", "--mapping", "{binary}", "--out", "{out}"], "binary.yaml"),
    (["analyze", "{bag}", "--mapping", "{missing}", "--out", "{out}"], "missing.yaml"),
    (["analyze", "{bag}", "--vehicle", "{binary}", "--out", "{out}"], "binary.yaml"),
    (["analyze", "{bag}", "--vehicle", "{missing}", "--out", "{out}"], "missing.yaml"),
]


@pytest.mark.parametrize(("argv", "name"), BAG, ids=[" ".join(a) for a, _ in BAG])
def test_bag_and_analyze(cli, files: dict[str, str], argv: list[str], name: str) -> None:  # type: ignore[no-untyped-def]
    code, _, err = cli(*[a.format(**files) for a in argv])
    assert_user_error(code, err, name)
    assert not Path(files["out"]).exists()


def test_a_command_whose_output_pipe_closed_still_writes_its_files(tmp_path: Path) -> None:
    """``study sweep ... 2>&1 | head -c0``: the reader of stdout and stderr is gone before the first line;
    the sweep still runs to its end and writes its results (before: ended at its first status line, exit
    0, nothing but the plan written)."""
    import os
    import subprocess

    from test.robustness.conftest import CLI, isolated_env

    spec = tmp_path / "spec.yaml"
    spec.write_text(
        "model: quarter\ncorner: rear\nduration_s: 0.6\nsettle_s: 0.2\nfidelity: detailed\nsampling: grid\n"
        "factors:\n  law: ['constant_ceq:5']\n  road_class: [C]\n  speed_kmh: [50]\n"
    )
    read_end, write_end = os.pipe()
    os.close(read_end)  # every write to the pipe now fails with EPIPE
    try:
        r = subprocess.run(
            [CLI, "study", "sweep", str(spec), "--out", str(tmp_path / "out"), "--workers", "0"],
            stdout=write_end,
            stderr=write_end,
            env=isolated_env(tmp_path),
            timeout=300,
        )
    finally:
        os.close(write_end)
    assert r.returncode == 0
    assert (tmp_path / "out" / "results.parquet").is_file()
    assert (tmp_path / "out" / "summary.md").is_file()
