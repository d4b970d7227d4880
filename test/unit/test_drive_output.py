"""DriveOutput and the per-period diode tuple are built positionally: every field pinned by identity."""

from __future__ import annotations

import cmath
import math
from dataclasses import fields

import pytest

from regen_suspension.physics.machine import MachineParams, load_machine_params
from regen_suspension.plant.drive import DetailedDrive, Drive, DriveOutput, FastDrive, _psi, make_drive

__all__: list[str] = []


@pytest.fixture(scope="module")
def params() -> MachineParams:
    return load_machine_params("prototype")


@pytest.mark.parametrize("fidelity", ["fast", "detailed"])
@pytest.mark.parametrize("flags", [(True, False, True), (False, True, False)])
def test_finish_puts_every_value_under_its_own_name(
    params: MachineParams, fidelity: str, flags: tuple[bool, bool, bool]
) -> None:
    d = make_drive(params, fidelity)
    vl, cl, diode = flags
    w, h = 100.0, 0.002
    i0, i1, i_avg = 1 + 2j, 3 + 4j, 5 + 6j
    u_avg, u_ref, ir, di_avg = 7 + 8j, 9 + 10j, 11 + 12j, 13 + 14j
    mean_i2, p_cond, p_sw, p_ctrl, p_load, speed_est, i_peak = 70.0, 15.0, 16.0, 17.0, 18.0, 19.0, 20.0
    sign = 1.0 if vl else -1.0  # both signs of the balance: charging / regenerative both ways
    p_term = sign * 1000.0
    out = d._finish(
        w, h, i0, i1, i_avg, mean_i2, u_avg, u_ref, ir, di_avg, p_cond, p_sw, p_ctrl, p_load,
        vl, cl, diode, "label", speed_est, i_peak, p_term,
    )  # fmt: skip
    K_e, L, V_dc = params.back_emf_constant_Vs_per_rad, params.inductance_H, params.dc_bus_voltage_V
    T = 1.5 * K_e * 6.0
    p_dc = p_term - p_cond - p_sw - (p_ctrl if params.control_supply_from_dc_bus else 0.0)
    theta = params.pole_pairs * w * h
    expect = {
        "torque_Nm": T,
        "dtorque_domega": 1.5 * K_e * 14.0,
        "i_d": 5.0,
        "i_q": 6.0,
        "i_d_ref": 11.0,
        "i_q_ref": 12.0,
        "v_d": 7.0,
        "v_q": 8.0,
        "v_d_ref": 9.0,
        "v_q_ref": 10.0,
        "electrical_angle": theta,
        "electrical_angle_estimate": d.hall.angle if fidelity == "detailed" else theta,
        "speed_estimate": speed_est,
        "dc_bus_voltage": V_dc,
        "dc_bus_current": p_dc / V_dc,
        "charging": p_dc > 0.0,
        "power_electromagnetic": T * w,
        "power_terminal": p_term,
        "power_dc": p_dc,
        "power_loss_copper": 1.5 * params.phase_resistance_ohm * mean_i2,
        "power_loss_inverter_conduction": p_cond,
        "power_loss_inverter_switching": p_sw,
        "power_loss_control_supply": p_ctrl,
        "power_load": p_load,
        "power_magnetic": 0.75 * L * (25.0 - 5.0) / h,
        "magnetic_energy": 0.75 * L * 25.0,
        "current_amplitude_peak": i_peak,
        "i_d_end": 3.0,
        "i_q_end": 4.0,
        "regenerative": p_term >= 0.0,
        "voltage_limited": vl,
        "current_limited": cl,
        "diode_conducting": diode,
        "damping_mode": "label",
    }
    assert [f.name for f in fields(DriveOutput)] == list(expect)  # all 34, in order
    assert len(expect) == 34
    # distinct values (the fast drive reports the true angle as its estimate): a swap cannot go unnoticed
    floats = [v for k, v in expect.items() if type(v) is float and k != "electrical_angle_estimate"]
    assert len(set(floats)) == len(floats)
    for name, value in expect.items():
        got = getattr(out, name)
        assert type(got) is type(value), name
        if type(value) is float:
            assert got == pytest.approx(value, rel=1e-15, abs=0.0), name
        else:
            assert got == value, name
    if fidelity == "detailed":
        assert out.electrical_angle_estimate != out.electrical_angle


def test_diode_period_tuple_fields(params: MachineParams) -> None:
    # V_0 = 0 (a resistor R_eq): the period is the linear response, against the named _linear1
    d = make_drive(params, "detailed")
    R_eq, w_e, h, i0, E = 0.135, 2000.0, 2.5e-5, 3.0 - 1.0j, 4.0
    L = params.inductance_H
    Z = complex(params.phase_resistance_ohm + R_eq, w_e * L)
    lam = -Z / L
    eps = cmath.exp(lam * h)
    phi = _psi(lam * h, eps)
    r = 2.0 * lam.real * h
    psi2 = _psi(r, math.exp(r)).real
    i_end, i_avg, mean_i2, mean_abs, v_avg, p_t = d._diode_period(i0, E, R_eq, 0.0, Z, lam, eps, phi, psi2, h)
    ref = d._linear1(i0, 1j * E / Z, lam, h)
    assert i_end == pytest.approx(ref.i_end, rel=1e-12)
    assert i_avg == pytest.approx(ref.i_avg, rel=1e-12)
    assert mean_i2 == pytest.approx(ref.mean_i2, rel=1e-12)
    assert mean_abs == pytest.approx(0.5 * (abs(i0) + abs(i_end)), rel=1e-12)
    assert v_avg == pytest.approx(R_eq * i_avg, rel=1e-12)
    assert p_t == pytest.approx(1.5 * R_eq * mean_i2, rel=1e-12)


def test_classes_report_their_angle(params: MachineParams) -> None:
    assert FastDrive.fidelity == "fast" and DetailedDrive.fidelity == "detailed"
    for cls in (FastDrive, DetailedDrive):
        assert issubclass(cls, Drive)
        out = cls(params).step(300.0, 0.002)
        assert isinstance(out, DriveOutput)
