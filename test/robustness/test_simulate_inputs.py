"""Table-driven user mistakes for ``simulate`` and ``bench dynamic`` (issue 10, items 8, 9 and 11).

Every case: exit 2, one line naming the option or file, no internal error, no
traceback, no output file left behind. Before: a NaN, inf or text cell in a road
file ran to ``damper_power_mean_W nan`` with exit 0; an empty road file or damper
map was an internal error (the map a 51-line traceback); ``--speed 1e308``,
``--seed -1``, ``--dt 1e-300`` and ``bench dynamic --ceq 600`` internal errors; a
run too long for the memory started anyway; an unwritable ``--json`` failed after
the run.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from test.robustness.conftest import assert_user_error

__all__: list[str] = []

_GOOD_ROAD = "t_s,distance_m,z_left_m,z_right_m\n" + "".join(f"{k * 0.1:.1f},{k:.1f},0.0,0.0\n" for k in range(40))


@pytest.fixture
def files(tmp_path: Path) -> dict[str, str]:
    def put(name: str, text: str) -> str:
        p = tmp_path / name
        p.write_text(text)
        return str(p)

    return {
        "nan": put("nan.csv", _GOOD_ROAD.replace("0.5,5.0,0.0,0.0", "0.5,5.0,nan,0.0")),
        "inf": put("inf.csv", _GOOD_ROAD.replace("0.5,5.0,0.0,0.0", "0.5,5.0,0.0,inf")),
        "abc": put("abc.csv", _GOOD_ROAD.replace("0.5,5.0,0.0,0.0", "0.5,5.0,abc,0.0")),
        "empty": put("empty.csv", ""),
        "short": put("short.csv", "t_s,distance_m,z_left_m\n0,0\n0.1,1,0\n"),
        "map_nan": put("map_nan.csv", "velocity_mps,force_N\n-1,-100\n0,0\n1,nan\n"),
        "map_empty": put("map_empty.csv", ""),
        "missing": str(tmp_path / "missing.csv"),
    }


SIMULATE = [
    (["--road-file", "{nan}"], "--road-file"),
    (["--road-file", "{inf}"], "--road-file"),
    (["--road-file", "{abc}"], "--road-file"),
    (["--road-file", "{empty}"], "--road-file"),
    (["--road-file", "{short}"], "--road-file"),
    (["--road-file", "{missing}"], "--road-file"),
    (["--damper", "map:{map_nan}"], "--damper"),
    (["--damper", "map:{map_empty}"], "--damper"),
    (["--damper", "map:{missing}"], "--damper"),
    (["--speed", "1e308"], "--speed"),
    (["--speed", "nan"], "--speed"),
    (["--seed", "-1"], "--seed"),
    (["--seed", "1.5"], "--seed"),
    (["--dt", "1e-300"], "--dt"),
    (["--duration", "1e9"], "--duration"),
    (["--duration", "86400", "--dt", "1e-5"], "--duration/--dt"),  # ~35 TB of steps: refused with the estimate
    (["--json", "/proc/nope/s.json"], "--json"),
    (["--out", "/proc/nope/r.csv"], "--out"),
    (["--out", "/dev/full"], "--out"),
]


@pytest.mark.parametrize(("extra", "name"), SIMULATE, ids=[" ".join(a) for a, _ in SIMULATE])
def test_simulate(cli, files: dict[str, str], tmp_path: Path, extra: list[str], name: str) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "run.csv"
    argv = ["simulate", "--duration", "1", "--quiet", "--out", str(out), *[a.format(**files) for a in extra]]
    code, _, err = cli(*argv)
    assert_user_error(code, err, name)
    assert not out.exists()
    assert not list(tmp_path.glob(".run.csv.*"))


def test_simulate_good_road_file_runs(cli, files: dict[str, str], tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    good = tmp_path / "good.csv"
    good.write_text(_GOOD_ROAD)
    out, js = tmp_path / "run.csv", tmp_path / "s.json"
    code, _, err = cli("simulate", "--road-file", str(good), "--quiet", "--out", str(out), "--json", str(js))
    assert code == 0, err
    import json
    import math

    assert math.isfinite(json.loads(js.read_text())["damper_power_mean_W"])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["good.csv", "run.csv", "s.json", *files_names(files)])


def files_names(files: dict[str, str]) -> list[str]:
    return [Path(p).name for k, p in files.items() if k != "missing"]


def test_bench_dynamic_ceq_out_of_the_laws_range(cli) -> None:  # type: ignore[no-untyped-def]
    code, _, err = cli("bench", "dynamic", "--ceq", "600", "--quiet")
    assert_user_error(code, err, "--ceq", "500")
