"""The loss-split band of the harvested power and η_g (studies.uncertainty) in every command's JSON."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from regen_suspension.plant.run import run_batch, run_config_from_params
from regen_suspension.studies.bench_static import bench_corner
from regen_suspension.studies.uncertainty import (
    LossSplitMeter,
    band,
    band_from_alternative,
    conducting,
    run_batch_with_band,
    speed_loss_W_per_radps,
)
from test.conftest import REPO

CLI = [sys.executable, "-m", "regen_suspension.cli"]


def test_band_shape() -> None:
    assert band(2.0, 3.0) == {"value": 2.0, "low": 2.0, "high": 3.0}
    assert band(2.0, 1.0, math.nan) == {"value": 2.0, "low": 1.0, "high": 2.0}
    b = band_from_alternative(10.0, 20.0, 100.0)
    assert b["harvested_power_band_W"] == [10.0, 20.0]
    assert b["eta_g"] == {"value": 0.1, "low": 0.1, "high": 0.2} and b["eta_g_band"] == [0.1, 0.2]
    assert math.isnan(band_from_alternative(1.0, 2.0, 0.0)["eta_g"]["value"])


def test_speed_end_booking_equals_a_corner_built_with_the_speed_end() -> None:
    """The band's alternative is what a corner with t_sw = 0 and the k_Ω loss delivers (same motion)."""
    k = speed_loss_W_per_radps("prototype")
    assert k > 0
    current_end = bench_corner("prototype", "fast")
    speed_end = bench_corner("prototype", "fast", machine_changes={"switching_time_s": 0.0})
    for c in (current_end, speed_end):
        c.command("enable")
        c.set_damping("constant_ceq", ceq_mA_per_rpm=6.0)
    meter = LossSplitMeter(1, "prototype")
    dt, n = 5e-4, 4000
    t = np.arange(n) * dt
    v = 0.12 * np.sin(2 * np.pi * 1.5 * t) + 0.04 * np.sin(2 * np.pi * 9.0 * t)  # road-like slow strokes
    x = np.cumsum(v) * dt
    e_a = e_b = 0.0
    for xi, vi in zip(x, v, strict=True):
        a = current_end.step(float(xi), float(vi), dt)
        b = speed_end.step(float(xi), float(vi), dt)
        meter.record([a], dt)
        e_a += a.power_dc * dt
        e_b += (b.power_dc - (k * abs(b.pump_speed) if conducting(b) else 0.0)) * dt
        assert b.force == pytest.approx(a.force, rel=1e-9, abs=1e-9)  # the loss is behind the current loop
    alt = meter.alternative_power_W([e_a / (n * dt)])[0]
    assert alt * n * dt == pytest.approx(e_b, rel=1e-6)
    assert alt > e_a / (n * dt)  # slow road strokes: the speed end harvests more


def test_batch_run_with_band_is_the_batch_run_plus_its_band() -> None:
    """up --batch's run: the fast corner through the batched loop (compiled kernel), the same numbers
    as the scalar loop of the nodes (run_batch) and the same band as the scalar loop's meter."""
    from regen_suspension.plant.run import VehiclePlant, build_units, run_plant
    from regen_suspension.studies.uncertainty import summary_band

    cfg = run_config_from_params("nodes", {"duration": 1.0})
    plain = run_batch(cfg)
    s = run_batch_with_band(cfg)
    assert "batched" in s.extra["loop"]
    np.testing.assert_allclose(s.physics_vector(), plain.physics_vector(), rtol=1e-8)
    plant, units = VehiclePlant(cfg, eager_failsafe=False), build_units(cfg)
    meter = LossSplitMeter(4, cfg.calibration)
    ref = run_plant(plant, units, on_step=lambda _e, _o: meter.record((u.out for u in units), plant.dt))
    ref_band = summary_band(ref, meter)
    for key in ("harvested_power_W", "eta_g"):
        for end in ("value", "low", "high"):
            assert s.extra["uncertainty"][key][end] == pytest.approx(ref_band[key][end], rel=1e-8), (key, end)
    u = s.extra["uncertainty"]
    p = u["harvested_power_W"]
    assert p["value"] == pytest.approx(sum(s.mean_power_dc_W))
    assert p["low"] <= p["value"] <= p["high"] and p["high"] > p["low"]
    assert u["eta_g"]["value"] == pytest.approx(s.total_eta_g)
    assert sum(c["harvested_power_W"]["high"] for c in u["corners"]) == pytest.approx(p["high"])
    front = u["axles"]["front"]["harvested_power_W"]["value"]
    assert front == pytest.approx(s.axle_mean_power_dc_W["front"])


def test_up_batch_json_has_the_band(tmp_path: Path) -> None:
    out = tmp_path / "s.json"
    p = subprocess.run(
        [*CLI, "up", "--batch", "--duration", "1", "--quiet", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=str(REPO),
    )
    assert p.returncode == 0, p.stderr
    u = json.loads(out.read_text())["extra"]["uncertainty"]
    assert u["harvested_power_band_W"][0] <= u["harvested_power_W"]["value"] <= u["harvested_power_band_W"][1]
    assert u["eta_g"]["low"] < u["eta_g"]["high"]


def test_static_bench_band_both_ends_hold_the_calibrated_mean() -> None:
    from regen_suspension.studies.bench_static import run_static_bench

    b = run_static_bench("prototype").summary["band"]  # the fit's grid
    # both ends were fitted to the same bench mean eta_e (calibration): the band closes there ...
    assert b["eta_e_mean"]["high"] - b["eta_e_mean"]["low"] < 0.5
    # ... and opens where the bench is not the fit (prediction): the optimum's eta_t
    assert b["eta_t_max"]["low"] <= b["eta_t_max"]["value"] <= b["eta_t_max"]["high"]
    assert b["eta_t_max"]["high"] - b["eta_t_max"]["low"] > 1.0


def test_bench_dynamic_json_has_the_band(tmp_path: Path) -> None:
    out = tmp_path / "d.json"
    p = subprocess.run(
        [*CLI, "bench", "dynamic", "--speeds-mmps", "100,500", "--ceq", "12", "--quiet", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=str(REPO),
    )
    assert p.returncode == 0, p.stderr
    d = json.loads(out.read_text())
    for t in d["eta_t_by_test"]:
        lo, hi = t["eta_t_band"]
        assert lo <= t["eta_t"] <= hi and hi > lo
        assert t["work_dc_band_J"][0] <= t["work_dc_J"] <= t["work_dc_band_J"][1]
    assert d["eta_t_best_band"][0] <= d["eta_t_best"] <= d["eta_t_best_band"][1]
    assert "loss-split band" in p.stdout
    assert not [f for f in tmp_path.iterdir() if f.name != "d.json"]  # no temporary left


def test_analyze_json_has_the_band(tmp_path: Path) -> None:
    """The synthetic bag's corners carry no dq current: the two bookings agree, the band is closed."""
    from regen_suspension.bags.synthetic import SyntheticRun, write_synthetic_bag
    from regen_suspension.cli import main as cli_main

    bag = tmp_path / "bag"
    write_synthetic_bag(bag, SyntheticRun(duration_s=20.0, road_class="C", damping_Nspm=1500.0, eta_regen=0.4, seed=1))
    out = tmp_path / "a.json"
    assert cli_main(["analyze", str(bag), "--out", str(tmp_path / "r"), "--no-plots", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    u = doc["uncertainty"]
    assert u["harvested_power_W"]["value"] == pytest.approx(doc["power_regen_total_W"])
    assert u["harvested_power_band_W"] == pytest.approx([doc["power_regen_total_W"]] * 2)
    assert u["eta_g"]["value"] == pytest.approx(doc["eta_g"])
    assert set(doc["axles"]["front"]["uncertainty"]) >= {"harvested_power_W", "eta_g"}
    assert doc["corners"]["fl"]["uncertainty"]["eta_g_band"] == pytest.approx([0.4, 0.4], rel=0.02)


def test_sweep_rows_have_the_band(tmp_path: Path) -> None:
    from regen_suspension.studies.sweep import read_results, run_sweep
    from regen_suspension.studies.sweep_spec import parse_spec
    from test.unit.test_sweep import TINY

    rows = read_results(run_sweep(parse_spec(TINY), tmp_path / "s", workers=0).results_path)
    for r in rows:
        assert r["harvested_power_low_W"] <= r["harvested_power_W"] <= r["harvested_power_high_W"]
        assert r["eta_g_low"] <= r["eta_g"] <= r["eta_g_high"] and r["eta_g_high"] > r["eta_g_low"]


def test_up_summary_band_from_its_bag(tmp_path: Path) -> None:
    """A distributed up run books the band from its bag's corner states (here: no dq current, closed)."""
    from regen_suspension.bags.synthetic import SyntheticRun, write_synthetic_bag
    from regen_suspension.commands.analyze import summary_band_from_bag

    bag = tmp_path / "bag"
    write_synthetic_bag(bag, SyntheticRun(duration_s=6.0, seed=1))
    summary = {"mean_power_dc_W": [10.0, 11.0, 8.0, 9.0], "mean_power_damper_W": [40.0, 41.0, 30.0, 31.0]}
    u = summary_band_from_bag(str(bag), summary)
    assert u is not None
    assert u["harvested_power_W"] == {"value": 38.0, "low": 38.0, "high": 38.0}
    assert u["axles"]["rear"]["eta_g"]["value"] == pytest.approx(17.0 / 61.0)
    assert "sampled from the bag" in u["method"]
    assert summary_band_from_bag(str(bag), {"mean_power_dc_W": [1.0]}) is None  # not a four-corner summary
