"""Damping laws (thesis §2.2.3, Algorithm 2): references, limits, regeneration, validation."""

from __future__ import annotations

import math

import pytest

from regen_suspension.control.laws import (
    DAMPING_MODES,
    DampingCommand,
    LawInputs,
    is_regenerative_damping,
    law_rotary_damping,
    reference_current,
)
from regen_suspension.physics.machine import MachineParams, load_machine_params

RPM = 60.0 / (2.0 * math.pi)


@pytest.fixture(scope="module")
def params() -> MachineParams:
    return load_machine_params("prototype")


def test_constant_ceq_algorithm_2(params: MachineParams) -> None:
    cmd = DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=2.0)
    i_d, i_q, lim, _, dq = reference_current(cmd, 300.0, params)
    assert i_d == 0.0
    assert i_q == pytest.approx(2.0e-3 * 300.0 * RPM)
    assert not lim
    assert dq == pytest.approx(2.0e-3 * RPM)
    # saturation at 40 A (Algorithm 2, step 3)
    _, i_q, lim, _, dq = reference_current(cmd, 5000.0, params)
    assert i_q == pytest.approx(40.0) and lim and dq == 0.0


def test_linear_law_piston_damping(params: MachineParams) -> None:
    c = 3000.0
    cmd = DampingCommand(mode="linear", coefficient_Nspm=c)
    tau = params.transmission_ratio_m_per_rad
    v = 0.2
    _, i_q, _, _, _ = reference_current(cmd, v / tau, params)
    F = params.torque_constant_Nm_per_A * i_q / tau
    assert F == pytest.approx(c * v, rel=1e-12)


def test_emulated_shunt_eq_2_28(params: MachineParams) -> None:
    cmd = DampingCommand(mode="shunt", resistance_ohm=0.135)
    _, i_q, _, _, _ = reference_current(cmd, 200.0, params)
    assert i_q == pytest.approx(params.back_emf_constant_Vs_per_rad * 200.0 / (0.020 + 0.135))


def test_open_and_short_circuit(params: MachineParams) -> None:
    assert reference_current(DampingCommand(mode="open_circuit"), 500.0, params)[:2] == (0.0, 0.0)
    i_d, i_q, lim, _, _ = reference_current(DampingCommand(mode="short_circuit"), 30.0, params)
    R_t = params.phase_resistance_ohm + params.conduction_resistance_ohm
    X = params.pole_pairs * 30.0 * params.inductance_H
    E = params.back_emf_constant_Vs_per_rad * 30.0
    assert complex(i_d, i_q) == pytest.approx(1j * E / complex(R_t, X))
    assert not lim
    i_d, i_q, lim, _, _ = reference_current(DampingCommand(mode="short_circuit"), 1000.0, params)
    assert math.hypot(i_d, i_q) == pytest.approx(40.0) and lim


def test_skyhook_and_groundhook_are_semi_active(params: MachineParams) -> None:
    sky = DampingCommand(mode="skyhook", skyhook_gain_Nspm=2000.0, coefficient_Nspm=100.0)
    tau, K_t = params.transmission_ratio_m_per_rad, params.torque_constant_Nm_per_A
    # body moving up while extending: feasible, F = c_sky |z_s'|
    _, i_q, _, _, _ = reference_current(sky, 100.0, params, LawInputs(0.3, -0.1))
    assert i_q * K_t / tau == pytest.approx(2000.0 * 0.3)
    # body up while compressing: infeasible -> passive floor c_min |v|
    _, i_q, _, _, _ = reference_current(sky, 100.0, params, LawInputs(0.1, 0.3))
    assert i_q * K_t / tau == pytest.approx(100.0 * 0.2)
    gnd = DampingCommand(mode="groundhook", groundhook_gain_Nspm=1500.0)
    _, i_q, _, _, _ = reference_current(gnd, 100.0, params, LawInputs(0.0, -0.2))
    assert i_q * K_t / tau == pytest.approx(1500.0 * 0.2)
    _, i_q, _, _, _ = reference_current(gnd, 100.0, params, LawInputs(0.5, 0.2))
    assert i_q == 0.0
    with pytest.raises(ValueError, match="needs body and hub velocities"):
        reference_current(sky, 100.0, params, None)
    assert sky.needs_velocities and not DampingCommand().needs_velocities


def test_regenerative_region_fig_2_9(params: MachineParams) -> None:
    c_sc = params.short_circuit_damping_Nms_per_rad
    ceq_sc = c_sc / (params.torque_constant_Nm_per_A * 1e-3 * RPM)  # ≈ 110 mA/rpm
    assert 100.0 < ceq_sc < 120.0
    below = law_rotary_damping(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=0.9 * ceq_sc), params)
    above = law_rotary_damping(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=1.1 * ceq_sc), params)
    assert below is not None and above is not None
    assert is_regenerative_damping(below, params)
    assert not is_regenerative_damping(above, params)
    assert law_rotary_damping(DampingCommand(mode="skyhook"), params) is None
    for mode in ("shunt", "short_circuit", "open_circuit", "linear"):
        cmd = DampingCommand(mode=mode, resistance_ohm=0.1 if mode == "shunt" else 0.0, coefficient_Nspm=1000.0)
        c = law_rotary_damping(cmd, params)
        assert c is not None and is_regenerative_damping(c, params)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mode": "turbo"}, r"mode: unknown damping law 'turbo'"),
        ({"mode": "constant_ceq", "ceq_mA_per_rpm": -1.0}, r"ceq_mA_per_rpm: must be in \[0, 500\]"),
        ({"mode": "constant_ceq", "ceq_mA_per_rpm": 501.0}, r"ceq_mA_per_rpm: must be in"),
        ({"mode": "constant_ceq", "ceq_mA_per_rpm": float("nan")}, r"ceq_mA_per_rpm: must be finite"),
        ({"mode": "linear", "coefficient_Nspm": -5.0}, r"coefficient_Nspm: must be in"),
        ({"mode": "shunt", "resistance_ohm": 0.0}, r"resistance_ohm: must be in \(0"),
        ({"mode": "shunt", "resistance_ohm": -0.1}, r"resistance_ohm"),
        ({"mode": "skyhook", "skyhook_gain_Nspm": float("inf")}, r"skyhook_gain_Nspm: must be finite"),
        ({"mode": "groundhook", "groundhook_gain_Nspm": "x"}, r"groundhook_gain_Nspm: must be a number"),
    ],
)
def test_bad_commands_name_the_parameter(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        DampingCommand(**kwargs)


def test_every_mode_constructs() -> None:
    for mode in DAMPING_MODES:
        DampingCommand(mode=mode, resistance_ohm=0.1 if mode == "shunt" else 0.0)
    with pytest.raises(ValueError, match="body_velocity_mps"):
        LawInputs(float("nan"), 0.0)
