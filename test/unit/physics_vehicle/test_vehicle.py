"""Quarter car and full car: exact discretisation, frequency response, tyre contact, energy, lockstep API."""

import itertools

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from regen_suspension.physics import road, vehicle
from regen_suspension.physics.vehicle import LinearDamper, MapDamper, simulate

DT = 0.002


@pytest.fixture(scope="module")
def quarter():
    return vehicle.load_quarter_car("front")


@pytest.fixture(scope="module")
def full():
    return vehicle.load_full_car()


def _reference(veh, x0, r, dt, c):
    """Tight scipy reference: DOP853 per step with the tyre contact pattern fixed at the step start."""
    x = x0.copy()
    nd = veh.n_dof
    out = [x.copy()]
    for k in range(r.shape[0] - 1):
        z_u = veh.hub_map @ x[:nd]
        contact = (veh.delta0 + r[k] - z_u) > 0
        A, B_r, _, b_air = veh.continuous(contact, damping=c)
        r0, r1 = r[k], r[k + 1]

        def f(t, y, A=A, B_r=B_r, b_air=b_air, r0=r0, r1=r1, t0=k * dt):
            return A @ y + B_r @ (r0 + (r1 - r0) * (t - t0) / dt) + b_air

        x = solve_ivp(f, (k * dt, (k + 1) * dt), x, method="DOP853", rtol=1e-12, atol=1e-15).y[:, -1]
        out.append(x.copy())
    return np.array(out)


def test_config_values_table_2_2(quarter, full):
    p = quarter.params
    assert (p.m_s_kg, p.m_u_kg, p.k_s_Npm, p.k_u_Npm) == (416.5, 40.0, 23260.0, 226000.0)
    rear = vehicle.load_quarter_car("rear").params
    assert (rear.m_s_kg, rear.m_u_kg, rear.k_s_Npm, rear.k_u_Npm) == (256.0, 30.0, 21740.0, 206000.0)
    assert full.a_m == pytest.approx(0.978, abs=1e-3)
    assert full.body_mass_kg == pytest.approx(1345.0)
    with pytest.raises(ValueError, match="corner"):
        vehicle.load_quarter_car("middle")
    with pytest.raises(ValueError, match="c_Nspm"):
        LinearDamper(0.0)


@pytest.mark.parametrize("model", ["quarter", "full"])
def test_exact_discretisation_matches_tight_scipy_reference(model, quarter, full):
    veh = quarter if model == "quarter" else full
    vr = road.VehicleRoad.iso("D", 60 / 3.6, 2.0, seed=4, dt_s=DT)
    r = vr.heights(400)
    r = r[:, :1] if model == "quarter" else r
    res = simulate(veh, LinearDamper(1500.0), r, DT, record=("z_body_m",))
    x0 = veh.initial_state(r[0]).x
    ref = _reference(veh, x0, r, DT, 1500.0)
    err = np.abs(res.final_state.x - ref[-1]).max() / np.abs(ref).max()
    assert err < 1e-9


def test_lift_off_discretisation_matches_reference_and_tyre_never_pulls(quarter):
    # 8 cm step down at 60 km/h: the wheel leaves the road, then lands
    prof = road.event_profile("step", amplitude_m=-0.08, start_m=2.0, total_length_m=20.0)
    vr = road.VehicleRoad(prof, 60 / 3.6, 2.57, DT)
    r = vr.heights(300)[:, :1]
    res = simulate(quarter, LinearDamper(1500.0), r, DT, record=("tyre_force_N", "z_hub_m"))
    tyre = res["tyre_force_N"]
    assert np.all(tyre >= 0.0)
    assert np.sum(tyre == 0.0) >= 3  # it did lose contact
    ref = _reference(quarter, quarter.initial_state(r[0]).x, r, DT, 1500.0)
    err = np.abs(res.final_state.x - ref[-1]).max() / np.abs(ref).max()
    assert err < 1e-9


def test_full_car_tyres_never_tensile_on_a_rough_road(full):
    vr = road.VehicleRoad.iso("E", 90 / 3.6, 10.0, seed=1, dt_s=DT)
    r = vr.heights(5000)
    res = simulate(full, LinearDamper(1500.0), r, DT, record=("tyre_force_N",))
    tyre = res["tyre_force_N"]
    assert np.all(tyre >= 0.0)
    assert np.mean(tyre == 0.0) > 0.001  # lift-off happens on class E at 90 km/h
    assert np.all(np.isfinite(res.final_state.x))


def test_quarter_car_frequency_response_against_analytic(quarter):
    c = 1500.0
    f = np.array([0.5, 1.0, 2.0, 5.0, 8.0, 11.0, 15.0, 20.0])
    n = 5000
    t = np.arange(n + 1) * DT
    amp = 1e-3
    r = amp * np.sin(2 * np.pi * f[None, :] * t[:, None])[:, :, None]  # (n+1, B, 1): all frequencies at once
    res = simulate(quarter, LinearDamper(c), r, DT, record=("z_body_m", "stroke_m", "a_body_mps2"))
    k0 = 2500
    tt = res.t_s[k0:]
    H = quarter.transfer_functions(f, c)
    # the road is held linearly between steps: its fundamental is scaled by sinc²(f·dt)
    foh = np.sinc(f * DT) ** 2
    for ch, key in (("z_body_m", "z_s"), ("stroke_m", "stroke"), ("a_body_mps2", "a_s")):
        y = res[ch][k0:, :, 0]
        for i, fi in enumerate(f):
            basis = np.column_stack([np.sin(2 * np.pi * fi * tt), np.cos(2 * np.pi * fi * tt)])
            (s_, c_), *_ = np.linalg.lstsq(basis, y[:, i], rcond=None)
            measured = (s_ + 1j * c_) / amp
            expected = H[key][i] * foh[i]
            assert abs(measured - expected) < 2e-3 * abs(expected), (ch, fi, measured, expected)


def test_continuous_model_transfer_function_equals_eq_2_29_2_30(quarter):
    A, B_r, _, _ = quarter.continuous(damping=2000.0)
    f = np.logspace(-1, 2, 30)
    H = quarter.transfer_functions(f, 2000.0)
    for i, fi in enumerate(f):
        s = 2j * np.pi * fi
        X = np.linalg.solve(s * np.eye(4) - A, B_r[:, 0])
        assert abs(X[0] - H["z_s"][i]) < 1e-9 * abs(H["z_s"][i])
        assert abs(X[1] - H["z_u"][i]) < 1e-9 * abs(H["z_u"][i])


def test_full_car_energy_balance(full):
    n = 30000
    vr = road.VehicleRoad.iso("C", 35 / 3.6, n * DT, seed=5, dt_s=DT)
    r = vr.heights(n)
    res = simulate(full, LinearDamper(1500.0), r, DT, record=("damper_power_W", "tyre_force_N", "z_hub_m"))
    # road work: dynamic tyre force × road velocity (road piecewise linear: velocity constant per step)
    r_dot = np.diff(r, axis=0) / DT
    tyre_dyn = res["tyre_force_N"] - full.static_load_N
    # trapezoid of the tyre force over each step (needs the final sample too)
    final_exc = full.corner_kinematics(res.final_state, r[-1])
    tyre_all = np.concatenate([tyre_dyn, (final_exc.tyre_force_N - full.static_load_N)[None]], axis=0)
    W_road = np.sum(0.5 * (tyre_all[:-1] + tyre_all[1:]) * r_dot) * DT
    P = res["damper_power_W"].sum(axis=1)
    P_end = float(np.sum(full.reference_damping * final_exc.stroke_velocity_mps**2))
    W_damp = (np.sum(P) - 0.5 * P[0] + 0.5 * P_end) * DT
    x0 = full.initial_state(r[0]).x
    dE = float(full.stored_energy(res.final_state.x, r[-1]) - full.stored_energy(x0, r[0]))
    assert tyre_dyn.min() > -full.static_load_N.min()  # no lift-off in this run
    assert abs(W_road - (W_damp + dE)) < 0.005 * W_road


def test_lockstep_calls_are_bit_identical_to_simulate(full):
    vr = road.VehicleRoad.iso("C", 10.0, 2.0, seed=1, dt_s=DT)
    r = vr.heights(300)
    damper = MapDamper([-1.0, 0.0, 0.1, 1.0], [-800.0, 0.0, 300.0, 2500.0])
    res = simulate(full, damper, r, DT, record=("damper_force_N", "a_body_mps2"))
    stepper = vehicle.VehicleStepper(full, r[0], DT)
    forces, acc = [], []
    for k in range(300):
        exc = stepper.excitation()
        F, s = damper.step(exc.stroke_m, exc.stroke_velocity_mps, DT)
        forces.append(F)
        acc.append(exc.body_accel_mps2)
        stepper.step(F, s, r[k + 1])
    assert np.array_equal(np.array(forces), res["damper_force_N"])
    assert np.array_equal(np.array(acc), res["a_body_mps2"])
    assert np.array_equal(stepper.state.x, res.final_state.x)


def test_batched_variants_equal_individual_runs(full):
    vr = road.VehicleRoad.iso("C", 10.0, 1.0, seed=1, dt_s=DT)
    r = vr.heights(200)
    cs = np.array([800.0, 1500.0, 3500.0])
    batch = simulate(full, LinearDamper(cs[:, None] * np.ones(4)), r, DT, record=("damper_power_W",))
    for i, c in enumerate(cs):
        one = simulate(full, LinearDamper(np.full((1, 4), c)), r, DT, record=("damper_power_W",))
        np.testing.assert_allclose(batch["damper_power_W"][:, i], one["damper_power_W"][:, 0], rtol=1e-10, atol=1e-10)


def test_implicit_slope_coupling_is_stable_and_accurate_for_stiff_damping(quarter):
    vr = road.VehicleRoad.iso("C", 35 / 3.6, 4.0, seed=1, dt_s=DT)
    r = vr.heights(2000)[:, :1]
    c = 50_000.0  # stiff: c·dt/m_u = 2.5
    soft_ref = vehicle.QuarterCar(quarter.params, reference_damping=1500.0)
    implicit = simulate(soft_ref, LinearDamper(np.array([[c]])), r, DT, record=("z_body_m",))
    exact = simulate(quarter, LinearDamper(c), r, DT, record=("z_body_m",))
    assert np.all(np.isfinite(implicit["z_body_m"]))
    assert implicit["z_body_m"].shape == (2000, 1, 1)
    err = np.abs(implicit["z_body_m"][:, 0] - exact["z_body_m"]).max()
    assert err < 1e-3 * np.abs(exact["z_body_m"]).max()


def test_step_size_convergence_with_a_nonlinear_damper(quarter):
    prof = road.generate_profile("C", 200.0, seed=9, start_m=-5.0)
    damper = MapDamper([-2.0, -0.1, 0.0, 0.1, 2.0], [-2500.0, -200.0, 0.0, 400.0, 6000.0])
    T = 4.0
    finals = {}
    for dt in (0.004, 0.002, 0.001, 0.0005, 0.000125):
        vr = road.VehicleRoad(prof, 35 / 3.6, 2.57, dt)
        r = vr.heights(round(T / dt))[:, :1]
        finals[dt] = simulate(quarter, damper, r, dt, record=()).final_state.x
    ref = finals.pop(0.000125)
    errs = [np.abs(finals[dt] - ref).max() / np.abs(ref).max() for dt in (0.004, 0.002, 0.001, 0.0005)]
    assert errs[-1] < 1e-3
    for coarse, fine in itertools.pairwise(errs):
        assert fine < 0.75 * coarse  # converges at least at first order-ish
