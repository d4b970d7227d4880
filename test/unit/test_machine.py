"""Machine model, power stages and the Table 6.2 loss fit (thesis §2.2, §4, §6.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from regen_suspension.errors import ConfigError
from regen_suspension.physics import machine as m
from regen_suspension.physics.machine import MachineParams, load_machine_params


@pytest.fixture(scope="module")
def params() -> MachineParams:
    return load_machine_params("prototype")


def test_both_calibrations_load(params: MachineParams) -> None:
    for cal in m.CALIBRATIONS:
        p = load_machine_params(cal)
        assert p.back_emf_constant_Vs_per_rad == pytest.approx(0.02112)
        assert p.pole_pairs == 5
        assert p.voltage_limit_V == pytest.approx(48.0 / math.sqrt(3.0))
    assert params.torque_constant_Nm_per_A == pytest.approx(0.03168)


def test_unknown_calibration_names_key_and_file() -> None:
    with pytest.raises(ConfigError, match=r"machine\.yaml: calibrations: unknown calibration 'nope'"):
        load_machine_params("nope")


def test_short_circuit_damping_eq_4_8(params: MachineParams) -> None:
    assert params.short_circuit_damping_Nms_per_rad == pytest.approx(0.03345, rel=1e-3)
    assert params.piston_short_circuit_damping_Nspm == pytest.approx(23.5e3, rel=5e-3)


def test_ceq_conversion_ideal(params: MachineParams) -> None:
    assert m.ceq_to_piston_damping(1.0, params) == pytest.approx(212.3, rel=1e-3)
    assert m.piston_to_ceq(2123.0, params) == pytest.approx(10.0, rel=1e-3)


def test_shunt_damping_eq_2_28(params: MachineParams) -> None:
    for R_ext in (0.0, 0.055, 0.135, 0.465):
        c = m.shunt_piston_damping(R_ext, params)
        tau = 1.5 / (12000.0 * 2.0 * math.pi / 60.0)  # Eq. 3.3: 1.5 m/s at 12 krpm
        assert c == pytest.approx(1.5 * 0.02112**2 / ((0.020 + R_ext) * tau**2), rel=1e-6)
        # steady state of Eq. 2.2-2.3 at low speed (omega L << R) gives the same torque
        w = 1.0
        _, i_q = m.shunt_steady_state(w, R_ext, params)
        F = m.electromagnetic_torque(i_q, params) / params.transmission_ratio_m_per_rad
        assert F / (w * params.transmission_ratio_m_per_rad) == pytest.approx(c, rel=1e-3)
    with pytest.raises(ValueError, match="resistance_ohm"):
        m.shunt_piston_damping(-1.0, params)


@pytest.mark.parametrize(
    ("field", "value", "reason"),
    [
        ("phase_resistance_ohm", -0.02, "must be > 0"),
        ("inductance_H", float("nan"), "must be finite"),
        ("conduction_resistance_ohm", -1e-3, "must be >= 0"),
        ("pole_pairs", 0, "integer >= 1"),
        ("dc_bus_voltage_V", 0.0, "must be > 0"),
        ("overcurrent_A", 10.0, "current_limit_A"),
    ],
)
def test_bad_parameters_name_the_field(params: MachineParams, field: str, value: float, reason: str) -> None:
    with pytest.raises(ValueError, match=rf"{field}.*{reason}|{reason}.*{field}|{field}: .*{reason}"):
        params.with_changes(**{field: value})


def test_dq_model_power_balance_eq_5_20(params: MachineParams) -> None:
    rng = np.random.default_rng(0)
    i_d, i_q, v_d, v_q = rng.normal(size=(4, 50)) * 10
    w = rng.uniform(0, 1000, 50)
    did, diq = m.machine_derivatives(i_d, i_q, v_d, v_q, w, params)
    p_em = m.electromagnetic_torque(i_q, params) * w
    p_term = 1.5 * (v_d * i_d + v_q * i_q)
    p_cu = 1.5 * params.phase_resistance_ohm * (i_d**2 + i_q**2)
    p_mag = 1.5 * params.inductance_H * (i_d * did + i_q * diq)
    np.testing.assert_allclose(p_em, p_term + p_cu + p_mag, rtol=1e-9, atol=1e-9)


def test_diode_bridge_does_not_conduct_on_the_road(params: MachineParams) -> None:
    onset = m.diode_bridge_onset_speed(params)
    assert onset * m.RPM_PER_RADPS > 12000.0  # above the 12 krpm design maximum (1.5 m/s)
    R_eq, V_0 = m.diode_bridge_equivalent(params, load_resistance_ohm=0.135)
    assert R_eq == pytest.approx(6 / math.pi**2 * 0.135)
    assert V_0 == pytest.approx(4 / math.pi * params.diode_forward_voltage_V)
    with pytest.raises(ValueError, match="exactly one"):
        m.diode_bridge_equivalent(params)


def test_phase_resistance_rises_with_temperature(params: MachineParams) -> None:
    R = params.phase_resistance_ohm
    assert params.phase_resistance_at(params.resistance_reference_temperature_C) == pytest.approx(R)
    assert params.phase_resistance_at(120.0) == pytest.approx(R * (1 + 0.00393 * 100.0))
    with pytest.raises(ValueError, match="temperature_C"):
        params.phase_resistance_at(float("nan"))
    with pytest.raises(ValueError, match="resistance_temperature_coefficient_per_K"):
        params.with_changes(resistance_temperature_coefficient_per_K=-1e-3)
