"""Sweep specs: the issue's minimal form, grid/random/LHS expansion, bad specs rejected naming the key."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from regen_suspension.cli import main
from regen_suspension.errors import ConfigError
from regen_suspension.studies.sweep_spec import load_spec, parse_spec

MINIMAL = """\
model: quarter            # quarter (with corner: front|rear) or full
corner: front
duration_s: 10
settle_s: 2
sampling: grid            # or {random: N, seed: S} or {lhs: N, seed: S} with ranges [lo, hi]
factors:
  calibration: [prototype, design]
  law: ["constant_ceq:5", "constant_ceq:20", "shunt:0.14", "skyhook:2000"]
  road_class: [C, D]
  speed_kmh: [35, 70]
  seed: [1, 2]
"""


def test_minimal_form_of_the_issue(tmp_path: Path) -> None:
    p = tmp_path / "s.yaml"
    p.write_text(MINIMAL)
    spec = load_spec(str(p))
    assert len(spec.variants) == 2 * 4 * 2 * 2 * 2
    assert spec.swept == ("calibration", "law", "road_class", "speed_kmh", "seed")
    v = spec.variants[0].values
    assert v["duration_s"] == 10.0 and v["calibration"] == "prototype" and v["law"] == "constant_ceq:5"
    assert spec.variants[-1].values["seed"] == 2
    assert spec.variants[5].damping()["damping.mode"] == "constant_ceq"
    # the hash is a function of the variants only
    assert spec.digest() == load_spec(str(p)).digest()


def test_random_and_lhs_sampling_are_seeded_and_in_range() -> None:
    base = {
        "model": "full",
        "duration_s": 3,
        "settle_s": 1,
        "factors": {
            "law": ["skyhook"],
            "skyhook_gain_Nspm": [500, 4000],
            "speed_kmh": [30, 90],
            "seed": [1, 50],
            "road_class": ["B", "C", "D"],
        },
    }
    for method in ("random", "lhs"):
        a = parse_spec({**base, "sampling": {method: 12, "seed": 7}})
        b = parse_spec({**base, "sampling": {method: 12, "seed": 7}})
        c = parse_spec({**base, "sampling": {method: 12, "seed": 8}})
        assert [v.values for v in a.variants] == [v.values for v in b.variants]
        assert a.digest() != c.digest()
        for v in a.variants:
            assert 500 <= v.values["skyhook_gain_Nspm"] <= 4000 and 30 <= v.values["speed_kmh"] <= 90
            assert isinstance(v.values["seed"], int) and 1 <= v.values["seed"] <= 50
            assert v.damping()["damping.skyhook_gain"] == v.values["skyhook_gain_Nspm"]
    lhs = parse_spec({**base, "sampling": {"lhs": 12, "seed": 7}})
    # one sample per stratum of each factor
    strata = sorted(int((v.values["speed_kmh"] - 30) / 60 * 12) for v in lhs.variants)
    assert strata == list(range(12))
    assert sorted(v.values["road_class"] for v in lhs.variants) == ["B"] * 4 + ["C"] * 4 + ["D"] * 4


def test_grid_ranges_and_fixed_values() -> None:
    spec = parse_spec(
        {
            "model": "quarter",
            "duration_s": 4,
            "calibration": "design",
            "power_stage": "shunt",
            "factors": {"shunt_resistance_ohm": {"geomspace": [0.01, 1.0, 5]}},
        }
    )
    rs = [v.values["shunt_resistance_ohm"] for v in spec.variants]
    assert rs == pytest.approx([0.01, 0.0316227766, 0.1, 0.316227766, 1.0])
    assert all(v.values["calibration"] == "design" for v in spec.variants)
    assert spec.variants[2].law_text() == "shunt stage 0.1 ohm"


BAD = [
    ({"factors": {"mass_kg": [1000]}}, "factors.mass_kg", "unknown factor"),
    ({"factors": {"speed_kmh": []}}, "factors.speed_kmh", "empty"),
    ({"factors": {"speed_kmh": ["fast"]}}, "factors.speed_kmh[0]", "number"),
    ({"factors": {"law": ["warp:3"]}}, "factors.law[0]", "unknown damping law"),
    ({"factors": {"law": ["constant_ceq:-5"]}}, "factors.law[0]", "ceq"),
    ({"factors": {"calibration": ["racing"]}}, "factors.calibration[0]", "unknown calibration"),
    ({"factors": {"road_class": ["Z"]}}, "factors.road_class[0]", "road class"),
    ({"factors": {"seed": [1.5]}}, "factors.seed[0]", "integer"),
    ({"sampling": {"lhs": 4, "seed": 1}, "factors": {"speed_kmh": [70, 35]}}, "factors.speed_kmh", "empty range"),
    ({"sampling": {"lhs": 4, "seed": 1}, "factors": {"speed_kmh": [35, 50, 70]}}, "factors.speed_kmh", "range"),
    ({"sampling": {"lhs": 0}, "factors": {"speed_kmh": [35, 70]}}, "sampling.lhs", "integer"),
    ({"sampling": "sobol", "factors": {"speed_kmh": [35]}}, "sampling", "grid"),
    ({"model": "half", "factors": {"speed_kmh": [35]}}, "model", "quarter or full"),
    ({"corner": "middle", "factors": {"speed_kmh": [35]}}, "corner", "front or rear"),
    ({"factors": {}}, "factors", "at least one"),
    ({"speeds": [35], "factors": {"speed_kmh": [35]}}, "speeds", "unknown key"),
    ({"duration_s": 1, "settle_s": 2, "factors": {"speed_kmh": [35]}}, "duration_s", "settle_s"),
]


@pytest.mark.parametrize(("data", "key", "words"), BAD, ids=[b[1] for b in BAD])
def test_bad_specs_name_the_key(data: dict[str, object], key: str, words: str) -> None:
    with pytest.raises(ConfigError) as ei:
        parse_spec(data, source="s.yaml")
    msg = str(ei.value)
    assert msg.startswith(f"s.yaml: {key}: "), msg
    assert words in msg, msg


def test_cli_rejects_bad_spec_before_running(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump({"model": "quarter", "factors": {"speed_kmh": [35], "law": ["skyhook:x"]}}))
    out = tmp_path / "out"
    assert main(["study", "sweep", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "factors.law[0]" in err[0], err
    assert not out.exists()
