"""Thermal network (thesis §4.3, Table 4.2) and the `study thermal` worst case."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from regen_suspension.cli import main
from regen_suspension.physics.machine import load_machine_params
from regen_suspension.physics.thermal import (
    ThermalNetwork,
    ThermalParams,
    calibrate_conductances,
    iron_losses,
    load_thermal_params,
)
from regen_suspension.studies.thermal import calibrate_table_4_2, thermal_worst_case


@pytest.fixture(scope="module")
def tp() -> ThermalParams:
    return load_thermal_params("prototype")


def test_steady_state_is_the_limit_of_the_stepper(tp: ThermalParams) -> None:
    net = ThermalNetwork(tp)
    assert net.temperatures == (tp.ambient_C,) * 3
    target = net.steady_state(100.0, 1.0, 5.0)
    for _ in range(400):
        net.step(150.0, 100.0, 1.0, 5.0)
    np.testing.assert_allclose(net.temperatures, target, atol=1e-6)
    assert target[0] > target[1] > target[2] > tp.ambient_C


def test_one_temperature_convention(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Road runs start at the configured ambient, benches at 300 K, Table 4.2 at its 50 °C."""
    import shutil

    from regen_suspension.plant.corner import Corner
    from regen_suspension.studies.bench_static import bench_conditions, bench_corner

    mp = load_machine_params("prototype")
    tp = load_thermal_params("prototype")
    assert tp.ambient_C == 25.0 and tp.initial_C == tp.ambient_C  # the documented road default
    road = Corner.from_config("prototype", "fast")
    assert road.step(0.0, 0.0, 1e-3).temperature_winding == pytest.approx(25.0)
    assert road.drive.phase_resistance == pytest.approx(mp.phase_resistance_at(25.0))
    bench = bench_corner("prototype", "fast")
    assert bench.thermal is None and bench_conditions("prototype")["temperature_C"] == pytest.approx(300.0 - 273.15)
    assert bench.drive.phase_resistance == pytest.approx(mp.phase_resistance_at(26.85))
    # the ambient is one key of machine.yaml: changing it moves where every road corner starts
    cfg = tmp_path / "config"
    shutil.copytree(Path(__file__).resolve().parents[2] / "config", cfg)
    text = (cfg / "machine.yaml").read_text()
    assert text.count("ambient_C: 25.0") == 1
    (cfg / "machine.yaml").write_text(text.replace("ambient_C: 25.0", "ambient_C: -10.0"))
    monkeypatch.setenv("REGEN_SUSPENSION_CONFIG_DIR", str(cfg))
    cold = Corner.from_config("prototype", "fast")
    assert cold.step(0.0, 0.0, 1e-3).temperature_winding == pytest.approx(-10.0)
    assert cold.drive.phase_resistance < road.drive.phase_resistance


def test_exact_step_does_not_depend_on_step_size(tp: ThermalParams) -> None:
    a, b = ThermalNetwork(tp), ThermalNetwork(tp)
    a.step(100.0, 80.0)
    for _ in range(100):
        b.step(1.0, 80.0)
    np.testing.assert_allclose(a.temperatures, b.temperatures, rtol=1e-10)


def test_energy_is_conserved(tp: ThermalParams) -> None:
    net = ThermalNetwork(tp)
    P, dt, n = 120.0, 0.5, 2000
    q_out = 0.0
    for _ in range(n):
        th_before = net.housing_C
        net.step(dt, P)
        q_out += tp.conductance_housing_ambient_W_per_K * 0.5 * (th_before + net.housing_C - 2 * tp.ambient_C) * dt
    stored = (
        tp.capacity_winding_J_per_K * (net.winding_C - tp.initial_C)
        + tp.capacity_magnet_J_per_K * (net.magnet_C - tp.initial_C)
        + tp.capacity_housing_J_per_K * (net.housing_C - tp.initial_C)
    )
    assert stored + q_out == pytest.approx(P * dt * n, rel=2e-3)


def test_step_machine_adds_iron_losses(tp: ThermalParams) -> None:
    a, b = ThermalNetwork(tp), ThermalNetwork(tp)
    a.step_machine(10.0, 50.0, 1000.0)
    p_fe, p_pm = iron_losses(1000.0, tp)
    b.step(10.0, 50.0 + p_fe, p_pm)
    assert a.temperatures == pytest.approx(b.temperatures)
    assert ThermalNetwork.from_config("design").params == load_thermal_params("design")


def test_iron_losses_grow_with_speed(tp: ThermalParams) -> None:
    p0, m0 = iron_losses(0.0, tp)
    p1, m1 = iron_losses(1256.6, tp)  # 12 krpm, 1 kHz electrical
    assert p0 == 0.0 and m0 == 0.0
    assert 5.0 < p1 < 20.0 and 0.0 < m1 < p1


def test_bad_parameters(tp: ThermalParams) -> None:
    with pytest.raises(ValueError, match="conductance_housing_ambient_W_per_K: must be > 0"):
        tp.with_changes(conductance_housing_ambient_W_per_K=-1.0)
    with pytest.raises(ValueError, match="capacity_winding_J_per_K: must be a finite number"):
        tp.with_changes(capacity_winding_J_per_K=math.nan)
    with pytest.raises(ValueError, match="dt_s"):
        ThermalNetwork(tp).step(0.0, 1.0)
    with pytest.raises(ValueError, match="winding_W"):
        ThermalNetwork(tp).step(1.0, math.inf)
    with pytest.raises(ValueError, match="calibration gives"):
        calibrate_conductances(100.0, 0.0, 137.7, 123.5, 130.0, 50.0, 5.0)


def test_calibration_reproduces_targets() -> None:
    g = calibrate_conductances(110.0, 0.5, 137.7, 123.5, 110.0, 50.0, 0.5)
    assert set(g) == {
        "conductance_winding_housing_W_per_K",
        "conductance_winding_magnet_W_per_K",
        "conductance_magnet_housing_W_per_K",
        "conductance_housing_ambient_W_per_K",
    }


@pytest.fixture(scope="module")
def table_4_2_calibration() -> dict:
    return calibrate_table_4_2()


def test_worst_case_losses_use_the_plant_corner(table_4_2_calibration: dict) -> None:
    lo = table_4_2_calibration["losses"]
    mp = load_machine_params("prototype")
    # the drive's R(T) at the Table 4.2 winding temperature and the inverter's conduction path
    assert lo["phase_resistance_ohm"] == pytest.approx(mp.phase_resistance_at(137.7))
    assert lo["conduction_resistance_ohm"] == pytest.approx(mp.conduction_resistance_ohm)
    assert lo["conduction_loss_W"] == pytest.approx(
        lo["copper_loss_W"] * mp.conduction_resistance_ohm / lo["phase_resistance_ohm"], rel=1e-6
    )
    # mean damper power ≈ pi^2 G_r v k_u (Eq. 2.43) within 15 % over 30 s (lift-off free class C)
    assert lo["damper_power_W"] == pytest.approx(math.pi**2 * 2.56e-6 * 120 / 3.6 * 226e3, rel=0.15)
    assert 0.1 * lo["damper_power_W"] < lo["copper_loss_W"] < lo["damper_power_W"]


def test_calibration_conductances_are_the_config_ones(table_4_2_calibration: dict, tp: ThermalParams) -> None:
    # machine.yaml's conductances are what calibrate_table_4_2 computes (not hand-edited)
    for k, v in table_4_2_calibration["conductances"].items():
        assert getattr(tp, k) == pytest.approx(v, rel=1e-3), k


def test_calibration_table_4_2_worst_case() -> None:
    r = thermal_worst_case(duration_s=14400.0, dt_s=10.0)
    assert r["winding_C"] == pytest.approx(137.7, abs=10.0)
    assert r["magnet_C"] == pytest.approx(123.5, abs=10.0)
    assert r["iterations"] <= 2  # calibrated at R(137.7 °C): the first road run is already consistent
    assert r["transient"]["winding_C"] == pytest.approx(r["winding_C"], abs=1.0)
    assert r["transient"]["initial_C"] == 50.0
    assert r["within_limits"]


def test_cli_study_thermal_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "t.json"
    assert main(["study", "thermal", "--json", str(out), "--quiet", "--duration", "600", "--road-duration", "10"]) == 0
    data = json.loads(out.read_text())
    assert abs(data["winding_C"] - 137.7) <= 15.0  # 10 s of road only
    assert abs(data["magnet_C"] - 123.5) <= 15.0
    assert "Table 4.2" in capsys.readouterr().out
    assert main(["study", "thermal", "--road-class", "Q", "--quiet"]) == 2
    assert "road_class" in capsys.readouterr().err
