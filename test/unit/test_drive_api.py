"""Drive API: fidelity classes and factory, power stages, precompute on change, control-layer purity."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

import regen_suspension.plant.drive as drive_mod
from regen_suspension.control.laws import DampingCommand
from regen_suspension.physics.machine import POWER_STAGES, MachineParams, diode_bridge_equivalent, load_machine_params
from regen_suspension.plant.drive import (
    DRIVES,
    FIDELITIES,
    DetailedDrive,
    Drive,
    FastDrive,
    PowerStage,
    make_drive,
)

__all__: list[str] = []

ROOT = Path(__file__).resolve().parents[2] / "regen_suspension"


@pytest.fixture(scope="module")
def params() -> MachineParams:
    return load_machine_params("prototype")


def test_factory_and_classes(params: MachineParams) -> None:
    assert FIDELITIES == ("fast", "detailed")
    assert DRIVES == {"fast": FastDrive, "detailed": DetailedDrive}
    assert type(make_drive(params)) is FastDrive
    assert type(make_drive(params, "detailed")) is DetailedDrive
    assert type(Drive.create(params, "detailed")) is DetailedDrive
    # the older spelling builds the same classes
    assert type(Drive(params)) is FastDrive
    assert type(Drive(params, fidelity="detailed")) is DetailedDrive
    assert type(FastDrive(params, fidelity="fast")) is FastDrive
    d = make_drive(params, "fast", power_stage="shunt", load_resistance_ohm=0.1, transmission_ratio_m_per_rad=0.01)
    assert d.power_stage is PowerStage.SHUNT and d.params.transmission_ratio_m_per_rad == 0.01
    for bad in ("exact", "", None, 3):
        with pytest.raises(ValueError, match="fidelity"):
            make_drive(params, bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="fidelity"):
        Drive(params, fidelity="exact")
    with pytest.raises(ValueError, match="fidelity"):
        FastDrive(params, fidelity="detailed")


def test_power_stages(params: MachineParams) -> None:
    assert tuple(s.value for s in PowerStage) == POWER_STAGES
    assert PowerStage.parse("diode_bridge") is PowerStage.DIODE_BRIDGE
    assert PowerStage.parse(PowerStage.SHUNT) is PowerStage.SHUNT
    d = make_drive(params)
    assert d.power_stage is PowerStage.INVERTER and d.power_stage == "inverter"
    d.set_power_stage("shunt", 0.2)
    assert d.power_stage is PowerStage.SHUNT and d.load_resistance == 0.2
    d.set_power_stage(PowerStage.INVERTER)
    assert d.power_stage is PowerStage.INVERTER and d.load_resistance == 0.0
    with pytest.raises(ValueError, match=r"power_stage: must be one of inverter, diode_bridge, shunt, got 'relay'"):
        d.set_power_stage("relay")
    with pytest.raises(ValueError, match="power_stage"):
        make_drive(params, power_stage="relay")
    for bad_r in (None, 0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="load_resistance_ohm"):
            d.set_power_stage("diode_bridge", bad_r)
    assert d.power_stage is PowerStage.INVERTER  # a rejected change leaves the stage as it was


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_settings_precomputed_not_per_step(
    params: MachineParams, fidelity: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    d = make_drive(params, fidelity, power_stage="diode_bridge", load_resistance_ohm=0.135)
    expect = diode_bridge_equivalent(params, load_resistance_ohm=0.135)
    assert (d._R_eq, d._V_0) == expect
    d2 = make_drive(params, fidelity)
    d2.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=4.0))

    def boom(*_a: object, **_k: object) -> None:
        raise AssertionError("evaluated per step")

    # neither the diode-bridge equivalent nor a linear law's gain is evaluated in the step
    monkeypatch.setattr(drive_mod, "diode_bridge_equivalent", boom)
    if fidelity == "fast":
        monkeypatch.setattr(drive_mod, "reference_current", boom)
    for k in range(20):
        d.step(300.0 + 10.0 * k, 0.002)
        d2.step(300.0 + 10.0 * k, 0.002)
        d2.step(300.0, 0.002, bridge_on=False)
