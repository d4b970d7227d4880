"""Virtual benches against the thesis numbers: Table 6.2 (prototype), Fig. 6.8 (design), §6.2.2."""

from __future__ import annotations

import pytest

from regen_suspension.physics.machine import load_machine_config, load_machine_params
from regen_suspension.plant.corner import load_corner_config
from regen_suspension.studies.bench_dynamic import run_dynamic_bench
from regen_suspension.studies.bench_static import bench_conditions, fit_inverter_loss, run_static_bench


@pytest.fixture(scope="module")
def prototype_static() -> dict:
    return run_static_bench("prototype").to_json()


# (key, target, tolerance) of Table 6.2, percent. The pump-loss parameters are fitted to these
# (calibration, config/corners.yaml); eta_e at the optimum is predicted (validation).
TABLE_6_2_CALIBRATION = [("eta_t_max", 41.7, 3.0), ("eta_v_at_max", 85.5, 5.0), ("eta_hm_at_max", 62.4, 8.0)]
TABLE_6_2_MEANS_CALIBRATION = [("eta_v", 85.6, 4.0), ("eta_hm", 44.0, 8.0), ("eta_t", 28.0, 4.0)]


@pytest.mark.parametrize(("key", "target", "tol"), TABLE_6_2_CALIBRATION)
def test_calibration_static_bench_prototype_optimum(
    prototype_static: dict, key: str, target: float, tol: float
) -> None:
    assert abs(prototype_static[key] - target) <= tol, (key, prototype_static[key])


@pytest.mark.parametrize(("key", "target", "tol"), TABLE_6_2_MEANS_CALIBRATION)
def test_calibration_static_bench_prototype_means(prototype_static: dict, key: str, target: float, tol: float) -> None:
    assert abs(prototype_static["mean"][key] - target) <= tol, (key, prototype_static["mean"][key])


def test_bench_runs_at_the_bench_temperature(prototype_static: dict) -> None:
    mp = load_machine_params("prototype")
    T = bench_conditions("prototype")["temperature_C"]
    assert T == pytest.approx(26.85)  # 300 K, Table 3.2
    assert prototype_static["bench_temperature_C"] == pytest.approx(T)
    assert prototype_static["phase_resistance_ohm"] == pytest.approx(mp.phase_resistance_at(T))


def test_calibration_switching_time_reproduces_mean_eta_e(prototype_static: dict) -> None:
    # t_sw of machine.yaml is fitted to the Table 6.2 mean eta_e 78.3 % on this bench
    assert prototype_static["mean"]["eta_e"] == pytest.approx(78.3, abs=0.5)


def test_calibration_speed_end_reproduces_mean_eta_e() -> None:
    k = float(load_machine_config("prototype")[0]["loss_split"]["speed_loss_W_per_radps"])
    d = run_static_bench("prototype", machine_changes={"switching_time_s": 0.0}, speed_loss_W_per_radps=k).summary
    assert d["mean"]["eta_e"] == pytest.approx(78.3, abs=0.5)


def test_calibration_fit_is_reproducible() -> None:
    # the config value is what `regen-suspension bench static --fit-inverter-loss` computes (not a hand-edited number)
    fit = fit_inverter_loss("prototype", "current", xtol=1e-3)
    t_sw = load_machine_params("prototype").switching_time_s
    assert fit["value"] == pytest.approx(t_sw, rel=5e-3)
    assert fit["summary"]["mean"]["eta_e"] == pytest.approx(78.3, abs=0.05)
    with pytest.raises(ValueError, match="form"):
        fit_inverter_loss("prototype", "voltage")


def test_validation_eta_e_at_the_optimum(prototype_static: dict) -> None:
    assert prototype_static["eta_e_at_max"] == pytest.approx(78.2, abs=3.0)  # Table 6.2, predicted


def test_validation_eta_e_minimum(prototype_static: dict) -> None:
    assert prototype_static["min"]["eta_e"] == pytest.approx(50.1, abs=6.0)  # Table 6.2, predicted


@pytest.mark.xfail(
    strict=True, reason="known: the bench map's eta_e spread is 9.6 % against 7.5 +- 1.5 (validation.md)"
)
def test_validation_eta_e_spread(prototype_static: dict) -> None:
    assert prototype_static["std"]["eta_e"] == pytest.approx(7.5, abs=1.5)


def test_calibration_static_bench_prototype_min_force(prototype_static: dict) -> None:
    # §6.1.2: about 500 N at 0.5 m/s on the prototype, bridge off
    assert 400.0 < prototype_static["min_force_at_0p5_mps_N"] < 600.0
    assert prototype_static["force_range_N"] == [0.0, 1400.0]


def test_calibration_static_bench_design_map() -> None:
    d = run_static_bench("design").to_json()  # map 0-1000 N as Fig. 6.8
    assert d["force_range_N"] == [0.0, 1000.0]
    assert abs(d["eta_t_max"] - 48.7) <= 3.0
    # §6.1.2: about 200 N at 0.5 m/s in the design model (fitted 235 N, see corners.yaml)
    assert 150.0 < d["min_force_at_0p5_mps_N"] < 260.0


def test_dynamic_bench_efficiency_and_cavitation() -> None:
    assert load_corner_config("prototype").circuit.accumulator_preload_Pa == pytest.approx(6e5)  # 6 bar
    r = run_dynamic_bench("prototype", (100, 300, 500, 600, 800, 1000), (4.0, 12.0), keep_loops=False)
    d = r.to_json()
    # §6.2.2: "slightly above 30 %"
    assert 30.0 <= d["eta_t_best"] <= 36.0
    cav = d["cavitation_by_speed_mmps"]
    assert not any(cav[s] for s in ("100", "300", "500", "600"))
    assert cav["800"] and cav["1000"]


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"force_max_N": -1.0}, "force_max_N"),
        ({"speeds_mps": [0.5, float("nan")]}, "speeds_mps"),
        ({"n_ceq": 1}, "n_ceq"),
    ],
)
def test_static_bench_bad_parameters(kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        run_static_bench("prototype", **kwargs)
