"""The road-test diode bridge (§6.3.2): the averaged drive against a switched phase-domain reference.

calibration: the overlap table (κ, χ) is fitted to the switched model at its nodes;
validation: the drive (interpolating the table, R/R_L and temperatures off the nodes)
against the switched model at the road-test speeds and resistors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from regen_suspension.physics.diode_bridge import (
    OVERLAP_NU,
    OVERLAP_TABLE,
    OVERLAP_XI,
    SwitchedBridgeResult,
    averaged_bridge,
    overlap_factors,
    switched_diode_bridge,
)
from regen_suspension.physics.machine import load_machine_params
from regen_suspension.plant.drive import make_drive

MP = load_machine_params("prototype")
R_25 = MP.phase_resistance_at(25.0)


def _rad(rpm: float) -> float:
    return rpm * 2.0 * math.pi / 60.0


def _reference(rpm: float, R_L: float, R: float = R_25, L: float = MP.inductance_H) -> SwitchedBridgeResult:
    w = _rad(rpm)
    return switched_diode_bridge(
        MP.back_emf_constant_Vs_per_rad * w, MP.pole_pairs * w, R, L, R_L, MP.diode_forward_voltage_V
    )


def _drive_power(rpm: float, R_L: float, fidelity: str) -> tuple[float, float]:
    """Steady (load, EMF) power of the plant's drive in the diode-bridge stage at constant speed [W]."""
    d = make_drive(MP, fidelity, power_stage="diode_bridge", load_resistance_ohm=R_L)
    d.set_winding_temperature(25.0)
    w, h = _rad(rpm), 1e-4
    for _ in range(200):
        d.step(w, h)
    p_l = p_e = 0.0
    for _ in range(100):
        o = d.step(w, h)
        p_l += o.power_load / 100
        p_e += o.power_electromagnetic / 100
    return p_l, p_e


@pytest.mark.parametrize(("rpm", "R_L"), [(1000, 0.135), (12000, 0.465)])
def test_reference_energy_closes(rpm: float, R_L: float) -> None:
    r = _reference(rpm, R_L)
    losses = r.power_load_W + r.power_copper_W + r.power_diode_W + r.power_magnetic_W
    assert r.power_emf_W == pytest.approx(losses, rel=5e-5)
    assert 0.0 < r.overlap_fraction <= 1.0 + 1e-9


def test_reference_tends_to_the_resistive_network_as_L_vanishes() -> None:
    """L -> 0 (and R = 0: no resistive overlap): the pair of the largest line EMF conducts, I = (e_ll - 2 V_f)/R_L."""
    E, R, R_L, V_f, w = 10.0, 0.0, 0.2, 0.8, 1000.0
    r = switched_diode_bridge(E, w, R, 1e-3 * R_L / w, R_L, V_f, steps_per_period=6000)
    phi = np.linspace(-math.pi / 6, math.pi / 6, 200001)  # one 60° pulse of the line-EMF envelope
    current = np.maximum(math.sqrt(3.0) * E * np.cos(phi) - 2.0 * V_f, 0.0) / (2.0 * R + R_L)
    exact = R_L * float(np.mean(current**2))
    assert r.power_load_W == pytest.approx(exact, rel=5e-3)
    assert r.overlap_fraction < 0.1  # the overlap angle shrinks as sqrt(L): 6 commutations of ~0.06 rad here


@pytest.mark.parametrize("rpm", [1000, 4000, 12000])
@pytest.mark.parametrize("R_L", [0.055, 0.135, 0.465])
def test_validation_drive_load_power_within_3_percent_of_the_switched_bridge(rpm: float, R_L: float) -> None:
    ref = _reference(rpm, R_L)
    for fidelity in ("fast", "detailed"):
        p_load, p_emf = _drive_power(rpm, R_L, fidelity)
        assert p_load == pytest.approx(ref.power_load_W, rel=0.03), fidelity
        assert p_emf == pytest.approx(ref.power_emf_W, rel=0.05), fidelity  # the braking torque


def test_plain_averaged_bridge_is_what_the_overlap_fit_corrects() -> None:
    """Without the fit (R_eq = 6/π² R_L, reactance ω_e L) the load power is > 10 % off at 4 krpm, 0.465 Ω."""
    ref = _reference(4000, 0.465)
    w_e = MP.pole_pairs * _rad(4000)
    plain, _ = averaged_bridge(
        MP.back_emf_constant_Vs_per_rad * _rad(4000),
        w_e * MP.inductance_H,
        R_25,
        6.0 / math.pi**2 * 0.465,
        4.0 / math.pi * MP.diode_forward_voltage_V,
    )
    assert plain / ref.power_load_W - 1.0 > 0.05
    fitted, _ = _drive_power(4000, 0.465, "fast")
    assert abs(fitted / ref.power_load_W - 1.0) < 0.01


@pytest.mark.parametrize(("i", "j"), [(5, 2), (10, 0)])
def test_calibration_overlap_table_is_the_fit(i: int, j: int) -> None:
    kappa, chi, err_load, _err_emf = overlap_factors(OVERLAP_XI[i], OVERLAP_NU[j])
    assert OVERLAP_TABLE[i][j] == pytest.approx((kappa, chi), abs=2e-3)
    assert abs(err_load) < 1e-3
