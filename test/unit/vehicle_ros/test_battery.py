"""The 48 V battery model: charge balance, terminal voltage, full flag with hysteresis."""

from __future__ import annotations

import pytest

from regen_suspension.physics.battery import Battery, BatteryParams


def test_charge_balance_and_terminal_voltage() -> None:
    b = Battery(BatteryParams(capacity_Ah=10.0, initial_soc=0.5, internal_resistance_ohm=0.05))
    assert b.open_circuit_voltage() == pytest.approx(48.0)
    i = b.step(480.0, 1.0)
    # P = (V_oc + R I) I
    assert (48.0 + 0.05 * i) * i == pytest.approx(480.0)
    assert b.voltage_V == pytest.approx(48.0 + 0.05 * i)
    assert b.soc == pytest.approx(0.5 + i / 36000.0)
    assert b.energy_in_J == pytest.approx(480.0)


def test_discharge_with_auxiliary_load() -> None:
    b = Battery(BatteryParams(initial_soc=0.5, auxiliary_load_W=100.0))
    i = b.step(0.0, 10.0)
    assert i < 0.0 and b.soc < 0.5 and b.voltage_V < 48.0


def test_full_flag_has_hysteresis_and_full_battery_takes_no_charge() -> None:
    b = Battery(BatteryParams(capacity_Ah=0.01, initial_soc=0.97, full_soc=0.98, resume_soc=0.95))
    assert not b.full
    while not b.full:
        b.step(500.0, 0.01)
    assert b.soc >= 0.98
    b.step(-100.0, 0.01)
    assert b.full, "stays full until resume_soc"
    while b.soc > 0.95:
        b.step(-500.0, 0.01)
    assert not b.full
    full = Battery(BatteryParams(initial_soc=1.0))
    assert full.full
    assert full.step(1000.0, 1.0) == 0.0 and full.soc == 1.0


@pytest.mark.parametrize(
    ("field", "value"), [("capacity_Ah", 0.0), ("initial_soc", 1.5), ("resume_soc", 0.99), ("nominal_voltage_V", -1.0)]
)
def test_invalid_parameters_are_rejected_with_the_name(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        BatteryParams(**{field: value})
    with pytest.raises(ValueError, match="power_in_W"):
        Battery().step(float("nan"), 0.1)
