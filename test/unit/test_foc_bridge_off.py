"""Drive: the bridge switched off with current flowing (FORCE_IDLE from EXECUTING) — body-diode turn-off.

The phase current freewheels through the body diodes into the DC bus and reaches zero within
tens of µs (L = 30 µH against ≈ 31 V of averaged diode-bridge voltage); below the diode-bridge
onset speed it then stays zero. The averaged solution must stop at that zero crossing: it used to
integrate past it (≈ −300 A step mean at 3000 rpm), which tripped OVERCURRENT in READY.
"""

from __future__ import annotations

import math

import pytest

from regen_suspension.control.laws import DampingCommand
from regen_suspension.control.state_machine import ControlState, CornerStateMachine
from regen_suspension.physics.machine import MachineParams, diode_bridge_onset_speed, load_machine_params
from regen_suspension.plant.corner import Corner, CornerOutput
from regen_suspension.plant.drive import DriveEnergy, DriveOutput, make_drive

RPM = 60.0 / (2.0 * math.pi)
I_Q_ON = 36.0  # [A] the current when the bridge turns off


@pytest.fixture(scope="module")
def params() -> MachineParams:
    return load_machine_params("prototype")


def _feed(sm: CornerStateMachine, out: DriveOutput, dt: float) -> None:
    """As the corner does: the step's peak |i_dq| and the bus voltage (temperatures far from the limits)."""
    res = sm.update(dt, out.current_amplitude_peak, 25.0, 25.0, out.dc_bus_voltage, True)
    assert res is None, res.message if res is not None else ""


def _snapshot(e: DriveEnergy) -> dict[str, float]:
    return {
        "em": e.electromagnetic,
        "out": e.dc + e.load + e.copper + e.inverter_conduction + e.inverter_switching + e.control_supply_from_bus,
        "dc": e.dc,
        "mag": e.magnetic_change,
    }


@pytest.mark.parametrize("rpm", [3000.0, 8000.0])
@pytest.mark.parametrize(
    ("fidelity", "dt"), [("fast", 0.002), ("fast", 25e-6), ("detailed", 0.002), ("detailed", 25e-6)]
)
def test_turn_off_current_decays_to_zero_and_stays(params: MachineParams, fidelity: str, dt: float, rpm: float) -> None:
    w = rpm / RPM
    assert w < 0.6 * diode_bridge_onset_speed(params)
    d = make_drive(params, fidelity=fidelity)
    d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=I_Q_ON / rpm * 1e3))
    sm = CornerStateMachine.from_params(params)
    assert sm.enable().accepted
    for _ in range(round(0.06 / dt)):
        out = d.step(w, dt, bridge_on=sm.bridge_on)
        _feed(sm, out, dt)
    amp = abs(d.current)
    assert amp == pytest.approx(I_Q_ON, rel=0.05)
    e0 = _snapshot(d.energy)
    e_l0 = d.magnetic_energy
    assert sm.force_idle().accepted and not sm.bridge_on
    t = 0.0
    for _ in range(round(0.02 / dt)):
        out = d.step(w, dt, bridge_on=sm.bridge_on)
        t += dt
        _feed(sm, out, dt)
        assert sm.state is ControlState.READY
        assert out.damping_mode == "bridge_off"
        # |i| (step mean, end and in-step peak) never above the amplitude at turn-off
        assert math.hypot(out.i_d, out.i_q) <= amp * (1.0 + 1e-9)
        assert out.current_amplitude_peak <= amp * (1.0 + 1e-9)
        assert abs(d.current) <= amp * (1.0 + 1e-9)
        assert out.i_q >= -1e-9  # freewheeling keeps the sign: the current decays, it does not reverse
        if t >= 5e-4 - 1e-12:
            # at zero within 0.5 ms (tens of µs), blocked below the onset
            assert d.current == 0j
        if t - dt >= 5e-4 - 1e-12:
            # and exactly zero from then on
            assert out.i_d == 0.0 and out.i_q == 0.0 and out.torque_Nm == 0.0
            assert out.power_dc == 0.0 and not out.diode_conducting
    # energy: E_L(0) + ∫ E·i → bus + copper + diode conduction, balance closes
    e1 = _snapshot(d.energy)
    d_em = e1["em"] - e0["em"]
    d_out = e1["out"] - e0["out"]
    d_mag = e1["mag"] - e0["mag"]
    assert d_mag == pytest.approx(-e_l0, rel=1e-12)
    assert abs(d_em - d_out - d_mag) <= 0.005 * (e_l0 + abs(d_em))
    assert 0.0 < e1["dc"] - e0["dc"] < e_l0 + d_em
    assert abs(d.energy.balance_residual()) <= 0.005 * d.energy.electromagnetic


@pytest.mark.parametrize("rpm", [3000.0, 8000.0])
def test_turn_off_fast_and_detailed_agree(params: MachineParams, rpm: float) -> None:
    w = rpm / RPM
    res = {}
    for fidelity in ("fast", "detailed"):
        d = make_drive(params, fidelity=fidelity)
        d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=I_Q_ON / rpm * 1e3))
        for _ in range(30):
            d.step(w, 0.002)
        e0 = _snapshot(d.energy)
        e_l0 = d.magnetic_energy
        out = d.step(w, 0.002, bridge_on=False)
        res[fidelity] = (out.i_q, d.energy.dc - e0["dc"], e_l0)
        assert d.current == 0j
    # step-mean current and bus energy of the turn-off step (a few % apart: the detailed loop's
    # current differs slightly at turn-off, Hall angle and ripple)
    assert res["fast"][0] == pytest.approx(res["detailed"][0], rel=0.05)
    assert res["fast"][1] == pytest.approx(res["detailed"][1], rel=0.05)
    assert res["fast"][0] > 0.0 and res["fast"][1] > 0.0


def test_above_the_onset_the_body_diodes_keep_conducting(params: MachineParams) -> None:
    w = 1.2 * diode_bridge_onset_speed(params)
    for fidelity in ("fast", "detailed"):
        d = make_drive(params, fidelity=fidelity)
        d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=2.0))
        for _ in range(20):
            d.step(w, 0.002)
        for _ in range(20):
            out = d.step(w, 0.002, bridge_on=False)
        assert out.diode_conducting and abs(d.current) > 1.0 and out.power_dc > 0.0


@pytest.mark.parametrize("fidelity", ["fast", "detailed"])
def test_corner_force_idle_stays_ready(fidelity: str) -> None:
    c = Corner.from_config("prototype", fidelity)
    ok, st, _ = c.command("enable")
    assert ok and int(st) == 2
    c.set_damping("constant_ceq", ceq_mA_per_rpm=10.0)
    dt = 0.002
    amp_v, f = 0.4, 1.5  # [m/s], [Hz]
    w = 2.0 * math.pi * f
    i_max = 0.0
    k = 0

    def step() -> tuple[float, CornerOutput]:
        nonlocal k
        t = (k + 0.5) * dt
        k += 1
        out = c.step(amp_v / w * math.sin(w * t), amp_v * math.cos(w * t), dt)
        return math.hypot(out.current_d, out.current_q), out

    for _ in range(round(1.0 / dt)):
        a, out = step()
        i_max = max(i_max, a)
        assert out.control_state == 2
    assert i_max > 25.0
    # idle at a high current
    while True:
        a, out = step()
        if a > 0.8 * i_max:
            break
    ok, st, msg = c.command("idle")
    assert ok and int(st) == 1, msg
    for _ in range(round(3.0 / dt)):
        _, out = step()
        assert out.control_state == 1 and out.fault_flags == 0, (out.control_state, out.fault_flags)
    assert int(c.state) == 1
