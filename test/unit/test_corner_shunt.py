"""Corner in a quarter car: Fig. 2.14 shunt optimum, fast vs detailed on a road, parameter errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from regen_suspension.physics.road import VehicleRoad
from regen_suspension.physics.vehicle import load_quarter_car, simulate
from regen_suspension.plant.corner import Corner, DamperAdapter
from regen_suspension.studies.shunt import default_resistances, run_shunt_study


def test_shunt_study_optimum() -> None:
    # coarse: 11 resistances over 0.01-1 ohm, 10 s of class C at 35 km/h (the CLI runs 21 x 60 s)
    r = run_shunt_study(default_resistances(11), calibration="design", duration_s=10.0)
    d = r.to_json()
    assert 0.10 <= d["rext_opt_ohm"] <= 0.20  # Fig. 2.14: 0.14 ohm
    rows = d["rows"]
    pg = [row["harvested_power_W"] for row in rows]
    assert pg[0] < max(pg) and pg[-1] < max(pg)  # an interior maximum
    for row in rows:
        assert 0.0 < row["eta_g"] < 1.0
        # Eq. 2.43: the damper power hardly depends on the damping (55.5 W for a long run)
        assert 40.0 < row["damper_power_W"] < 70.0
        assert math.isfinite(row["weighted_accel_rms_mps2"]) and 0.0 < row["road_holding_rms"] < 1.0
    # stiffer damping (smaller R_ext) -> harsher ride
    assert rows[0]["weighted_accel_rms_mps2"] > rows[-1]["weighted_accel_rms_mps2"]
    # no inverter on the shunt stage: the loss-split band is closed at the value
    assert d["harvested_power_band_W"] == [d["harvested_power_max_W"]] * 2


@pytest.fixture(scope="module")
def road_stroke() -> tuple[np.ndarray, np.ndarray]:
    """Stroke and stroke velocity of the front quarter car on ISO C at 35 km/h (5 s, 500 Hz)."""
    veh = load_quarter_car("front")
    dt, n = 0.002, 2500
    road = VehicleRoad.iso("C", 35 / 3.6, n * dt, 2, dt_s=dt).heights(n)[:, :1]
    c = Corner.from_config("prototype", "fast")
    c.set_power_stage("shunt", 0.15)
    res = simulate(veh, DamperAdapter(c), road, dt, record=("stroke_m", "stroke_velocity_mps"))
    return res["stroke_m"][:, 0], res["stroke_velocity_mps"][:, 0]


def _replay(fidelity: str, stage: str, x: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    c = Corner.from_config("design", fidelity)
    c.command("enable")
    c.set_damping("constant_ceq", ceq_mA_per_rpm=4.0)
    if stage == "shunt":
        c.set_power_stage("shunt", 0.15)
    f = np.empty(x.size)
    for k in range(x.size):
        o = c.step(float(x[k]), float(v[k]), 0.002)
        f[k] = o.force
    harvested = o.energy_load if stage == "shunt" else o.energy_dc
    return float(np.sqrt(np.mean(f**2))), harvested


@pytest.mark.parametrize("stage", ["shunt", "inverter"])
def test_fast_and_detailed_agree_on_a_road(road_stroke: tuple[np.ndarray, np.ndarray], stage: str) -> None:
    x, v = road_stroke
    f_fast, e_fast = _replay("fast", stage, x, v)
    f_det, e_det = _replay("detailed", stage, x, v)
    # issue 4: force RMS and harvested energy (load for the shunt, battery side for the
    # inverter with constant c_eq) within 3 %; the fast mode runs the same Hall speed
    # estimator as the detailed one, by events (about 1 % apart here)
    assert abs(f_fast - f_det) / f_det < 0.03
    assert abs(e_fast - e_det) / e_det < 0.03


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda c: c.step(0.0, 0.1, 0.0), "dt_s"),
        (lambda c: c.step(float("nan"), 0.1, 0.002), "stroke_m"),
        (lambda c: c.set_power_stage("shunt", -0.1), "load_resistance_ohm"),
        (lambda c: c.set_power_stage("bogus", 0.1), "power_stage"),
        (lambda c: c.step_pump(-1e-4, 0.002), "flow_m3ps"),
        (lambda c: c.set_damping("constant_ceq", ceq_mA_per_rpm=float("nan")), "ceq_mA_per_rpm"),
    ],
)
def test_corner_bad_parameters_name_themselves(call: object, name: str) -> None:
    c = Corner.from_config("prototype", "fast")
    with pytest.raises(ValueError, match=name):
        call(c)  # type: ignore[operator]


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"resistances_ohm": [0.1, -0.2]}, "resistances_ohm"),
        ({"duration_s": 2.0}, "duration_s"),
        ({"dt_s": 0.0}, "dt_s"),
        ({"speed_kmh": -5.0}, "speed_kmh"),
    ],
)
def test_shunt_study_bad_parameters(kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        run_shunt_study(**kwargs)


def test_fidelity_and_quadratic_leak_validation() -> None:
    from regen_suspension.physics.hydraulics import PumpLossParams

    with pytest.raises(ValueError, match="fidelity"):
        Corner.from_config("prototype", "exact")
    with pytest.raises(ValueError, match="leak_coeff_quadratic_m3psPa2"):
        PumpLossParams(leak_coeff_quadratic_m3psPa2=-1.0).validate()


def test_temperatures_follow_the_losses_and_trip() -> None:
    from regen_suspension.physics.thermal import ThermalNetwork, load_thermal_params

    c = Corner.from_config("prototype", "fast")
    c.command("enable")
    c.set_damping("constant_ceq", ceq_mA_per_rpm=12.0)
    t0 = c.step(0.0, 0.0, 0.002).temperature_winding
    assert t0 == pytest.approx(load_thermal_params("prototype").initial_C)
    for _ in range(2500):  # 5 s at 0.6 m/s: ~30 A, copper loss ~30 W
        out = c.step(0.0, 0.6, 0.002)
    assert out.temperature_winding > t0 + 0.5
    assert out.temperature_winding > out.temperature_magnet >= out.temperature_housing > t0 - 1e-9
    assert int(out.control_state) == 2
    # a winding above its 180 °C limit trips the bridge (Table 5.1 transition c) and blocks the reset
    hot = ThermalNetwork(load_thermal_params("prototype").with_changes(initial_C=185.0))
    c2 = Corner(
        c.config, c.drive, c.state_machine, rotor_inertia_kgm2=c.J, thermal=hot, machine_params=c.machine_params
    )
    c2.command("reset")
    c2.command("enable")
    for _ in range(60):
        out = c2.step(0.0, 0.3, 0.002)
    assert int(out.control_state) == 3 and out.fault_flags & (1 << 1)
    ok, _, _ = c2.command("reset")
    assert not ok


def test_winding_resistance_follows_the_winding_temperature() -> None:
    from regen_suspension.physics.thermal import ThermalNetwork, load_thermal_params

    c = Corner.from_config("prototype", "fast")
    mp = c.machine_params
    assert mp is not None
    alpha, t_ref = mp.resistance_temperature_coefficient_per_K, mp.resistance_reference_temperature_C
    assert alpha == pytest.approx(0.00393) and t_ref == pytest.approx(20.0)
    t0 = load_thermal_params("prototype").initial_C
    # copper: R(T) = R_20 (1 + alpha (T - 20)), set from the network's initial temperature
    assert c.drive.phase_resistance == pytest.approx(mp.phase_resistance_ohm * (1 + alpha * (t0 - 20.0)))
    calls = []
    setter = c.drive.set_winding_temperature

    def spy(t: float) -> None:
        calls.append(t)
        setter(t)

    c.drive.set_winding_temperature = spy  # type: ignore[method-assign,assignment]
    c.command("enable")
    c.set_damping("constant_ceq", ceq_mA_per_rpm=12.0)
    n = 2500
    for _ in range(n):  # 5 s at 0.6 m/s: ~30 A, the winding warms by a few K
        out = c.step(0.0, 0.6, 0.002)
    t_w = out.temperature_winding
    assert t_w > t0 + 1.0
    # re-evaluated only in steps of resistance_update_step_K, never per step
    step_K = c.config.resistance_update_step_K
    assert 1 <= len(calls) <= (t_w - t0) / step_K + 1 and len(calls) < n / 100
    assert abs(c.drive.winding_temperature - t_w) <= step_K
    r_now = mp.phase_resistance_at(c.drive.winding_temperature)
    assert c.drive.phase_resistance == pytest.approx(r_now)
    # the copper loss uses it: 3/2 R(T) |i|^2
    assert out.power_loss_copper == pytest.approx(1.5 * r_now * (out.current_d**2 + out.current_q**2), rel=0.02)
    # a hot winding has the resistance of its temperature
    hot = ThermalNetwork(load_thermal_params("prototype").with_changes(initial_C=120.0))
    c2 = Corner(c.config, c.drive, None, rotor_inertia_kgm2=c.J, thermal=hot, machine_params=mp)
    assert c2.drive.phase_resistance == pytest.approx(mp.phase_resistance_ohm * (1 + alpha * 100.0))
    # no network: the reference value
    c3 = Corner.from_config("prototype", "fast")
    c4 = Corner(c3.config, c3.drive.__class__(mp), None, rotor_inertia_kgm2=c3.J, machine_params=mp)
    assert c4.drive.phase_resistance == pytest.approx(mp.phase_resistance_ohm)
