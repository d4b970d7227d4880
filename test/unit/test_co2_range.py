"""Table 2.3 outside its range (issue 12): Eq. 2.43/2.48 only where this vehicle's wheels stay on the road."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from regen_suspension.cli import main
from regen_suspension.studies.co2 import co2_table


def test_classes_where_the_wheels_lift_off_are_flagged_and_the_model_eta_g_is_offered() -> None:
    rows = {r["road_class"]: r for r in co2_table(classes=("C", "F"), check_range=True, eta_g_model=True)}
    c, f = rows["C"], rows["F"]
    # validation: the simulated damper power follows Eq. 2.43 on class C, not on F
    assert c["in_range"] and c["lift_off_fraction"] < 0.02 and 0.95 < c["simulated_over_eq_2_43"] < 1.05
    assert not f["in_range"] and f["lift_off_fraction"] > 0.2 and f["simulated_over_eq_2_43"] < 0.8
    # the model's own η_g on class C is far below the thesis's 0.54 (the prototype's pump losses)
    assert 0.0 < c["eta_g_model"] < 0.54
    assert c["co2_saving_model_eta_g_g_per_km"] < c["co2_saving_g_per_km"]
    assert "eta_g_model" not in f  # not computed outside the range
    # the loss-split band (studies.uncertainty) around the model's η_g and the saving with it
    lo, hi = c["eta_g_model_band"]
    assert lo <= c["eta_g_model"] <= hi and hi > lo
    s_lo, s_hi = c["co2_saving_model_eta_g_band_g_per_km"]
    assert s_lo <= c["co2_saving_model_eta_g_g_per_km"] <= s_hi


def test_study_co2_prints_the_flag(tmp_path: Path, capsys: object) -> None:
    js = tmp_path / "co2.json"
    # three classes (the range check simulates 120 s of quarter cars per class)
    assert main(["study", "co2", "--eta-g", "0.5", "--classes", "c,E,H", "--json", str(js)]) == 0
    out = capsys.readouterr().out  # type: ignore[attr-defined]
    assert "OUTSIDE Eq. 2.43" in out
    rows = {r["road_class"]: r for r in json.loads(js.read_text())["rows"]}
    assert rows["C"]["in_range"] and not rows["E"]["in_range"] and not rows["H"]["in_range"]
    assert rows["C"]["eta_g"] == 0.5 and sorted(rows) == ["C", "E", "H"]
    with pytest.raises(SystemExit) as exc:  # argparse: one line naming --eta-g, exit 2
        main(["study", "co2", "--eta-g", "1.5"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["study", "co2", "--classes", "C,Z"])
    assert exc.value.code == 2
    err = capsys.readouterr().err  # type: ignore[attr-defined]
    assert "--classes" in err and "unknown road class Z" in err, err
