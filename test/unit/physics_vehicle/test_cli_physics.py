"""CLI of Physics I: road, simulate, study co2, study damper-power (column and key names are contracts)."""

import csv
import json

import numpy as np
import pytest

from regen_suspension.cli import main


def _header(path):
    with open(path) as f:
        return next(csv.reader(f))


def test_road_command_writes_contract_columns(tmp_path, capsys):
    out = tmp_path / "road.csv"
    assert main(["road", "--class", "C", "--speed", "35", "--duration", "20", "--seed", "1", "--out", str(out)]) == 0
    assert _header(out) == ["t_s", "distance_m", "z_left_m", "z_right_m"]
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (10001, 4)
    np.testing.assert_allclose(data[-1, 1], 35 / 3.6 * 20, rtol=1e-5)
    assert "class C" in capsys.readouterr().err


def test_simulate_quarter_and_road_file(tmp_path):
    road_csv, run_csv, js = tmp_path / "road.csv", tmp_path / "run.csv", tmp_path / "s.json"
    base = ["--damper", "linear:1500", "--speed", "35", "--seed", "1", "--quiet"]
    assert main(["simulate", "--model", "quarter", "--corner", "rear", "--road", "C", "--duration", "20",
                 "--out", str(run_csv), "--json", str(js), *base]) == 0  # fmt: skip
    cols = _header(run_csv)
    for c in ("t_s", "z_road_m", "z_body_m", "z_hub_m", "v_body_mps", "v_hub_mps", "a_body_mps2",
              "damper_force_N", "damper_power_W", "tyre_force_N"):  # fmt: skip
        assert c in cols
    summary = json.loads(js.read_text())
    for key in ("damper_power_mean_W", "weighted_accel_rms_mps2", "road_holding_rms", "damper_power_estimate_W"):
        assert np.isfinite(summary[key])
    assert summary["damper_power_estimate_W"] == pytest.approx(50.6, abs=0.05)
    # the same road through a file gives the same front-left run
    assert main(["road", "--duration", "12", "--out", str(road_csv), "--seed", "1"]) == 0
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["simulate", "--duration", "10", "--out", str(a), *base]) == 0
    assert main(["simulate", "--duration", "10", "--road-file", str(road_csv), "--out", str(b), *base]) == 0
    za = np.loadtxt(a, delimiter=",", skiprows=1, usecols=(1, 2))
    zb = np.loadtxt(b, delimiter=",", skiprows=1, usecols=(1, 2))
    np.testing.assert_allclose(za, zb, atol=2e-6)


def test_simulate_full_car_suffixes(tmp_path):
    run_csv, js = tmp_path / "run.csv", tmp_path / "s.json"
    assert main(["simulate", "--model", "full", "--duration", "5", "--out", str(run_csv), "--json", str(js),
                 "--quiet"]) == 0  # fmt: skip
    cols = _header(run_csv)
    for corner in ("fl", "fr", "rl", "rr"):
        for c in ("z_road_m", "z_body_m", "damper_force_N", "damper_power_W", "tyre_force_N"):
            assert f"{c}_{corner}" in cols
    summary = json.loads(js.read_text())
    assert "damper_power_mean_W_rr" in summary and "damper_power_total_W" in summary


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["simulate", "--road", "Q"], "--road"),
        (["simulate", "--speed", "0"], "--speed"),
        (["simulate", "--speed", "-5"], "--speed"),
        (["simulate", "--duration", "0"], "--duration"),
        (["simulate", "--damper", "linear:0"], "--damper"),
        (["simulate", "--damper", "linear:-3"], "--damper"),
        (["simulate", "--road-file", "/no/such/road.csv"], "--road-file"),
        (["road", "--class", "X"], "--class"),
        (["road", "--speed", "-1"], "--speed"),
        (["study", "damper-power", "--damping", "0,100"], "--damping"),
    ],
)
def test_bad_arguments_give_one_line_errors(argv, flag, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code != 0
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and flag in err


def test_unreadable_road_file_content(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("foo,bar\n1,2\n")
    assert main(["simulate", "--road-file", str(bad), "--out", str(tmp_path / "r.csv"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--road-file" in err


def test_study_co2_table_2_3(tmp_path, capsys):
    js = tmp_path / "co2.json"
    assert main(["study", "co2", "--no-range-check", "--json", str(js)]) == 0
    rows = {r["road_class"]: r for r in json.loads(js.read_text())["rows"]}
    assert f"{rows['C']['co2_saving_g_per_km']:.2g}" == "2.6"
    assert "2.6" in capsys.readouterr().out


def test_study_damper_power_small(tmp_path):
    js = tmp_path / "dp.json"
    argv = ["study", "damper-power", "--damping", "1000,3000", "--classes", "C", "--speeds", "35", "--duration", "30",
            "--corner", "front", "--json", str(js), "--quiet"]  # fmt: skip
    assert main(argv) == 0
    rows = json.loads(js.read_text())["rows"]
    assert len(rows) == 2
    for r in rows:
        assert 0.8 < r["ratio"] < 1.2
