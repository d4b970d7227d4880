"""Shared set-up of the batched-corner tests: a road run recorded on the scalar corner."""

from __future__ import annotations

from typing import Any

import numpy as np

from regen_suspension.faults import FaultCode
from regen_suspension.physics.road import VehicleRoad
from regen_suspension.physics.vehicle import VehicleStepper, load_quarter_car
from regen_suspension.plant.corner import Corner

DT = 0.002

#: CornerOutput fields compared exactly (states, counters, flags) rather than to 1e-12
EXACT_FIELDS = frozenset(
    {
        "control_state",
        "step",
        "dt",
        "relief_valve_open",
        "rotor_overrun",
        "voltage_limited",
        "current_limited",
        "regenerative",
    }
)
#: the cavitation flag, compared apart where a cavity is a rounding residue (CAVITY_RESIDUE_M3)
CAV_BIT = 1 << FaultCode.CAVITATION

#: (damping mode, values) of every law, power stage None = inverter
LAWS: tuple[tuple[str, dict[str, float], str | None], ...] = (
    ("constant_ceq", {"ceq_mA_per_rpm": 6.0}, None),
    ("linear", {"coefficient_Nspm": 1500.0}, None),
    ("shunt", {"resistance_ohm": 0.14}, None),
    ("skyhook", {"skyhook_gain_Nspm": 2500.0, "coefficient_Nspm": 300.0}, None),
    ("groundhook", {"groundhook_gain_Nspm": 2500.0, "coefficient_Nspm": 300.0}, None),
    ("open_circuit", {}, None),
    ("short_circuit", {}, None),
    ("constant_ceq", {"ceq_mA_per_rpm": 6.0}, "shunt"),
    ("constant_ceq", {"ceq_mA_per_rpm": 6.0}, "diode_bridge"),
)


def make_corner(
    calibration: str, mode: str, values: dict[str, float], stage: str | None, enable: bool = True
) -> Corner:
    c = Corner.from_config(calibration, "fast")
    c.set_damping(mode, **values)
    if stage is not None:
        c.set_power_stage(stage, 0.5)
    if enable:
        c.command("enable")
    return c


def road_run(
    corner: Corner,
    n_steps: int,
    *,
    road_class: str = "D",
    speed_kmh: float = 60.0,
    seed: int = 3,
    faults: dict[int, tuple[str, float]] | None = None,
    semi_active: bool = True,
) -> tuple[list[dict[str, Any]], list[Any]]:
    """The quarter car on an ISO road closed through ``corner``: per step its excitation and output."""
    car = load_quarter_car("front")
    road = VehicleRoad.iso(road_class, speed_kmh / 3.6, n_steps * DT + 1.0, seed, dt_s=DT)
    h = road.heights(n_steps)[:, 0:1]
    st = VehicleStepper(car, h[0], DT)
    exc_log: list[dict[str, Any]] = []
    outs = []
    for k in range(n_steps):
        if faults and k in faults:
            corner.inject_fault(faults[k][0], faults[k][1])
        e = st.excitation()
        a_b, a_h = e.body_accel_mps2, e.hub_accel_mps2
        rec: dict[str, Any] = {
            "x": float(e.stroke_m[0]),
            "v": float(e.stroke_velocity_mps[0]),
            "a": float(a_b[0] - a_h[0]),
            "zs": float(e.v_body_mps[0]) if semi_active else None,
            "zu": float(e.v_hub_mps[0]) if semi_active else None,
        }
        out = corner.step(rec["x"], rec["v"], DT, rec["zs"], rec["zu"], stroke_acceleration_mps2=rec["a"])
        exc_log.append(rec)
        outs.append(out)
        st.step(np.array([out.force]), np.array([out.force_slope]), h[k + 1])
    return exc_log, outs


def law_runs(n_steps: int, seed0: int) -> tuple[list[list[dict[str, Any]]], list[Corner]]:
    """Every law of :data:`LAWS` (calibrations alternating design / prototype): its recorded road run
    of ``n_steps`` (excitations, seed ``seed0 + j``) and a fresh corner configured alike."""
    runs, templates = [], []
    for j, (mode, values, stage) in enumerate(LAWS):
        cal = ("design", "prototype")[j % 2]
        runs.append(road_run(make_corner(cal, mode, values, stage), n_steps, seed=seed0 + j, semi_active=True)[0])
        templates.append(make_corner(cal, mode, values, stage))
    return runs, templates
