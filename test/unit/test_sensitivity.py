"""``study sensitivity``: one-at-a-time ranking of the calibration parameters (road η_g, comfort)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from regen_suspension.cli import main
from regen_suspension.studies.sensitivity import LOSS_SPLIT, PARAMETERS, Parameter, run_sensitivity


def _param(key: str) -> Parameter:
    return next(p for p in PARAMETERS if p.key == key)


def test_pump_loss_lowers_eta_g_and_inertia_moves_comfort() -> None:
    before = os.environ.get("REGEN_SUSPENSION_CONFIG_DIR")
    r = run_sensitivity(
        duration_s=4.0,
        parameters=[_param("pump_losses.torque_viscous_Nmspr"), _param("machine.rotor_inertia_kgm2")],
    )
    assert os.environ.get("REGEN_SUSPENSION_CONFIG_DIR") == before  # the config copy is gone again
    rows = {row["name"]: row for row in r["rows"]}
    visc = rows["pump viscous torque c_m"]
    # more pump drag takes power before the machine: less harvested per damper watt
    assert visc["eta_g_at_high"] < r["base"]["eta_g"] < visc["eta_g_at_low"]
    assert visc["high_value"] == pytest.approx(1.2 * visc["base_value"])
    inertia = rows["rotor inertia J"]
    # the reflected rotor inertia J/tau^2 (~28 kg) is in series with the damper: it moves comfort
    assert inertia["swing_comfort_mps2"] > 0.005
    split = rows[LOSS_SPLIT]
    assert split["eta_g_at_low"] == pytest.approx(r["base"]["eta_g_low"])
    assert split["swing_comfort_mps2"] == 0.0  # the loss is behind the current loop
    assert set(r["rank_eta_g"]) == set(rows) and r["rank_eta_g"][0] == max(rows, key=lambda n: rows[n]["swing_eta_g"])


def test_cli_writes_json_and_tornado(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    js, png = tmp_path / "s.json", tmp_path / "t.png"
    argv = ["study", "sensitivity", "--duration", "3", "--only", "machine.inductance_H", "--quiet"]
    assert main([*argv, "--json", str(js), "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "phase inductance L" in out and "loss split" in out
    d = json.loads(js.read_text())
    assert [r["name"] for r in d["rows"]] == [LOSS_SPLIT, "phase inductance L"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(f.name for f in tmp_path.iterdir()) == ["s.json", "t.png"]  # no temporary left


@pytest.mark.parametrize(
    ("extra", "needle"),
    [(["--only", "machine.nope"], "--only"), (["--duration", "1"], "--duration"), (["--road-class", "Z"], "road")],
)
def test_bad_options_are_one_line_exit_2(extra: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    code: object
    try:
        code = main(["study", "sensitivity", "--quiet", *extra])
    except SystemExit as e:  # argparse's own checks
        code = e.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert needle in err[-1] and "Traceback" not in "\n".join(err)
