"""Drive regression: every DriveOutput field and the energies, pinned to recorded values.

The reference ``test_drive_regression.npz`` was recorded on the drive before the
fidelity classes / control-layer split, then again for three intended changes of the
numbers: the refitted switching time (bench at its own temperature, t_sw 1.162 ->
0.9465 µs), the Hall edge capture of the angle (control/hall.py) and the commutation-overlap
fit of the road-test diode bridge (physics/diode_bridge.py). Run this file as
a script to record it again, only for an intended change of the numbers: several laws, the three
power stages, bridge off, voltage saturation, a winding-temperature change,
law switches and stops, for both fidelities.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterator
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from regen_suspension.control.laws import DampingCommand, LawInputs
from regen_suspension.physics.machine import MachineParams, load_machine_params
from regen_suspension.plant.drive import Drive, DriveOutput, make_drive

__all__: list[str] = []

DATA = Path(__file__).with_suffix(".npz")
FIDELITY_STEPS = {"fast": 240, "detailed": 240}
STRIDE = 4  # rows kept in the reference; every step enters the per-field sums
RTOL = 1e-12


def _make(params: MachineParams, fidelity: str, **kw: object) -> Drive:
    return make_drive(params, fidelity, **kw)


def _speed(k: int, dt: float, top: float = 600.0) -> float:
    t = (k + 0.5) * dt
    # rises, varies, stops (pump rectified) and restarts
    w = 0.5 * top + 0.5 * top * math.sin(2.0 * math.pi * 6.0 * t) + 0.1 * top * math.sin(2.0 * math.pi * 17.0 * t)
    return w if (k // 40) % 3 != 2 else -3.0


Step = tuple[float, float, bool, LawInputs | None]
Scenario = tuple[Callable[[MachineParams, str], Drive], Callable[[Drive, int], Step]]


def _scenarios() -> Iterator[tuple[str, Scenario]]:
    dt = 0.002

    def ceq(p: MachineParams, fid: str) -> Drive:
        d = _make(p, fid)
        d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=4.0))
        return d

    def ceq_steps(d: Drive, k: int) -> Step:
        # bridge off for a while; a hot winding from step 150; 1 ms steps at the end
        if k == 150:
            d.set_winding_temperature(90.0)
        h = dt if k < 200 else 0.001
        return _speed(k, dt), h, not (60 <= k < 90), None

    yield "ceq", (ceq, ceq_steps)

    def switching(p: MachineParams, fid: str) -> Drive:
        return _make(p, fid)

    laws = [
        DampingCommand(mode="open_circuit"),
        DampingCommand(mode="linear", coefficient_Nspm=3000.0),
        DampingCommand(mode="shunt", resistance_ohm=0.1),
        DampingCommand(mode="short_circuit"),
        DampingCommand(mode="skyhook", skyhook_gain_Nspm=2000.0, coefficient_Nspm=500.0),
        DampingCommand(mode="groundhook", groundhook_gain_Nspm=1500.0, coefficient_Nspm=300.0),
        DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=100.0),  # current limit
    ]

    def switching_steps(d: Drive, k: int) -> Step:
        if k % 40 == 0:
            d.set_law(laws[(k // 40) % len(laws)])
        t = k * dt
        aux = LawInputs(0.3 * math.sin(2.0 * math.pi * 3.0 * t), 0.2 * math.cos(2.0 * math.pi * 9.0 * t))
        return _speed(k, dt, 500.0), dt, True, aux

    yield "laws", (switching, switching_steps)

    def saturated(p: MachineParams, fid: str) -> Drive:
        d = _make(p.with_changes(dc_bus_voltage_V=24.0), fid)
        d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=2.0))
        return d

    def saturated_steps(d: Drive, k: int) -> Step:
        return 200.0 + 700.0 * abs(math.sin(2.0 * math.pi * 3.0 * k * dt)), dt, True, None

    yield "voltage_limit", (saturated, saturated_steps)

    def bridge_off(p: MachineParams, fid: str) -> Drive:
        d = _make(p, fid)
        d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=3.0))
        return d

    def bridge_off_steps(d: Drive, k: int) -> Step:
        # above and below the ≈ 14 krpm diode onset: conduction and turn-off
        w = 1000.0 + 900.0 * math.sin(2.0 * math.pi * 5.0 * k * dt)
        return w, dt, k < 20, None

    yield "bridge_off", (bridge_off, bridge_off_steps)

    def diode(p: MachineParams, fid: str) -> Drive:
        return _make(p, fid, power_stage="diode_bridge", load_resistance_ohm=0.135)

    def diode_steps(d: Drive, k: int) -> Step:
        if k == 100:
            d.set_power_stage("diode_bridge", 0.465)
        return 300.0 + 250.0 * math.sin(2.0 * math.pi * 4.0 * k * dt), dt, True, None

    yield "diode_bridge", (diode, diode_steps)

    def shunt(p: MachineParams, fid: str) -> Drive:
        d = _make(p, fid, power_stage="shunt", load_resistance_ohm=0.135)
        d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=5.0))  # ignored by the stage
        return d

    def shunt_steps(d: Drive, k: int) -> Step:
        if k == 100:
            d.set_power_stage("inverter")
        if k == 200:
            d.set_power_stage("shunt", 0.055)
        return _speed(k, dt, 400.0), dt, k % 50 != 49, None

    yield "shunt", (shunt, shunt_steps)


NUMERIC = [f.name for f in fields(DriveOutput) if f.name != "damping_mode"]
ENERGY = [
    "electromagnetic",
    "dc",
    "copper",
    "inverter_conduction",
    "inverter_switching",
    "control_supply",
    "control_supply_from_bus",
    "load",
    "magnetic_change",
]


def _record(name: str, fidelity: str, params: MachineParams) -> dict[str, np.ndarray]:
    factory, steps = dict(_scenarios())[name]
    d = factory(params, fidelity)
    rows, modes = [], []
    for k in range(FIDELITY_STEPS[fidelity]):
        w, h, on, aux = steps(d, k)
        out = d.step(w, h, on, aux)
        rows.append([float(getattr(out, f)) for f in NUMERIC])
        modes.append(out.damping_mode)
    energy = [getattr(d.energy, f) for f in ENERGY]
    a = np.array(rows)
    weight = np.arange(1.0, len(a) + 1.0)[:, None]
    return {
        "out": a[::STRIDE],
        "sums": np.vstack([np.abs(a).sum(axis=0), (weight * a).sum(axis=0)]),
        "modes": np.array(modes),
        "energy": np.array(energy),
    }


CASES = [(name, fid) for name, _ in _scenarios() for fid in FIDELITY_STEPS]


@pytest.fixture(scope="module")
def reference() -> dict[str, np.ndarray]:
    with np.load(DATA) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.parametrize(("name", "fidelity"), CASES)
def test_outputs_unchanged(name: str, fidelity: str, reference: dict[str, np.ndarray]) -> None:
    got = _record(name, fidelity, load_machine_params("prototype"))
    key = f"{name}.{fidelity}"
    ref = reference[f"{key}.out"]
    assert got["out"].shape == ref.shape
    for j, field in enumerate(NUMERIC):
        np.testing.assert_allclose(got["out"][:, j], ref[:, j], rtol=RTOL, atol=1e-12, err_msg=f"{key}: {field}")
    for j, field in enumerate(NUMERIC):
        np.testing.assert_allclose(
            got["sums"][:, j], reference[f"{key}.sums"][:, j], rtol=RTOL, atol=1e-12, err_msg=f"{key}: sum of {field}"
        )
    assert list(got["modes"]) == list(reference[f"{key}.modes"])
    np.testing.assert_allclose(got["energy"], reference[f"{key}.energy"], rtol=RTOL, atol=1e-12, err_msg=key)


def _main() -> None:  # pragma: no cover - records the reference
    params = load_machine_params("prototype")
    data: dict[str, np.ndarray] = {}
    for name, fid in CASES:
        rec = _record(name, fid, params)
        for k, v in rec.items():
            data[f"{name}.{fid}.{k}"] = v
    np.savez_compressed(DATA, **data)  # type: ignore[arg-type]
    print(f"wrote {DATA} ({len(CASES)} cases)", file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    _main()
