"""Virtual benches against the thesis numbers: Table 6.2 (prototype), Fig. 6.8 (design), §6.2.2."""

from __future__ import annotations

import pytest

from regen_suspension.plant.corner import load_corner_config
from regen_suspension.studies.bench_dynamic import run_dynamic_bench
from regen_suspension.studies.bench_static import run_static_bench


@pytest.fixture(scope="module")
def prototype_static() -> dict:
    return run_static_bench("prototype").to_json()


# (key, target, tolerance) of Table 6.2, percent
TABLE_6_2 = [
    ("eta_t_max", 41.7, 3.0),
    ("eta_v_at_max", 85.5, 5.0),
    ("eta_hm_at_max", 62.4, 8.0),
    ("eta_e_at_max", 78.2, 5.0),
]
TABLE_6_2_MEANS = [("eta_v", 85.6, 4.0), ("eta_hm", 44.0, 8.0), ("eta_e", 78.3, 4.0), ("eta_t", 28.0, 4.0)]


@pytest.mark.parametrize(("key", "target", "tol"), TABLE_6_2)
def test_static_bench_prototype_optimum(prototype_static: dict, key: str, target: float, tol: float) -> None:
    assert abs(prototype_static[key] - target) <= tol, (key, prototype_static[key])


@pytest.mark.parametrize(("key", "target", "tol"), TABLE_6_2_MEANS)
def test_static_bench_prototype_means(prototype_static: dict, key: str, target: float, tol: float) -> None:
    assert abs(prototype_static["mean"][key] - target) <= tol, (key, prototype_static["mean"][key])


def test_static_bench_prototype_min_force(prototype_static: dict) -> None:
    # §6.1.2: about 500 N at 0.5 m/s on the prototype, bridge off
    assert 400.0 < prototype_static["min_force_at_0p5_mps_N"] < 600.0
    assert prototype_static["force_range_N"] == [0.0, 1400.0]


def test_static_bench_design_map() -> None:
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
