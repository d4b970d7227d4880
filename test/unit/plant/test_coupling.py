"""Vehicle–corner coupling: convergence at the default 2 ms step, order, energy consistency.

The loop is the lockstep one (``vehicle.corner_kinematics`` → ``Corner.step`` →
``vehicle.advance``), with the stroke acceleration ``body_accel − hub_accel`` of
the excitation (stroke = z_body − z_hub). Case: ISO C road at 35 km/h, seed 1,
prototype calibration, fast fidelity, constant c_eq = 5 mA/rpm.

What is measured (``vehicle damper work`` = Σ F̄_applied·Δstroke, the step-mean
force the vehicle applies, ``F_k + s·(v̄ − v_k)``, times the step's stroke change):

The numbers of each scheme are listed below the table-less summary; they are
measured by ``_run`` here (the 40 s figures once, too long for the suite).

Corner mechanical input vs the vehicle's damper work, quarter car, 10 s: the
prediction alone (``corrected=False``: v̄ = v_k + a_k·dt/2) +1.05 % (2 ms), +0.21 %
(1 ms), +0.06 % (0.5 ms): second order, but above the 0.1 % target at 2 ms (the
road under the tyre and the rotor's reflected inertia change the stroke
acceleration within the step). With :class:`CouplingCorrector` (each step redone
with the realised mean velocity, the impulse defect carried into the next reply):
+0.017 % (2 ms), +0.003 % (1 ms); P_dc −0.55 %, P_d −0.36 %, a_w +0.98 %, RH −0.07 %
against the 0.25 ms run (10 s).

The numbers asserted below are validation bounds around those measurements,
nothing is calibrated on them. The reference runs are 10 s (a 40 s 0.25 ms full
car run takes > 100 s).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
import pytest

from regen_suspension.physics.metrics import road_holding, road_holding_rms, weighted_rms
from regen_suspension.physics.road import VehicleRoad
from regen_suspension.physics.vehicle import LinearVehicle, load_full_car, load_quarter_car, simulate
from regen_suspension.plant.corner import Corner, CouplingCorrector, DamperAdapter

SPEED_MPS = 35.0 / 3.6


@dataclass
class Run:
    p_dc: np.ndarray  # mean P_dc per corner [W]
    p_d: np.ndarray  # mean P_d per corner [W]
    a_w: np.ndarray  # ISO 2631 weighted RMS of the body acceleration [m/s²]
    rh: np.ndarray  # road-holding RMS [-]
    e_corner: np.ndarray  # corners' mechanical input [J]
    w_vehicle: np.ndarray  # vehicle-side damper work [J]
    residual: np.ndarray  # corners' energy residual [J]


def _corner(ceq: float = 5.0) -> Corner:
    c = Corner.from_config("prototype", "fast")
    c.set_damping("constant_ceq", ceq_mA_per_rpm=ceq)
    c.command("enable")
    return c


def _road(dt: float, duration_s: float, full: bool) -> np.ndarray:
    car = load_full_car()
    road = VehicleRoad.iso(
        "C", SPEED_MPS, duration_s + 1.0, 1, wheelbase_m=car.wheelbase_m, track_m=car.track_m, dt_s=dt
    )
    r = np.asarray(road.heights(round(duration_s / dt)), dtype=float)
    return r if full else r[:, :1]


def _masses(vehicle: LinearVehicle, full: bool) -> tuple[np.ndarray, np.ndarray]:
    if full:
        return vehicle.corner_sprung_mass_kg, vehicle.corner_unsprung_mass_kg  # type: ignore[attr-defined]
    p = vehicle.params  # type: ignore[attr-defined]
    return np.array([p.m_s_kg]), np.array([p.m_u_kg])


@cache
def _run(dt: float, duration_s: float, full: bool = False, second_order: bool = True, corrected: bool = True) -> Run:
    """The lockstep loop written out; ``second_order=False`` passes no stroke acceleration,
    ``corrected=False`` steps the corners without :class:`CouplingCorrector` (the earlier scheme)."""
    vehicle = load_full_car() if full else load_quarter_car("front")
    road = _road(dt, duration_s, full)
    m = vehicle.n_corners
    corners = [_corner() for _ in range(m)]
    couplers = [CouplingCorrector(c) for c in corners] if corrected else None
    vehicle.discrete(dt)
    state = vehicle.initial_state(road[0])
    n = road.shape[0] - 1
    a_body, z_hub = np.empty((n, m)), np.empty((n, m))
    p_dc, p_d = np.empty((n, m)), np.empty((n, m))
    force, slope = np.empty(m), np.empty(m)
    w_vehicle = np.zeros(m)
    for k in range(n):
        exc = vehicle.corner_kinematics(state, road[k])
        x, v = exc.stroke_m, exc.stroke_velocity_mps
        acc = exc.body_accel_mps2 - exc.hub_accel_mps2 if second_order else np.zeros(m)
        for i, c in enumerate(corners):
            if couplers is None:
                out = c.step(float(x[i]), float(v[i]), dt, stroke_acceleration_mps2=float(acc[i]))
                force[i], slope[i] = out.force, out.force_slope
                p_dc[k, i], p_d[k, i] = out.power_dc, out.power_damper
            else:
                r = couplers[i].step(float(x[i]), float(v[i]), dt, None, None, float(acc[i]))
                force[i], slope[i] = r.force, r.slope
                p_dc[k, i], p_d[k, i] = r.power_dc, r.power_damper
        a_body[k], z_hub[k] = exc.body_accel_mps2, exc.z_hub_m
        new = vehicle.advance(state, road[k], road[k + 1], force, slope, dt)
        # the vehicle's damper work over the step: mean applied force F_k + s·(v̄ − v_k) times Δstroke
        d_stroke = new.x[: vehicle.n_dof] @ vehicle.stroke_map.T - x
        w_vehicle += (force + slope * (d_stroke / dt - v)) * d_stroke
        state = new
    m_s, m_u = _masses(vehicle, full)
    rh = road_holding_rms(road_holding(z_hub, road[:n], vehicle.k_u, m_s, m_u), axis=0)
    return Run(
        p_dc=p_dc.mean(axis=0),
        p_d=p_d.mean(axis=0),
        a_w=np.asarray(weighted_rms(a_body, 1.0 / dt, axis=0)),
        rh=np.asarray(rh),
        e_corner=np.array([c.e_mech for c in corners]),
        w_vehicle=w_vehicle,
        residual=np.array([c.last.energy_residual if c.last else 0.0 for c in corners]),
    )


def _rel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(a / b - 1.0)


def test_quarter_car_at_2ms_is_within_1_percent_of_the_fine_step() -> None:
    fine, coarse = _run(0.00025, 10.0), _run(0.002, 10.0)
    for name in ("p_dc", "p_d", "a_w", "rh"):
        err = _rel(getattr(coarse, name), getattr(fine, name))
        assert err.max() < 0.01, (name, err)
    # the first-order coupling (velocity held over the step, no correction) misses by several %
    first = _run(0.002, 10.0, second_order=False, corrected=False)
    assert _rel(first.p_dc, fine.p_dc).max() > 0.03
    assert _rel(first.a_w, fine.a_w).max() > 0.03


def test_corner_input_equals_the_vehicle_damper_work_within_0p1_percent_at_2ms() -> None:
    """Validation of the corrected coupling (issue item: 0.1 % at the default 2 ms step)."""
    run = _run(0.002, 10.0)
    assert _rel(run.e_corner, run.w_vehicle).max() < 1e-3
    # the prediction alone (no correction) leaves ≈ +1.1 %: the reason for the correction
    assert _rel(_run(0.002, 10.0, corrected=False).e_corner, run.w_vehicle).max() > 5e-3
    # the corner's own balance stays tight
    assert np.abs(run.residual).max() < 1e-3 * run.e_corner.min()


def test_coupling_defect_converges_with_the_step() -> None:
    """Corrected: the defect falls ≥ 3× per halving; the predictor alone is second order (≈ 4×)."""
    corrected = {dt: abs(_run(dt, 5.0).e_corner / _run(dt, 5.0).w_vehicle - 1.0)[0] for dt in (0.002, 0.001)}
    assert corrected[0.002] < 1e-3 and corrected[0.001] < corrected[0.002] / 3.0, corrected
    pred = {
        dt: (_run(dt, 5.0, corrected=False).e_corner / _run(dt, 5.0, corrected=False).w_vehicle - 1.0)[0]
        for dt in (0.002, 0.001, 0.0005)
    }
    assert 3.0 < pred[0.002] / pred[0.001] < 6.0 and 3.0 < pred[0.001] / pred[0.0005] < 6.0, pred
    first = {
        dt: (
            _run(dt, 5.0, second_order=False, corrected=False).e_corner
            / _run(dt, 5.0, second_order=False, corrected=False).w_vehicle
            - 1.0
        )[0]
        for dt in (0.002, 0.001)
    }
    assert 1.5 < first[0.002] / first[0.001] < 2.8, first


@pytest.mark.slow
def test_full_car_at_2ms_is_within_1_percent_of_the_fine_step() -> None:
    fine, coarse = _run(0.00025, 10.0, full=True), _run(0.002, 10.0, full=True)
    for name, bound in (("p_dc", 0.01), ("p_d", 0.01), ("a_w", 0.01), ("rh", 0.01)):
        err = _rel(getattr(coarse, name), getattr(fine, name))
        assert err.max() < bound, (name, err)
    assert _rel(coarse.e_corner, coarse.w_vehicle).max() < 1e-3
    assert _rel(fine.e_corner, fine.w_vehicle).max() < 1e-3


def test_correct_redoes_the_step_exactly() -> None:
    """step(predicted) + correct(v̄) equals a step taken with v̄ directly, bit for bit, over 3,000
    steps with thermal updates and an injected fault: the snapshot restores all a step changes."""
    from regen_suspension.plant.corner import corner_output_fields

    a, b = _corner(), _corner()
    a.enable_correction()
    rng = np.random.default_rng(1)
    dt = 0.002
    names = corner_output_fields()
    for k in range(3000):
        v = 0.3 * np.sin(0.01 * k) + 0.05 * rng.standard_normal()
        x = 0.01 * np.cos(0.01 * k)
        acc = 2.0 * 0.01 * rng.standard_normal() / dt
        a.step(x, v, dt, stroke_acceleration_mps2=3.0)
        oa = a.correct(v + 0.5 * acc * dt)
        ob = b.step(x, v, dt, stroke_acceleration_mps2=acc)
        if k == 1500:
            a.inject_fault("overcurrent", 0.1)
            b.inject_fault("overcurrent", 0.1)
        for n in names:
            va, vb = getattr(oa, n), getattr(ob, n)
            assert va == vb or (va != va and vb != vb), (k, n, va, vb)
    assert int(oa.control_state) == 3  # the fault latched in both
    # a command between the step and its correction keeps the step as it was
    a.command("reset")
    assert not a.can_correct
    with pytest.raises(RuntimeError, match="no step to correct"):
        a.correct(0.1)


def test_simulate_passes_the_stroke_acceleration_to_the_adapter() -> None:
    """``simulate`` with a DamperAdapter equals the written-out corrected second-order loop."""
    dt, T = 0.002, 1.0
    road = _road(dt, T, full=False)
    vehicle = load_quarter_car("front")
    adapter = DamperAdapter(_corner())
    res = simulate(vehicle, adapter, road, dt, record=("damper_force_N",), use_damper_reference=False)
    cc = CouplingCorrector(_corner())
    vehicle.discrete(dt)
    state = vehicle.initial_state(road[0])
    forces = []
    for k in range(road.shape[0] - 1):
        exc = vehicle.corner_kinematics(state, road[k])
        a = float(exc.body_accel_mps2[0] - exc.hub_accel_mps2[0])
        r = cc.step(float(exc.stroke_m[0]), float(exc.stroke_velocity_mps[0]), dt, None, None, a)
        forces.append(r.force)
        state = vehicle.advance(state, road[k], road[k + 1], [r.force], [r.slope], dt)
    np.testing.assert_allclose(res["damper_force_N"][:, 0], forces, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(res.final_state.x, state.x, rtol=1e-12, atol=1e-15)
    # a new run does not "correct" its first step with the last stroke of the previous run
    adapter.reset_coupling()
    assert all(not c.can_correct for c in adapter.corners)


def test_zero_acceleration_is_the_first_order_step_and_the_reply_is_the_linearisation() -> None:
    a, b = _corner(), _corner()
    for k in range(50):
        v = 0.3 * np.sin(0.2 * k)
        oa = a.step(0.01 * np.cos(0.2 * k), v, 0.002)
        ob = b.step(0.01 * np.cos(0.2 * k), v, 0.002, stroke_acceleration_mps2=0.0)
        assert oa == ob
        assert oa.force == oa.force_mean and oa.stroke_velocity_mean == oa.stroke_velocity == v
    c = _corner()
    out = c.step(0.0, 0.2, 0.002, stroke_acceleration_mps2=5.0)
    assert out.stroke_velocity == 0.2
    assert out.stroke_velocity_mean == pytest.approx(0.2 + 5.0 * 0.001)
    # the reply is the step's force linearised back to the excitation's velocity
    assert out.force == pytest.approx(out.force_mean - out.force_slope * 5.0 * 0.001)
    assert out.power_damper == pytest.approx(out.force_mean * out.stroke_velocity_mean)
    with pytest.raises(ValueError, match="stroke_acceleration_mps2"):
        c.step(0.0, 0.2, 0.002, stroke_acceleration_mps2=float("nan"))


@pytest.mark.parametrize("fidelity", ["fast", "detailed"])
def test_energy_balance_stays_tight_with_the_acceleration(fidelity: str) -> None:
    """A 3 Hz sine from rest (sampled at the step starts, with its acceleration): the balance closes."""
    amp, f, dt = 0.02, 3.0, 0.002
    w = 2 * np.pi * f
    c = Corner.from_config("prototype", fidelity)
    c.set_damping("constant_ceq", ceq_mA_per_rpm=5.0)
    c.command("enable")
    out = None
    for k in range(round(2.0 / f / dt)):
        t = k * dt
        acc = amp * w * w * np.cos(w * t)
        out = c.step(-amp * np.cos(w * t), amp * w * np.sin(w * t), dt, stroke_acceleration_mps2=acc)
        assert out.stroke_velocity_mean == pytest.approx(out.stroke_velocity + 0.5 * acc * dt)
    assert out is not None and out.energy_damper > 50.0
    assert abs(out.energy_residual) < 1e-3 * out.energy_damper
