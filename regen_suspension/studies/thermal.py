"""Thermal worst case of Table 4.2: quarter car, ISO C, 120 km/h, short-circuit damping, start at 50 °C.

The thesis (§4.3) runs a Simulink quarter car with the machine in short circuit,
extracts the mean power dissipation and speed and feeds a Motor-CAD network. Here:

1. the quarter car of Table 2.2 (Physics I, :class:`~regen_suspension.physics.vehicle.QuarterCar`)
   with a linear damper equal to the short-circuit damping at the piston
   c_sc/tau^2 (≈ 23.5 kN·s/m) on the ISO 8608 road of :mod:`regen_suspension.physics.road`
   (displacement PSD G_r v/(f^2 + f_0^2), the thesis generator, f_0 = v/lambda_0) gives
   the stroke-velocity spectrum; the stroke velocity is Gaussian (linear model,
   Gaussian road), so the rectified rotor speed is Omega = |v|/tau with v ~ N(0, sigma^2);
2. the machine in short circuit at speed Omega dissipates
   P_cu = 3/2 R |i|^2 with i = j K_e Omega/(R + j p Omega L) (Eq. 2.2-2.3, R_ext = 0),
   plus the iron/magnet losses of :func:`~regen_suspension.physics.thermal.iron_losses`;
   their means over the speed distribution (Gauss-Hermite quadrature) drive
3. the thermal network (:class:`~regen_suspension.physics.thermal.ThermalNetwork`):
   the steady state, and a transient from 50 °C.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["TABLE_4_2", "short_circuit_losses", "thermal_worst_case"]

TABLE_4_2 = {
    "initial_C": 50.0,
    "winding_C": 137.7,
    "magnet_C": 123.5,
    "winding_limit_C": 180.0,
    "magnet_limit_C": 150.0,
}


def short_circuit_losses(
    calibration: str = "prototype",
    corner: str = "front",
    road_class: str = "C",
    speed_kmh: float = 120.0,
    n_frequencies: int = 40001,
    method: str = "spectral",
    duration_s: float = 120.0,
    seed: int = 1,
    dt_s: float = 0.002,
) -> dict[str, float]:
    """Mean machine losses of the worst case (see the module docstring).

    ``method="spectral"`` (default) uses the quarter car's transfer function and the
    road PSD (exact for the linear model); ``method="time"`` simulates the quarter car
    on a generated road (:class:`~regen_suspension.physics.road.VehicleRoad`, ``seed``,
    ``duration_s``, ``dt_s``, first 5 s left out) and averages over the samples — a
    cross-check of the same statistics.

    Returns
    -------
    dict
        ``stroke_velocity_rms_mps``, ``damping_Nspm``, ``damper_power_W`` (linear damper),
        ``copper_loss_W``, ``iron_loss_W``, ``magnet_loss_W``, ``speed_mean_rpm``,
        ``speed_rms_rpm``, ``G_r``.
    """
    from regen_suspension.physics.machine import load_machine_params
    from regen_suspension.physics.road import iso_class, load_road_config
    from regen_suspension.physics.thermal import iron_losses, load_thermal_params
    from regen_suspension.physics.vehicle import load_quarter_car

    if not (math.isfinite(speed_kmh) and speed_kmh > 0.0):
        raise ValueError(f"speed_kmh: must be finite and > 0, got {speed_kmh!r}")
    mp = load_machine_params(calibration)
    tp = load_thermal_params(calibration)
    qc = load_quarter_car(corner)
    G_r = iso_class(road_class).G_r
    v = speed_kmh / 3.6
    lambda0 = float(getattr(load_road_config(), "lambda0_m", 100.0))
    f0 = v / lambda0
    c = mp.piston_short_circuit_damping_Nspm
    if method == "spectral":
        f = np.logspace(-3, 3, n_frequencies)
        H = qc.transfer_functions(f, c)["stroke"]
        # one-sided road PSD of the thesis generator H_r(s) = 2 pi sqrt(G_r v)/(s + 2 pi f0)
        S_r = G_r * v / (f * f + f0 * f0)
        S_v = np.abs(H) ** 2 * (2.0 * np.pi * f) ** 2 * S_r
        var = float(np.trapezoid(S_v, f))
        sigma = math.sqrt(var)
        # Gauss-Hermite (probabilists') over v ~ N(0, sigma^2); Omega = |v| / tau
        x, wq = np.polynomial.hermite_e.hermegauss(120)
        wq = wq / wq.sum()
        omega = np.abs(x) * sigma / mp.transmission_ratio_m_per_rad
    elif method == "time":
        from regen_suspension.physics.road import VehicleRoad
        from regen_suspension.physics.vehicle import LinearDamper, simulate

        if not (duration_s > 10.0 and math.isfinite(duration_s)):
            raise ValueError(f"duration_s: must be finite and > 10 s, got {duration_s!r}")
        n = round(duration_s / dt_s)
        col = 2 if corner == "rear" else 0
        road = VehicleRoad.iso(road_class, v, duration_s, seed, dt_s=dt_s).heights(n)[:, col][:, None]
        res = simulate(qc, LinearDamper(c), road, dt_s, record=("stroke_velocity_mps",))
        vel = np.asarray(res["stroke_velocity_mps"], dtype=float)[round(5.0 / dt_s) :].ravel()
        var = float(np.mean(vel * vel))
        sigma = math.sqrt(var)
        omega = np.abs(vel) / mp.transmission_ratio_m_per_rad
        wq = np.full(omega.size, 1.0 / omega.size)
    else:
        raise ValueError(f"method: must be 'spectral' or 'time', got {method!r}")
    R = mp.phase_resistance_ohm
    X = mp.pole_pairs * omega * mp.inductance_H
    E = mp.back_emf_constant_Vs_per_rad * omega
    # short circuit: |i|^2 = (K_e Omega)^2 / (R^2 + (p Omega L)^2); P_cu = 3/2 R |i|^2
    p_cu = 1.5 * R * E * E / (R * R + X * X)
    p_fe, p_pm = iron_losses(omega, tp)
    rpm = omega * 60.0 / (2.0 * math.pi)
    return {
        "G_r": G_r,
        "damping_Nspm": c,
        "stroke_velocity_rms_mps": sigma,
        "damper_power_W": c * var,
        "copper_loss_W": float(np.sum(wq * p_cu)),
        "iron_loss_W": float(np.sum(wq * p_fe)),
        "magnet_loss_W": float(np.sum(wq * p_pm)),
        "speed_mean_rpm": float(np.sum(wq * rpm)),
        "speed_rms_rpm": float(math.sqrt(np.sum(wq * rpm * rpm))),
    }


def thermal_worst_case(
    calibration: str = "prototype",
    corner: str = "front",
    road_class: str = "C",
    speed_kmh: float = 120.0,
    duration_s: float = 7200.0,
    dt_s: float = 1.0,
    progress: Callable[[float], None] | None = None,
    method: str = "spectral",
    road_duration_s: float = 120.0,
    seed: int = 1,
) -> dict[str, Any]:
    """Steady and transient temperatures of the Table 4.2 worst case.

    Returns
    -------
    dict
        ``winding_C``, ``magnet_C``, ``housing_C`` (steady state), the
        ``transient`` end temperatures after ``duration_s`` from the initial
        temperature, time to reach 95 % of the steady winding rise, the losses
        of :func:`short_circuit_losses` (``method``, ``road_duration_s``, ``seed``
        are passed to it) and the Table 4.2 ``reference``.
    """
    from regen_suspension.physics.thermal import ThermalNetwork, load_thermal_params

    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ValueError(f"duration_s: must be finite and > 0, got {duration_s!r}")
    if not (math.isfinite(dt_s) and 0.0 < dt_s <= duration_s):
        raise ValueError(f"dt_s: must be finite, > 0 and <= duration_s, got {dt_s!r}")
    losses = short_circuit_losses(
        calibration, corner, road_class, speed_kmh, method=method, duration_s=road_duration_s, seed=seed
    )
    tp = load_thermal_params(calibration)
    net = ThermalNetwork(tp)
    P_w = losses["copper_loss_W"] + losses["iron_loss_W"]
    P_m = losses["magnet_loss_W"]
    T_w, T_m, T_h = net.steady_state(P_w, P_m)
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
        "method": method,
        "winding_C": T_w,
        "magnet_C": T_m,
        "housing_C": T_h,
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
