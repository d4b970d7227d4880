"""Thermal worst case of Table 4.2: quarter car, ISO C, 120 km/h, short-circuit damping, start at 50 °C.

The thesis (§4.3) runs a Simulink quarter car with the machine in short circuit,
extracts the mean power dissipation and speed and feeds a Motor-CAD network. Here
the same plant as everywhere else:

1. the quarter car of Table 2.2 (:class:`~regen_suspension.physics.vehicle.QuarterCar`)
   runs on the ISO 8608 road with the EHA corner (:class:`~regen_suspension.plant.corner.Corner`,
   fast fidelity) as its damper, the drive in the ``short_circuit`` law (zero voltage
   vector: i = j K_e Omega / (R(T) + R_cond + j p Omega L)), so the damping includes
   the pump's losses, the rectified flow and the inductance;
2. the winding resistance is the drive's R(T) at the winding temperature and the
   conduction resistance is the inverter's (the copper loss is 3/2 R(T) |i|^2, the
   conduction loss stays in the inverter); the mean copper loss plus the iron and
   magnet losses of :func:`~regen_suspension.physics.thermal.iron_losses` at the
   simulated rotor speed drive
3. the thermal network (:class:`~regen_suspension.physics.thermal.ThermalNetwork`):
   the steady state, iterated with R(T_winding) until the winding temperature
   settles, and a transient from 50 °C (Table 4.2).

:func:`calibrate_table_4_2` is the reproducible calibration of the network's
conductances (``config/machine.yaml`` ``thermal``): the losses at the Table 4.2
winding temperature, then :func:`~regen_suspension.physics.thermal.calibrate_conductances`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["TABLE_4_2", "calibrate_table_4_2", "short_circuit_losses", "thermal_worst_case"]

TABLE_4_2 = {
    "initial_C": 50.0,
    "winding_C": 137.7,
    "magnet_C": 123.5,
    "winding_limit_C": 180.0,
    "magnet_limit_C": 150.0,
}

# Choices of the conductance calibration (assumed, see config/machine.yaml `thermal`)
CALIBRATION_HOUSING_C = 110.0
CALIBRATION_WINDING_MAGNET_W_PER_K = 0.5


class _LossRecorder:
    """Damper-protocol wrapper: the corner's rotor speed each step after ``k_settle`` (for the iron losses)."""

    def __init__(self, adapter: Any, k_settle: int) -> None:
        self.adapter = adapter
        self.k_settle = k_settle
        self.k = 0
        self.omega: list[float] = []
        self.copper0 = 0.0
        self.conduction0 = 0.0
        self.stroke_v: list[float] = []

    def step(self, stroke_m: Any, stroke_velocity_mps: Any, dt_s: float) -> tuple[Any, Any]:
        corner = self.adapter.corners[0]
        if self.k == self.k_settle:
            self.copper0 = corner.drive.energy.copper
            self.conduction0 = corner.drive.energy.inverter_conduction
        out = self.adapter.step(stroke_m, stroke_velocity_mps, dt_s)
        if self.k >= self.k_settle:
            self.omega.append(corner.omega)
            self.stroke_v.append(float(np.asarray(stroke_velocity_mps).ravel()[0]))
        self.k += 1
        return out


def short_circuit_losses(
    calibration: str = "prototype",
    corner: str = "front",
    road_class: str = "C",
    speed_kmh: float = 120.0,
    winding_C: float = TABLE_4_2["winding_C"],
    duration_s: float = 30.0,
    seed: int = 1,
    dt_s: float = 0.002,
    settle_s: float = 2.0,
) -> dict[str, float]:
    """Mean machine losses of the worst case with the plant's corner (see the module docstring).

    Parameters
    ----------
    winding_C
        Winding temperature the drive's R(T) is evaluated at [°C] (held during the run).
    duration_s, settle_s, seed, dt_s
        Road run [s], the initial part left out [s], road seed, step [s].

    Returns
    -------
    dict
        ``copper_loss_W``, ``iron_loss_W``, ``magnet_loss_W``, ``conduction_loss_W``
        (inverter, not in the machine network), ``damper_power_W``,
        ``stroke_velocity_rms_mps``, ``damping_Nspm`` (P_d / v_rms², the equivalent linear
        damping), ``phase_resistance_ohm``, ``winding_C``, ``speed_mean_rpm``,
        ``speed_rms_rpm``, ``G_r``.
    """
    from regen_suspension.physics.road import VehicleRoad, iso_class
    from regen_suspension.physics.thermal import iron_losses, load_thermal_params
    from regen_suspension.physics.vehicle import load_quarter_car, simulate
    from regen_suspension.plant.corner import Corner, DamperAdapter

    if not (math.isfinite(speed_kmh) and speed_kmh > 0.0):
        raise ValueError(f"speed_kmh: must be finite and > 0, got {speed_kmh!r}")
    if not (math.isfinite(duration_s) and duration_s > settle_s + 1.0):
        raise ValueError(f"duration_s: must be finite and > settle_s + 1 s, got {duration_s!r}")
    G_r = iso_class(road_class).G_r
    qc = load_quarter_car(corner)
    tp = load_thermal_params(calibration)
    c = Corner.from_config(calibration, "fast")
    c.thermal = None  # the temperature is held; the network is solved below
    c.drive.set_winding_temperature(winding_C)
    c.command("enable")
    c.set_damping("short_circuit")
    n = round(duration_s / dt_s)
    k0 = round(settle_s / dt_s)
    col = 2 if corner == "rear" else 0
    road = VehicleRoad.iso(road_class, speed_kmh / 3.6, duration_s, seed, dt_s=dt_s).heights(n)[:, col]
    rec = _LossRecorder(DamperAdapter([c]), k0)
    res = simulate(qc, rec, road[:, None, None], dt_s, record=("damper_power_W",))
    t_avg = (n - k0) * dt_s
    e = c.drive.energy
    omega = np.abs(np.asarray(rec.omega, dtype=float))
    p_fe, p_pm = iron_losses(omega, tp)
    vel = np.asarray(rec.stroke_v, dtype=float)
    var = float(np.mean(vel * vel))
    p_d = float(np.asarray(res["damper_power_W"], dtype=float)[k0:].mean())
    rpm = omega * 60.0 / (2.0 * math.pi)
    return {
        "G_r": G_r,
        "winding_C": float(winding_C),
        "phase_resistance_ohm": float(c.drive.phase_resistance),
        "conduction_resistance_ohm": float(c.drive.params.conduction_resistance_ohm),
        "damper_power_W": p_d,
        "stroke_velocity_rms_mps": math.sqrt(var),
        "damping_Nspm": p_d / var if var > 0 else math.nan,
        "copper_loss_W": (e.copper - rec.copper0) / t_avg,
        "conduction_loss_W": (e.inverter_conduction - rec.conduction0) / t_avg,
        "iron_loss_W": float(np.mean(p_fe)),
        "magnet_loss_W": float(np.mean(p_pm)),
        "speed_mean_rpm": float(np.mean(rpm)),
        "speed_rms_rpm": float(math.sqrt(np.mean(rpm * rpm))),
        "duration_s": duration_s,
    }


def calibrate_table_4_2(calibration: str = "prototype", duration_s: float = 30.0, seed: int = 1) -> dict[str, Any]:
    """Conductances of the thermal network that put the Table 4.2 case at 137.7 / 123.5 °C.

    The losses come from :func:`short_circuit_losses` at the target winding temperature
    (so R(T) is the one the network settles at); the housing temperature (110 °C) and
    the winding-magnet conductance (0.5 W/K) are assumed choices. Returns the
    conductances (config keys) and the ``losses``.
    """
    from regen_suspension.physics.thermal import calibrate_conductances

    lo = short_circuit_losses(calibration, winding_C=TABLE_4_2["winding_C"], duration_s=duration_s, seed=seed)
    g = calibrate_conductances(
        lo["copper_loss_W"] + lo["iron_loss_W"],
        lo["magnet_loss_W"],
        TABLE_4_2["winding_C"],
        TABLE_4_2["magnet_C"],
        CALIBRATION_HOUSING_C,
        TABLE_4_2["initial_C"],
        CALIBRATION_WINDING_MAGNET_W_PER_K,
    )
    return {"conductances": g, "losses": lo}


def thermal_worst_case(
    calibration: str = "prototype",
    corner: str = "front",
    road_class: str = "C",
    speed_kmh: float = 120.0,
    duration_s: float = 7200.0,
    dt_s: float = 1.0,
    progress: Callable[[float], None] | None = None,
    road_duration_s: float = 30.0,
    seed: int = 1,
    max_iterations: int = 4,
    tolerance_K: float = 1.0,
) -> dict[str, Any]:
    """Steady and transient temperatures of the Table 4.2 worst case.

    The steady state is iterated with the winding resistance R(T_winding): the losses
    of :func:`short_circuit_losses` at the current winding estimate (starting at the
    Table 4.2 value) give a new steady winding temperature, until it moves by less
    than ``tolerance_K`` (at most ``max_iterations`` road runs). The transient from
    50 °C holds those losses (the hot end, conservative).

    Returns
    -------
    dict
        ``winding_C``, ``magnet_C``, ``housing_C`` (steady state), ``iterations``, the
        ``transient`` end temperatures after ``duration_s`` from the initial
        temperature, time to reach 95 % of the steady winding rise, the ``losses`` of
        the last iteration and the Table 4.2 ``reference``.
    """
    from regen_suspension.physics.thermal import ThermalNetwork, load_thermal_params

    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ValueError(f"duration_s: must be finite and > 0, got {duration_s!r}")
    if not (math.isfinite(dt_s) and 0.0 < dt_s <= duration_s):
        raise ValueError(f"dt_s: must be finite, > 0 and <= duration_s, got {dt_s!r}")
    # Table 4.2: ambient and initial system temperature 50 °C
    tp = load_thermal_params(calibration).with_changes(
        ambient_C=TABLE_4_2["initial_C"], initial_C=TABLE_4_2["initial_C"]
    )
    net = ThermalNetwork(tp)
    T_guess = TABLE_4_2["winding_C"]
    iterations = 0
    while True:
        losses = short_circuit_losses(
            calibration, corner, road_class, speed_kmh, winding_C=T_guess, duration_s=road_duration_s, seed=seed
        )
        iterations += 1
        P_w = losses["copper_loss_W"] + losses["iron_loss_W"]
        P_m = losses["magnet_loss_W"]
        T_w, T_m, T_h = net.steady_state(P_w, P_m)
        if abs(T_w - T_guess) < tolerance_K or iterations >= max_iterations:
            break
        T_guess = T_w
    n = max(1, round(duration_s / dt_s))
    h = duration_s / n
    t95 = math.nan
    target = tp.initial_C + 0.95 * (T_w - tp.initial_C)
    for k in range(n):
        w, _, _ = net.step(h, P_w, P_m)
        if math.isnan(t95) and w >= target:
            t95 = (k + 1) * h
        if progress is not None and k % 256 == 0:
            progress((k + 1) / n)
    tw, tm, th = net.temperatures
    return {
        "calibration": calibration,
        "corner": corner,
        "road_class": road_class,
        "speed_kmh": speed_kmh,
        "method": "corner",
        "winding_C": T_w,
        "magnet_C": T_m,
        "housing_C": T_h,
        "iterations": iterations,
        "winding_loss_W": P_w,
        "magnet_loss_W": P_m,
        "transient": {
            "duration_s": duration_s,
            "initial_C": tp.initial_C,
            "winding_C": tw,
            "magnet_C": tm,
            "housing_C": th,
            "time_to_95pct_s": t95,
        },
        "losses": losses,
        "reference": dict(TABLE_4_2),
        "within_limits": bool(T_w < TABLE_4_2["winding_limit_C"] and T_m < TABLE_4_2["magnet_limit_C"]),
    }
