"""Ride, handling and energy metrics (thesis §2.3.2, Eq. 2.41–2.48) on numpy arrays.

All functions take time series along ``axis`` (default 0, time first) and
return numpy values; batch and corner axes pass through.

- :func:`weighted_acceleration`, :func:`weighted_rms`: ISO 2631 weighting of Eq. 2.45.
- :func:`road_holding`, :func:`road_holding_rms`, :func:`lift_off_fraction`: Eq. 2.46.
- :func:`damper_power`, :func:`damper_power_estimate`: Eq. 2.42–2.43.
- :func:`conversion_efficiency`: η_g of Eq. 2.44.
- :func:`co2_saving`, :func:`co2_saving_estimate`: Eq. 2.47–2.48.
- :func:`identify_road`: ``G_r`` and the ISO class from the mean damper power.
- :func:`suspension_working_space`: RMS and peak stroke.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from regen_suspension.config import find_config, load_yaml, require_number

__all__ = [
    "ISO2631_DEN",
    "ISO2631_NUM",
    "Co2Constants",
    "co2_constants",
    "co2_saving",
    "co2_saving_estimate",
    "conversion_efficiency",
    "damper_power",
    "damper_power_estimate",
    "identify_road",
    "iso2631_gain",
    "lift_off_fraction",
    "road_holding",
    "road_holding_rms",
    "suspension_working_space",
    "weighted_acceleration",
    "weighted_acceleration_filter",
    "weighted_rms",
]

FloatArray = NDArray[np.float64]

# H_2631(s) = (80.03 s² + 989 s + 0.02108) / (s³ + 78.92 s² + 2412 s + 5614)   (Eq. 2.45)
ISO2631_NUM: tuple[float, ...] = (80.03, 989.0, 0.02108)
ISO2631_DEN: tuple[float, ...] = (1.0, 78.92, 2412.0, 5614.0)


@dataclass(frozen=True)
class Co2Constants:
    """Constants of Eq. 2.47–2.48 (``config/metrics.yaml``)."""

    eta_conv: float
    V_pe_l_per_kWh: float
    C_f_g_per_l: float
    eta_a: float
    eta_g_default: float


@functools.lru_cache(maxsize=4)
def co2_constants(name: str = "metrics") -> Co2Constants:
    """Load the CO₂ constants from ``config/metrics.yaml``."""
    path = find_config(name)
    src = str(path)
    data = load_yaml(path)

    def pos(key: str) -> float:
        return require_number(data, key, src, min_value=0.0, min_inclusive=False)

    return Co2Constants(
        pos("co2.eta_conv"),
        pos("co2.V_pe_l_per_kWh"),
        pos("co2.C_f_g_per_l"),
        pos("co2.eta_a"),
        pos("co2.eta_g_default"),
    )


def iso2631_gain(f_hz: ArrayLike) -> FloatArray:
    """``|H_2631(j·2π·f)|`` of Eq. 2.45 at frequencies ``f_hz`` [Hz]."""
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    return np.asarray(np.abs(np.polyval(ISO2631_NUM, s) / np.polyval(ISO2631_DEN, s)), dtype=float)


@functools.lru_cache(maxsize=16)
def _iso2631_digital(fs: float) -> tuple[FloatArray, FloatArray]:
    from regen_suspension.physics.iir import iso_bilinear_tf

    # zeros, poles and gain mapped by the bilinear transform (scipy.signal's numbers, physics/iir.py)
    return iso_bilinear_tf(ISO2631_NUM, ISO2631_DEN, fs)


def _check_fs(fs: float) -> float:
    fs = float(fs)
    if not (fs > 0 and math.isfinite(fs)):
        raise ValueError(f"fs: sample rate must be > 0, got {fs}")
    return fs


def weighted_acceleration_filter(fs: float) -> tuple[FloatArray, FloatArray]:
    """Digital ``(b, a)`` of ``H_2631`` at ``fs`` [Hz] (bilinear transform), for filtering in blocks."""
    return _iso2631_digital(_check_fs(fs))


def weighted_acceleration(a_body_mps2: ArrayLike, fs: float, axis: int = 0) -> FloatArray:
    """Sprung-mass acceleration filtered by ``H_2631`` (Eq. 2.45), same shape [m/s²].

    The filter is discretised with the bilinear transform at ``fs`` [Hz] (gain error
    below 0.6 % up to 20 Hz at 500 Hz sampling, smaller at higher rates).
    """
    from regen_suspension.physics.iir import lfilter

    b, a = _iso2631_digital(_check_fs(fs))
    return np.asarray(lfilter(b, a, np.asarray(a_body_mps2, dtype=float), axis=axis), dtype=float)


def weighted_rms(a_body_mps2: ArrayLike, fs: float, axis: int = 0, settle_s: float = 0.0) -> FloatArray:
    """RMS of the ISO 2631 weighted acceleration ``a_w`` [m/s²] (comfort, Eq. 2.45).

    Parameters
    ----------
    a_body_mps2
        Body acceleration time series [m/s²].
    fs
        Sample rate [Hz].
    axis
        Time axis.
    settle_s
        Initial time left out of the RMS [s] (filter transient).
    """
    aw = weighted_acceleration(a_body_mps2, fs, axis)
    skip = round(settle_s * fs)
    aw = np.moveaxis(aw, axis, 0)[skip:]
    return np.asarray(np.sqrt(np.mean(aw**2, axis=0)), dtype=float)


def road_holding(
    z_hub_m: ArrayLike, z_road_m: ArrayLike, k_u_Npm: ArrayLike, m_s_kg: ArrayLike, m_u_kg: ArrayLike, g: float = 9.81
) -> FloatArray:
    """Road-holding index ``η_rh = k_u·(x_u − x_r) / ((m_s + m_u)·g)`` (Eq. 2.46), same shape.

    Positions are deviations from static equilibrium; ``η_rh > 1`` means the tyre has lost contact.
    """
    zu = np.asarray(z_hub_m, dtype=float)
    zr = np.asarray(z_road_m, dtype=float)
    ku, ms, mu = (np.asarray(v, dtype=float) for v in (k_u_Npm, m_s_kg, m_u_kg))
    # η_rh = k_u (x_u − x_r) / ((m_s + m_u) g)   (Eq. 2.46)
    return np.asarray(ku * (zu - zr) / ((ms + mu) * g), dtype=float)


def road_holding_rms(eta_rh: ArrayLike, axis: int = 0) -> FloatArray:
    """RMS of the road-holding index over ``axis``."""
    e = np.asarray(eta_rh, dtype=float)
    return np.asarray(np.sqrt(np.mean(e**2, axis=axis)), dtype=float)


def lift_off_fraction(eta_rh: ArrayLike, axis: int = 0) -> FloatArray:
    """Fraction of samples with the tyre off the road (``η_rh > 1``)."""
    return np.asarray(np.mean(np.asarray(eta_rh, dtype=float) > 1.0, axis=axis), dtype=float)


def damper_power(force_N: ArrayLike, stroke_velocity_mps: ArrayLike) -> FloatArray:
    """Instantaneous damper power ``P_d = F_damp·(ẋ_s − ẋ_u)`` [W] (Eq. 2.42)."""
    return np.asarray(np.asarray(force_N, dtype=float) * np.asarray(stroke_velocity_mps, dtype=float), dtype=float)


def damper_power_estimate(G_r: ArrayLike, speed_mps: ArrayLike, k_u_Npm: ArrayLike) -> FloatArray:
    """Mean damper power ``π²·G_r·v·k_u`` [W] (Eq. 2.43), independent of damping and masses.

    Parameters
    ----------
    G_r
        Road roughness coefficient [m/cycle].
    speed_mps
        Vehicle speed [m/s].
    k_u_Npm
        Tyre stiffness [N/m].
    """
    # P_d = π² G_r v_car k_u   (Eq. 2.43)
    return np.asarray(math.pi**2 * np.asarray(G_r, float) * np.asarray(speed_mps, float) * np.asarray(k_u_Npm, float))


def identify_road(P_d_mean_W: float, speed_mps: float, k_u_Npm: float) -> tuple[float, str]:
    """Road roughness and ISO class from a measured mean damper power (Eq. 2.43 inverted).

    Returns
    -------
    G_r, road_class
        ``G_r = P_d/(π²·v·k_u)`` [m/cycle] and the ISO 8608 class letter.
    """
    from regen_suspension.physics.road import classify_G_r

    for name, value in (("P_d_mean_W", P_d_mean_W), ("speed_mps", speed_mps), ("k_u_Npm", k_u_Npm)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name}: must be finite and > 0, got {value}")
    G_r = P_d_mean_W / (math.pi**2 * speed_mps * k_u_Npm)
    return G_r, classify_G_r(G_r)


def conversion_efficiency(P_g_W: ArrayLike, P_d_W: ArrayLike, axis: int | None = 0) -> FloatArray:
    """``η_g = mean(P_g) / mean(P_d)`` (Eq. 2.44) of harvested and damper power series."""
    pg = np.mean(np.asarray(P_g_W, dtype=float), axis=axis)
    pd = np.mean(np.asarray(P_d_W, dtype=float), axis=axis)
    return np.asarray(pg / pd, dtype=float)


def co2_saving(
    P_g_W: ArrayLike,
    speed_mps: ArrayLike,
    eta_conv: float | None = None,
    V_pe_l_per_kWh: float | None = None,
    C_f_g_per_l: float | None = None,
    eta_a: float | None = None,
) -> FloatArray:
    """CO₂ saving ``S = η_conv·P_g·V_pe·C_f / (η_a·v)`` [g/km] (Eq. 2.47).

    Parameters
    ----------
    P_g_W
        Mean harvested power (sum over the dampers considered) [W].
    speed_mps
        Vehicle speed [m/s].
    eta_conv, V_pe_l_per_kWh, C_f_g_per_l, eta_a
        Constants of Eq. 2.47 (defaults from ``config/metrics.yaml``).
    """
    c = co2_constants()
    eta_conv = c.eta_conv if eta_conv is None else eta_conv
    V_pe = (c.V_pe_l_per_kWh if V_pe_l_per_kWh is None else V_pe_l_per_kWh) / 3.6e6  # l/J
    C_f = c.C_f_g_per_l if C_f_g_per_l is None else C_f_g_per_l
    eta_a = c.eta_a if eta_a is None else eta_a
    v = np.asarray(speed_mps, dtype=float)
    # S_CO2 = η_conv P_g V_pe C_f / (η_a v_car)  [g/m] → ×1000 g/km   (Eq. 2.47)
    return np.asarray(1000.0 * eta_conv * np.asarray(P_g_W, float) * V_pe * C_f / (eta_a * v), dtype=float)


def co2_saving_estimate(
    G_r: ArrayLike, k_u_Npm: Sequence[float] | ArrayLike, eta_g: float | None = None, **constants: float
) -> FloatArray:
    """CO₂ saving of all dampers from road roughness alone [g/km] (Eq. 2.48), independent of speed.

    ``S = η_conv·η_g/η_a·π²·G_r·Σk_u,i·V_pe·C_f``.

    Parameters
    ----------
    G_r
        Road roughness [m/cycle] (scalar or array).
    k_u_Npm
        Tyre stiffness of each regenerative damper's wheel [N/m] (four for a car).
    eta_g
        Conversion efficiency (default 0.54, ``config/metrics.yaml``).
    constants
        Overrides of ``eta_conv``, ``V_pe_l_per_kWh``, ``C_f_g_per_l``, ``eta_a``.
    """
    eta_g = co2_constants().eta_g_default if eta_g is None else eta_g
    if not (0 < eta_g and math.isfinite(eta_g)):
        raise ValueError(f"eta_g: must be > 0, got {eta_g}")
    ku = float(np.sum(np.asarray(k_u_Npm, dtype=float)))
    # P_g = η_g·π²·G_r·v·Σk_u (Eq. 2.43–2.44); v cancels in Eq. 2.47 → Eq. 2.48
    P_g_per_speed = eta_g * math.pi**2 * np.asarray(G_r, float) * ku
    return co2_saving(P_g_per_speed, 1.0, **constants)


def suspension_working_space(stroke_m: ArrayLike, axis: int = 0) -> tuple[FloatArray, FloatArray]:
    """Suspension working space: RMS and peak ``|stroke|`` about static equilibrium [m]."""
    x = np.asarray(stroke_m, dtype=float)
    return np.asarray(np.sqrt(np.mean(x**2, axis=axis))), np.asarray(np.max(np.abs(x), axis=axis))
