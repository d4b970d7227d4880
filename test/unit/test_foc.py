"""Drive: FOC current loop (fast/detailed), Hall estimator, power stages, energy balance (thesis §5.2)."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from regen_suspension.control.foc import (
    FocCurrentController,
    clarke,
    inverse_clarke,
    inverse_park,
    park,
    svm_duty_cycles,
)
from regen_suspension.control.hall import HallEstimator
from regen_suspension.control.laws import DampingCommand, LawInputs
from regen_suspension.physics.machine import MachineParams, diode_bridge_onset_speed, load_machine_params
from regen_suspension.plant.drive import Drive, DriveOutput, make_drive

RPM = 60.0 / (2.0 * math.pi)
DT = 0.002


@pytest.fixture(scope="module")
def params() -> MachineParams:
    return load_machine_params("prototype")


def run(drive: Drive, omega: float, t: float, dt: float = DT, **kw: Any) -> DriveOutput:
    out = None
    for _ in range(round(t / dt)):
        out = drive.step(omega, dt, **kw)
    assert out is not None
    return out


def piston_damping(out: DriveOutput, omega: float, p: MachineParams) -> float:
    tau = p.transmission_ratio_m_per_rad
    return (out.torque_Nm / tau) / (omega * tau)


# ---------------------------------------------------------------- transforms
def test_transforms_round_trip() -> None:
    rng = np.random.default_rng(1)
    d, q, th = rng.normal(size=(3, 20))
    al, be = inverse_park(d, q, th)
    a, b, c = inverse_clarke(al, be)
    np.testing.assert_allclose(a + b + c, 0.0, atol=1e-12)
    al2, be2 = clarke(a, b)
    d2, q2 = park(al2, be2, th)
    np.testing.assert_allclose([d2, q2], [d, q], atol=1e-12)
    # amplitude invariance: phase peak = |v_dq|
    _, _, _ = svm_duty_cycles(a, b, c, 48.0)
    th_sweep = np.linspace(0, 2 * np.pi, 361)
    va, vb, vc = inverse_clarke(*inverse_park(0.0, 27.0, th_sweep))
    assert np.max(va) == pytest.approx(27.0, rel=1e-4)
    # SVM stays linear up to V_dc/sqrt(3): duties within [0, 1] and line voltages reproduced
    da, db, dc = svm_duty_cycles(va, vb, vc, 48.0)
    assert np.all((dc >= 0) & (dc <= 1))
    assert np.all((da >= 0) & (da <= 1))
    np.testing.assert_allclose((da - db) * 48.0, va - vb, atol=1e-9)


def test_current_controller_period_is_the_transform_chain() -> None:
    # one PWM period = Clarke → Park(θ̂) → PI → inverse Park(θ_out) → inverse Clarke → SVM
    K_p, K_i, V_lim, V_dc, h = 2.0, 900.0, 27.7, 48.0, 2.5e-5
    limited = 0
    ctrl = FocCurrentController(K_p, K_i, V_lim, V_dc)
    ctrl.set_sample_period(h)
    rng = np.random.default_rng(5)
    for i_a, i_b, th, th_out, i_dr, i_qr in rng.normal(size=(50, 6)) * [10, 10, 3, 3, 10, 10]:
        x0 = ctrl.integrator
        d_a, d_b, d_c, v_ref = ctrl.period(i_a, i_b, th, th_out, complex(i_dr, i_qr))
        i_d, i_q = park(*clarke(i_a, i_b), th)
        e = complex(i_dr - i_d, i_qr - i_q)
        assert v_ref == pytest.approx(-(K_p * e + x0), rel=1e-12)
        v = v_ref if abs(v_ref) <= V_lim else v_ref * V_lim / abs(v_ref)
        duties = svm_duty_cycles(*inverse_clarke(*inverse_park(v.real, v.imag, th_out)), V_dc)
        np.testing.assert_allclose([d_a, d_b, d_c], duties, rtol=1e-12, atol=1e-12)
        if abs(v_ref) > V_lim:
            # anti-windup: the integrator is held so that the output stays on the limit
            assert ctrl.voltage_limited
            limited += 1
            assert abs(-(K_p * e + ctrl.integrator)) == pytest.approx(V_lim, rel=1e-12)
        else:
            assert ctrl.integrator == pytest.approx(x0 + K_i * h * e, rel=1e-12)
    assert 5 < limited < 45  # both branches
    ctrl.hold(3.0 + 4.0j, 1.0 - 1.0j)
    assert ctrl.active and -(K_p * (1.0 - 1.0j) + ctrl.integrator) == pytest.approx(3.0 + 4.0j)
    ctrl.reset()
    assert ctrl.integrator == 0j and not ctrl.active and not ctrl.voltage_limited
    with pytest.raises(ValueError, match="voltage_limit_V"):
        FocCurrentController(K_p, K_i, 0.0, V_dc)
    with pytest.raises(ValueError, match="integral_gain"):
        FocCurrentController(K_p, math.nan, V_lim, V_dc)


# ------------------------------------------------------------ damping limits
def test_loss_free_short_circuit_gives_eq_4_8(params: MachineParams) -> None:
    p = params.with_changes(conduction_resistance_ohm=0.0, switching_time_s=0.0)
    w = 10.0  # p Omega L << R
    for fid in ("fast", "detailed"):
        d = make_drive(p, fidelity=fid)
        d.set_law(DampingCommand(mode="short_circuit"))
        out = run(d, w, 0.1)
        assert piston_damping(out, w, p) == pytest.approx(23.5e3, rel=0.01)
    # pure shunt stage with R_ext -> 0 is the physical short circuit
    d = make_drive(p, power_stage="shunt", load_resistance_ohm=1e-9)
    out = run(d, 3.0, 0.05)
    assert piston_damping(out, 3.0, p) == pytest.approx(p.piston_short_circuit_damping_Nspm, rel=2e-3)


@pytest.mark.parametrize("R_ext", [0.055, 0.135, 0.465])
def test_shunt_stage_damping_eq_2_28(params: MachineParams, R_ext: float) -> None:
    w = 10.0
    expect = 1.5 * params.back_emf_constant_Vs_per_rad**2 / ((0.020 + R_ext) * params.transmission_ratio_m_per_rad**2)
    for fid in ("fast", "detailed"):
        d = make_drive(params, fidelity=fid, power_stage="shunt", load_resistance_ohm=R_ext)
        out = run(d, w, 0.02)
        assert piston_damping(out, w, params) == pytest.approx(expect, rel=1e-3)
        assert out.power_load == pytest.approx(out.power_electromagnetic - out.power_loss_copper, rel=1e-6)
        assert out.power_dc == 0.0


def test_ceq_gives_212_Nspm_per_mA_per_rpm(params: MachineParams) -> None:
    d = make_drive(params)
    d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=1.0))
    w = 400.0
    out = run(d, w, 0.1)
    assert piston_damping(out, w, params) == pytest.approx(212.3, rel=2e-3)
    # the reference follows the Hall speed estimate: edge periods quantised to 25 µs samples
    assert out.i_q_ref == pytest.approx(1e-3 * w * RPM, rel=3e-3)
    # linear law in N·s/m gives that damping at the piston
    d.set_law(DampingCommand(mode="linear", coefficient_Nspm=3000.0))
    out = run(d, 200.0, 0.1)  # 27 A, below the 40 A limit
    assert piston_damping(out, 200.0, params) == pytest.approx(3000.0, rel=2e-3)


def test_regenerative_region_reported(params: MachineParams) -> None:
    d = make_drive(params)
    d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=5.0))
    out = run(d, 400.0, 0.1)
    assert out.regenerative and out.power_dc > 0 and out.charging and out.dc_bus_current > 0
    d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=200.0))  # above c_sc ≈ 110 mA/rpm
    out = run(d, 15.0, 0.1)
    assert not out.regenerative and out.power_dc < 0 and not out.charging
    assert out.torque_Nm / 15.0 > params.short_circuit_damping_Nms_per_rad


# ------------------------------------------------------------------- the FOC
def test_detailed_foc_tracks_the_reference(params: MachineParams) -> None:
    d = make_drive(params, fidelity="detailed")
    d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=5.0))
    w = 400.0
    out = run(d, w, 0.06)
    assert out.i_q_ref == pytest.approx(5e-3 * w * RPM, rel=0.02)  # Hall speed after 50 Hz LPF
    assert out.i_q == pytest.approx(out.i_q_ref, rel=0.01)
    assert abs(out.i_d) < 0.3
    assert not out.voltage_limited and not out.current_limited
    # reference saturates at 40 A
    d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=100.0))
    out = run(d, w, 0.03)
    assert out.current_limited and out.i_q_ref == pytest.approx(40.0) and out.i_q == pytest.approx(40.0, rel=0.01)


@pytest.mark.parametrize("fidelity", ["fast", "detailed"])
def test_anti_windup_under_voltage_saturation(params: MachineParams, fidelity: str) -> None:
    p = params.with_changes(dc_bus_voltage_V=24.0)  # V_lim = 13.9 V < K_e Omega at 800 rad/s
    d = make_drive(p, fidelity=fidelity)
    d.set_law(DampingCommand(mode="open_circuit"))
    out = run(d, 800.0, 0.05)
    assert out.voltage_limited
    assert math.hypot(out.v_d, out.v_q) <= p.voltage_limit_V * (1 + 1e-9)
    assert math.hypot(out.v_d_ref, out.v_q_ref) > p.voltage_limit_V
    assert abs(out.i_q) > 1.0  # the reference (0) cannot be held
    # back in the linear range the loop recovers at once: no integrator wind-up
    out = run(d, 300.0, 0.004)
    assert not out.voltage_limited
    out = run(d, 300.0, 0.004)
    assert abs(complex(out.i_d_end, out.i_q_end)) < 0.5


def test_fast_and_detailed_agree_on_a_varying_speed(params: MachineParams) -> None:
    def profile(t: float) -> float:
        return 450.0 + 300.0 * math.sin(2 * math.pi * 4.0 * t) + 80.0 * math.sin(2 * math.pi * 11.0 * t)

    res = {}
    for fid in ("fast", "detailed"):
        d = make_drive(params, fidelity=fid)
        d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=4.0))
        T, I = [], []
        for k in range(200):
            o = d.step(profile((k + 0.5) * DT), DT)
            T.append(o.torque_Nm)
            I.append(math.hypot(o.i_d, o.i_q))
        res[fid] = (np.array(T[25:]), np.array(I[25:]))
    for j in range(2):
        f, dd = res["fast"][j], res["detailed"][j]
        rms_f, rms_d = np.sqrt(np.mean(f**2)), np.sqrt(np.mean(dd**2))
        assert abs(rms_f - rms_d) / rms_d < 0.03
        assert np.sqrt(np.mean((f - dd) ** 2)) / rms_d < 0.05


def test_step_size_convergence(params: MachineParams) -> None:
    def energy(dt: float, fid: str = "fast") -> float:
        d = make_drive(params, fidelity=fid)
        d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=3.0))
        n = round(0.2 / dt)
        for k in range(n):
            d.step(300.0 + 200.0 * math.sin(2 * math.pi * 5.0 * (k + 0.5) * dt), dt)
        return d.energy.electromagnetic

    e = [energy(dt) for dt in (0.004, 0.002, 0.001, 0.0005, 0.00025)]
    err = [abs(x - e[-1]) for x in e[:-1]]
    assert err[1] < 0.01 * e[-1] and err[2] < err[0]
    # the 40 kHz loop converges to the same energy
    assert energy(0.002, "detailed") == pytest.approx(e[-1], rel=0.02)


@pytest.mark.parametrize("fidelity", ["fast", "detailed"])
def test_energy_balance(params: MachineParams, fidelity: str) -> None:
    d = make_drive(params, fidelity=fidelity)
    d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=6.0))
    acc = {"em": 0.0, "dc": 0.0, "loss": 0.0, "mag": 0.0}
    for k in range(100):
        w = 350.0 + 250.0 * math.sin(2 * math.pi * 6.0 * k * DT)
        o = d.step(w, DT)
        acc["em"] += o.power_electromagnetic * DT
        acc["dc"] += o.power_dc * DT
        acc["loss"] += (o.power_loss_copper + o.power_loss_inverter_conduction + o.power_loss_inverter_switching) * DT
        acc["mag"] += o.power_magnetic * DT
    resid = acc["em"] - (acc["dc"] + acc["loss"] + acc["mag"])
    assert abs(resid) < 0.005 * acc["em"]
    assert abs(d.energy.balance_residual()) < 0.005 * d.energy.electromagnetic
    assert d.energy.electromagnetic == pytest.approx(acc["em"])
    assert d.magnetic_energy == pytest.approx(0.75 * params.inductance_H * abs(d.current) ** 2)
    # the control supply is fed from 12 V: reported, not charged to P_dc
    assert o.power_loss_control_supply == params.control_supply_W


# ------------------------------------------------------------- bridge off etc.
@pytest.mark.parametrize("fidelity", ["fast", "detailed"])
def test_bridge_off_body_diodes(params: MachineParams, fidelity: str) -> None:
    d = make_drive(params, fidelity=fidelity)
    d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=5.0))
    run(d, 419.0, 0.02)
    out = run(d, 419.0, 0.03, bridge_on=False)  # 0.5 m/s
    assert out.damping_mode == "bridge_off"
    assert abs(out.torque_Nm) < 1e-9 and not out.diode_conducting and out.power_dc <= 0.0
    w_on = diode_bridge_onset_speed(params)
    out = run(d, 1.2 * w_on, 0.03, bridge_on=False)
    assert out.diode_conducting and out.torque_Nm > 0.1 and out.power_dc > 0.0


@pytest.mark.parametrize("R_L", [0.055, 0.135, 0.465])
def test_road_test_diode_bridge(params: MachineParams, R_L: float) -> None:
    w = 500.0
    res = []
    for fid in ("fast", "detailed"):
        d = make_drive(params, fidelity=fid, power_stage="diode_bridge", load_resistance_ohm=R_L)
        out = run(d, w, 0.03)
        res.append(out.torque_Nm)
        assert out.damping_mode == "diode_bridge" and out.diode_conducting
        assert out.power_load > 0 and out.power_dc == 0.0
        assert out.power_electromagnetic == pytest.approx(
            out.power_load + out.power_loss_copper + out.power_loss_inverter_conduction + out.power_magnetic,
            rel=5e-3,
        )
    # less damping than a shunt of the same resistance (R_eq = 6/pi^2 R_L, but diode drops)
    assert res[0] == pytest.approx(res[1], rel=0.02)


def test_skyhook_needs_velocities(params: MachineParams) -> None:
    d = make_drive(params)
    d.set_law(DampingCommand(mode="skyhook", skyhook_gain_Nspm=2000.0))
    with pytest.raises(ValueError, match="aux"):
        d.step(100.0, DT)
    out = run(d, 100.0, 0.05, aux=LawInputs(0.3, 0.0))
    assert out.torque_Nm / params.transmission_ratio_m_per_rad == pytest.approx(600.0, rel=0.01)


def test_bad_inputs(params: MachineParams) -> None:
    with pytest.raises(ValueError, match="fidelity"):
        make_drive(params, fidelity="exact")
    with pytest.raises(ValueError, match="power_stage"):
        make_drive(params, power_stage="relay")
    with pytest.raises(ValueError, match="load_resistance_ohm"):
        make_drive(params, power_stage="shunt")
    d = make_drive(params)
    with pytest.raises(ValueError, match="omega_radps"):
        d.step(math.nan, DT)
    with pytest.raises(ValueError, match="dt_s"):
        d.step(100.0, 0.0)
    with pytest.raises(ValueError, match="law"):
        d.set_law("constant_ceq")  # type: ignore[arg-type]
    assert d.step(-5.0, DT).torque_Nm == 0.0  # negative speed -> 0 (rectified pump)


def test_output_fields_match_corner_state_msg(params: MachineParams) -> None:
    msg = Path(__file__).resolve().parents[2] / "regen_suspension_msgs" / "msg" / "CornerState.msg"
    names = set(re.findall(r"^\s*\w+(?:\[\])?\s+(\w+)", msg.read_text(), flags=re.M))
    out = make_drive(params).step(100.0, DT)
    shared = [
        "dc_bus_voltage", "dc_bus_current", "power_electromagnetic", "power_dc", "power_loss_copper",
        "power_loss_inverter_conduction", "power_loss_inverter_switching", "power_loss_control_supply",
        "power_load", "regenerative", "voltage_limited", "current_limited", "electrical_angle", "damping_mode",
        "torque_machine", "current_d", "current_q", "current_d_ref", "current_q_ref", "voltage_d", "voltage_q",
        "voltage_d_ref", "voltage_q_ref", "pump_speed_estimate",
    ]  # fmt: skip
    for name in shared:
        assert name in names, name
        assert hasattr(out, name), name
    for name in ("torque_Nm", "dtorque_domega", "i_d", "i_q", "speed_estimate", "v_d_ref"):
        assert hasattr(out, name)


def test_dtorque_domega_matches_the_steady_slope(params: MachineParams) -> None:
    d = make_drive(params)
    d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=5.0))
    out = run(d, 400.0, 0.2, dt=0.05)  # long steps: quasi-static
    assert out.dtorque_domega == pytest.approx(params.torque_constant_Nm_per_A * 5e-3 * RPM, rel=0.1)
    out = run(d, 400.0, 0.02, dt=0.002)  # 500 Hz steps: only part of the filter responds
    assert 0 < out.dtorque_domega < params.torque_constant_Nm_per_A * 5e-3 * RPM


# ------------------------------------------------------------------ Hall
def test_hall_estimator_constant_speed(params: MachineParams) -> None:
    hall = HallEstimator(params)
    w = 3000.0 / RPM
    h = 1.0 / params.switching_frequency_Hz
    theta = 0.3
    errs = []
    for k in range(int(0.15 / h)):
        hall.sample(theta)
        if k * h > 0.01:
            errs.append(abs((hall.angle - theta % (2 * math.pi) + math.pi) % (2 * math.pi) - math.pi))
        theta += params.pole_pairs * w * h
    assert max(errs) < math.radians(8.0)  # interpolation error (< 60° sector, corrected every edge)
    assert hall.speed == pytest.approx(w, rel=0.03)


def test_hall_timeout_and_minimum_speed(params: MachineParams) -> None:
    hall = HallEstimator(params)
    h = 1.0 / params.switching_frequency_Hz
    theta = 0.0
    # 30 rpm: below the 60 rpm minimum -> zero
    for _ in range(int(0.5 / h)):
        hall.sample(theta)
        theta += params.pole_pairs * (30.0 / RPM) * h
    assert hall.speed_raw == 0.0 and hall.speed < 1.0 / RPM
    # 600 rpm then stop: zero within the 200 ms timeout
    for _ in range(int(0.2 / h)):
        hall.sample(theta)
        theta += params.pole_pairs * (600.0 / RPM) * h
    assert hall.speed == pytest.approx(600.0 / RPM, rel=0.05)
    for _ in range(int(0.2 / h)):
        hall.sample(theta)
    assert hall.speed_raw == 0.0 and hall.speed * RPM < 1.0


def test_fast_speed_estimate_is_the_hall_estimator(params: MachineParams) -> None:
    # the fast mode runs the Hall estimator by events: same estimate as the detailed mode's
    # sample-by-sample estimator on the same angle, including edge lag, stops and decay
    out = {}
    for fid in ("fast", "detailed"):
        d = make_drive(params, fidelity=fid)
        est = []
        for k in range(300):
            w = max(0.0, 300.0 * math.sin(2 * math.pi * 2.0 * k * DT))  # stops every other half period
            est.append(d.step(w, DT).speed_estimate)
        out[fid] = np.array(est)
    np.testing.assert_allclose(out["fast"], out["detailed"], atol=0.2)
    d = make_drive(params)
    assert d.step(300.0, DT).speed_estimate < 300.0 * (1 - math.exp(-DT * 2 * math.pi * 50))  # edges lag
    out1 = run(d, 300.0, 0.1)
    assert out1.speed_estimate == pytest.approx(300.0, rel=3e-3)  # 25 µs quantisation of the edge period
    out1 = run(d, 3.0, 0.3)  # below 60 rpm
    assert out1.speed_estimate < 1e-6


def test_hall_advance_equals_sampling(params: MachineParams) -> None:
    rng = np.random.default_rng(3)
    a, b = HallEstimator(params), HallEstimator(params)
    speeds = np.clip(np.cumsum(rng.normal(0.0, 8.0, 1500)) + 60.0, 0.0, None)
    speeds[300:450] = 0.0  # stop: decay, minimum speed, timeout
    speeds[900:1000] = 4.0  # below 60 rpm
    theta, n, err = 0.0, 80, 0.0
    for w in speeds:
        dth = params.pole_pairs * w * DT / n
        mean = a.advance(theta, dth, n)
        acc = 0.0
        for m in range(n):
            b.sample(theta + m * dth)
            acc += b.speed
        theta += n * dth
        err = max(err, abs(a.speed - b.speed), abs(mean - acc / n))
        assert (a._k, a._count, a._edges_seen) == (b._k, b._count, b._edges_seen)
        assert a._period_speed == pytest.approx(b._period_speed, rel=1e-12)
        assert a.angle_cumulative == pytest.approx(b.angle_cumulative, abs=1e-9)
    assert err < 0.2  # rad/s: only the 1/elapsed decay is taken in chunks
