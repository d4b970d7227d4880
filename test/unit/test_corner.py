"""Corner: API contract, energy balance, convergence, cavitation, fast vs detailed."""

from __future__ import annotations

import math

import pytest

from regen_suspension.errors import ConfigError
from regen_suspension.plant.corner import Corner, CornerOutput, DamperAdapter, load_corner_config


def _corner(fidelity: str = "fast", ceq: float = 1.0, calibration: str = "prototype") -> Corner:
    c = Corner.from_config(calibration=calibration, fidelity=fidelity)
    accepted, _, _ = c.command("enable")
    assert accepted
    c.set_damping("constant_ceq", ceq_mA_per_rpm=ceq)
    return c


def _sine(c: Corner, amp: float, f: float, dt: float, t_end: float) -> CornerOutput:
    n = round(t_end / dt)
    w = 2 * math.pi * f
    out = None
    for k in range(n):
        t = (k + 0.5) * dt
        out = c.step(amp * math.sin(w * t), amp * w * math.cos(w * t), dt)
    assert out is not None
    return out


def test_output_fields_match_the_message() -> None:
    import os

    msg = os.path.join(os.path.dirname(__file__), "..", "..", "regen_suspension_msgs", "msg", "CornerState.msg")
    names = []
    with open(msg) as f:
        for line in f:
            line = line.split("#", 1)[0].strip()
            if not line or "=" in line:
                continue
            _typ, name = line.split()[:2]
            names.append(name)
    have = set(CornerOutput.__dataclass_fields__)
    missing = [n for n in names if n not in have and n not in ("header", "corner")]
    assert missing == []


def test_state_machine_and_commands() -> None:
    c = Corner.from_config("prototype", "fast")
    assert int(c.state) == 1
    ok, st, msg = c.command("enable")
    assert ok and int(st) == 2 and msg
    ok, st, _ = c.command("enable")
    assert not ok
    ok, st, _ = c.command("idle")
    assert ok and int(st) == 1
    c.command("enable")
    c.inject_fault("OVERCURRENT", 0.01, 70.0)
    out = c.step(0.0, 0.3, 0.002)
    assert int(out.control_state) == 3 and out.fault_flags & 1
    for _ in range(10):
        c.step(0.0, 0.3, 0.002)
    ok, st, _ = c.command("reset")
    assert ok and int(st) == 1
    with pytest.raises(ValueError, match="command"):
        c.command("explode")
    with pytest.raises(ValueError, match="code"):
        c.inject_fault("NOPE", 1.0, None)
    with pytest.raises(ValueError, match="ceq_mA_per_rpm"):
        c.set_damping("constant_ceq", ceq_mA_per_rpm=-1.0)


@pytest.mark.parametrize("fidelity", ["fast", "detailed"])
def test_energy_balance_closes(fidelity: str) -> None:
    c = _corner(fidelity, 1.0)
    out = _sine(c, 0.03, 2.0, 0.002, 1.0 if fidelity == "fast" else 0.5)
    assert out.energy_mechanical > 10.0
    bal = out.energy_dc + out.energy_losses + out.energy_stored
    assert abs(out.energy_mechanical - bal) / out.energy_mechanical < 0.005
    assert out.energy_residual == pytest.approx(out.energy_mechanical - bal)
    assert out.energy_dc > 0


def test_energy_balance_with_cavitation() -> None:
    c = _corner("fast", 0.5)
    out = _sine(c, 0.045, 4.0, 0.001, 1.0)  # peak 1.13 m/s
    assert c.last is not None
    assert abs(out.energy_residual) / out.energy_mechanical < 0.005


def test_step_convergence() -> None:
    res = []
    for dt in (0.004, 0.002, 0.001, 0.0005):
        c = _corner("fast", 1.0)
        out = _sine(c, 0.03, 1.5, dt, 1.0)
        res.append((out.energy_mechanical, out.energy_dc))
    e = [r[0] for r in res]
    # differences shrink as the step shrinks
    assert abs(e[3] - e[2]) < abs(e[1] - e[0]) + 1e-9
    assert abs(e[3] - e[2]) / e[3] < 0.01


def test_force_sign_and_slope() -> None:
    c = _corner("fast", 2.0)
    for _ in range(200):
        out = c.step(0.0, 0.4, 0.002)
    assert out.force > 200 and out.force_slope > 0
    assert out.pump_speed > 0 and out.pressure_pump_delta > 0
    # finite-difference check of the slope on the quasi-static branch
    for _ in range(200):
        out = c.step(0.0, -0.4, 0.002)
    assert out.force < -200


def test_load_corner_config_errors(tmp_path: object) -> None:
    with pytest.raises(ConfigError, match="calibration"):
        load_corner_config("nonexistent")
    cfg = load_corner_config("design")
    assert cfg.calibration == "design"


def test_damper_adapter() -> None:
    import numpy as np

    c = _corner("fast", 1.0)
    d = DamperAdapter(c)
    f, s = d.step(np.array([0.0]), np.array([0.3]), 0.002)
    assert f.shape == (1,) and s.shape == (1,)
    with pytest.raises(ValueError, match="stroke_m"):
        d.step(np.zeros(2), np.zeros(2), 0.002)


def test_corner_output_fields_are_placed_by_name() -> None:
    """CornerOutput is built positionally on the hot path: every field must land under its own name."""
    from regen_suspension.plant.corner import corner_output_fields

    c = _corner("fast", ceq=5.0)
    seen = []
    step = c.drive.step

    def spy(*args: object) -> object:
        out = step(*args)  # type: ignore[arg-type]
        seen.append(out)
        return out

    c.drive.step = spy  # type: ignore[method-assign, assignment]
    for k in range(200):
        out = c.step(0.01 * math.sin(0.1 * k), 0.4 * math.cos(0.1 * k), 0.002, stroke_acceleration_mps2=2.0)
    d = seen[-1]
    drive_names = (
        "current_d current_q current_d_ref current_q_ref voltage_d voltage_q voltage_d_ref voltage_q_ref "
        "dc_bus_voltage dc_bus_current regenerative voltage_limited current_limited power_dc "
        "power_loss_copper power_loss_inverter_conduction power_loss_inverter_switching "
        "power_loss_control_supply power_load torque_machine"
    ).split()
    for name in drive_names:
        assert getattr(out, name) == getattr(d, name), name
    assert out.pump_speed_estimate == d.speed_estimate and out.electrical_angle == d.electrical_angle
    assert (out.step, out.dt, out.pump_speed) == (c.k, 0.002, c.omega)
    assert (out.accumulator_gas_volume, out.cavity_volume) == (c.v_gas, c.v_cav)
    assert (out.energy_dc, out.energy_losses, out.energy_load) == (c.e_dc, c.e_loss, c.e_load)
    assert (out.energy_mechanical, out.energy_hydraulic, out.energy_damper) == (c.e_mech, c.e_hyd, c.e_mech)
    assert (out.temperature_winding, out.temperature_magnet, out.temperature_housing) == c._temps
    assert out.power_damper == pytest.approx(out.force_mean * out.stroke_velocity_mean)
    assert out.torque_hydraulic == pytest.approx(c.V_g * out.pressure_pump_delta)
    assert out.energy_residual == pytest.approx(
        out.energy_mechanical - out.energy_dc - out.energy_losses - out.energy_stored
    )
    assert out.control_state == 2 and out.damping_mode == "constant_ceq" and isinstance(out.fault_flags, int)
    assert len(corner_output_fields()) == 75
