"""Switched phase-domain reference of the three-phase diode bridge into a resistor (§6.3.2).

The road-test power stage: the machine's three phases (back-EMF
``e_k = E sin(θ - 2πk/3)``, resistance ``R``, inductance ``L`` per phase, floating star
point) feed a six-diode bridge (ideal diodes with a forward drop ``V_f``) into a load
resistor ``R_L``. This module integrates that circuit in the phase domain, diode by
diode, with the commutation overlap (three phases conducting while the current passes
from one diode to the next) resolved by events, at constant electrical speed until the
periodic steady state. It is the reference the averaged dq model of the drive
(:meth:`regen_suspension.plant.drive.Drive._diode`) is fitted to and checked against;
the plant never runs it, it uses the table fitted to it (:data:`OVERLAP_TABLE`,
:func:`overlap_lookup`): the averaged bridge ``v = R_eq i + V_0 i/|i|`` behind
``R + jχω_eL`` with ``R_eq = κ R_L`` and ``V_0 = 4/π V_f``, κ and χ over
ξ = ω_e L/R_L and ν = V_f/E.

Per conduction mode (each phase + : through its upper diode, - : lower, 0 : blocked)::

    L di_k/dt = e_k - R i_k - v_k + v_n      (k conducting; i_k = 0 and di_k/dt = 0 if blocked)
    v_k = v_P + V_f (+),  v_k = -V_f (-),  v_P = R_L Σ_+ i_k,  Σ_conducting di_k/dt = 0

A conducting phase leaves when its current reaches zero; a blocked phase joins when
its open-circuit voltage ``v_n + e_k`` leaves ``[-V_f, v_P + V_f]``. Within a mode the
equations are linear and integrated by RK4 on a fine fixed grid; events are located by
linear interpolation inside the step. The energy balance (EMF work = copper + diode +
load + magnetic change) closes to the integration accuracy, and for ``L, R -> 0`` the
result tends to the exact resistive network (the two phases of the largest line EMF
conduct).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from typing import Any, NamedTuple

__all__ = [
    "OVERLAP_NU",
    "OVERLAP_TABLE",
    "OVERLAP_TABLE_RHO",
    "OVERLAP_XI",
    "SwitchedBridgeResult",
    "averaged_bridge",
    "overlap_factors",
    "overlap_lookup",
    "overlap_table",
    "switched_diode_bridge",
]

_SHIFTS = (0.0, -2.0 * math.pi / 3.0, 2.0 * math.pi / 3.0)
# R/R_L the overlap table is computed at (the road-test range 0.044-0.51 at 25-120 C, geometric middle)
OVERLAP_TABLE_RHO = 0.15
#: grid of the overlap table: ξ = ω_e L / R_L and ν = V_f / E
OVERLAP_XI: tuple[float, ...] = (0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 5.0, 10.0)
OVERLAP_NU: tuple[float, ...] = (0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5)
# (κ, χ) per (ξ, ν), FITTED to the switched reference by overlap_table() (regenerate with it; the test
# test_diode_bridge.py::test_calibration_overlap_table_is_the_fit checks nodes against a fresh fit)
OVERLAP_TABLE: tuple[tuple[tuple[float, float], ...], ...] = (
    (
        (0.51837, 16.96478),
        (0.52824, 15.18776),
        (0.53712, 12.70545),
        (0.54800, 0.00000),
        (0.52568, 0.00000),
        (0.49260, 0.00000),
        (0.43987, 0.00001),
    ),  # xi = 0.01
    (
        (0.52161, 8.65687),
        (0.53111, 7.83689),
        (0.53963, 6.70749),
        (0.55362, 0.00001),
        (0.53141, 0.00000),
        (0.49831, 0.00000),
        (0.44522, 0.00000),
    ),  # xi = 0.02
    (
        (0.52956, 3.93729),
        (0.53806, 3.72231),
        (0.54566, 3.43648),
        (0.55886, 2.40120),
        (0.55602, 0.00000),
        (0.52236, 0.00000),
        (0.46763, 0.00000),
    ),  # xi = 0.05
    (
        (0.54058, 2.48474),
        (0.54760, 2.45820),
        (0.55387, 2.41762),
        (0.56478, 2.25518),
        (0.57429, 1.82126),
        (0.57533, 0.00000),
        (0.51801, 0.00000),
    ),  # xi = 0.1
    (
        (0.56134, 1.70785),
        (0.56528, 1.74884),
        (0.56888, 1.78994),
        (0.57539, 1.86673),
        (0.58139, 1.91547),
        (0.58737, 1.86579),
        (0.59406, 1.40158),
    ),  # xi = 0.2
    (
        (0.57952, 1.38476),
        (0.58046, 1.43676),
        (0.58161, 1.49099),
        (0.58433, 1.60572),
        (0.58749, 1.72441),
        (0.59114, 1.82724),
        (0.59565, 1.82969),
    ),  # xi = 0.3
    (
        (0.59788, 1.13956),
        (0.59791, 1.16852),
        (0.59776, 1.20401),
        (0.59693, 1.30337),
        (0.59628, 1.44318),
        (0.59695, 1.60369),
        (0.59879, 1.77022),
    ),  # xi = 0.5
    (
        (0.60398, 1.06187),
        (0.60400, 1.07782),
        (0.60391, 1.09751),
        (0.60346, 1.15342),
        (0.60264, 1.24715),
        (0.60157, 1.40737),
        (0.60169, 1.61041),
    ),  # xi = 0.75
    (
        (0.60616, 1.03475),
        (0.60617, 1.04549),
        (0.60610, 1.05883),
        (0.60580, 1.09696),
        (0.60528, 1.16132),
        (0.60442, 1.28149),
        (0.60366, 1.49020),
    ),  # xi = 1
    (
        (0.60773, 1.01542),
        (0.60772, 1.02193),
        (0.60767, 1.03014),
        (0.60749, 1.05391),
        (0.60720, 1.09419),
        (0.60675, 1.16928),
        (0.60597, 1.33507),
    ),  # xi = 1.5
    (
        (0.60828, 1.00867),
        (0.60827, 1.01340),
        (0.60823, 1.01950),
        (0.60809, 1.03745),
        (0.60790, 1.06802),
        (0.60760, 1.12465),
        (0.60711, 1.24884),
    ),  # xi = 2
    (
        (0.60867, 1.00385),
        (0.60866, 1.00700),
        (0.60863, 1.01127),
        (0.60854, 1.02429),
        (0.60842, 1.04674),
        (0.60825, 1.08800),
        (0.60799, 1.17661),
    ),  # xi = 3
    (
        (0.60887, 1.00138),
        (0.60887, 1.00339),
        (0.60885, 1.00636),
        (0.60879, 1.01601),
        (0.60873, 1.03309),
        (0.60864, 1.06432),
        (0.60851, 1.12979),
    ),  # xi = 5
    (
        (0.60895, 1.00033),
        (0.60896, 1.00154),
        (0.60894, 1.00363),
        (0.60892, 1.01105),
        (0.60889, 1.02470),
        (0.60885, 1.04967),
        (0.60880, 1.10094),
    ),  # xi = 10
)
_LOG_XI: tuple[float, ...] = tuple(math.log(x) for x in OVERLAP_XI)


class SwitchedBridgeResult(NamedTuple):
    """Means over the last electrical period of the switched simulation [W], [A]."""

    power_emf_W: float  # Σ e_k i_k
    power_load_W: float  # R_L i_dc^2
    power_copper_W: float  # R Σ i_k^2
    power_diode_W: float  # V_f Σ |i_k| (one diode per conducting phase)
    power_magnetic_W: float  # change of L/2 Σ i_k^2 over the period / period
    current_dc_mean_A: float
    current_phase_rms_A: float
    overlap_fraction: float  # share of the period with three phases conducting


def switched_diode_bridge(
    E_peak_V: float,
    omega_e_radps: float,
    R_ohm: float,
    L_H: float,
    R_load_ohm: float,
    V_f_V: float,
    *,
    periods: int = 6,
    steps_per_period: int = 1200,
) -> SwitchedBridgeResult:
    """Periodic steady state of the bridge at constant speed; means over the last period.

    Parameters
    ----------
    E_peak_V
        Phase back-EMF amplitude (= K_e Ω, amplitude-invariant) [V].
    omega_e_radps
        Electrical speed [rad/s] (> 0).
    R_ohm, L_H
        Phase resistance and inductance of the machine (and its wiring).
    R_load_ohm, V_f_V
        Load resistor and diode forward drop.
    periods, steps_per_period
        Electrical periods simulated (the last is measured) and the RK4 grid.
    """
    for name, val in (("omega_e_radps", omega_e_radps), ("L_H", L_H), ("R_load_ohm", R_load_ohm)):
        if not (math.isfinite(val) and val > 0.0):
            raise ValueError(f"{name}: must be finite and > 0, got {val!r}")
    for name, val in (("E_peak_V", E_peak_V), ("R_ohm", R_ohm), ("V_f_V", V_f_V)):
        if not (math.isfinite(val) and val >= 0.0):
            raise ValueError(f"{name}: must be finite and >= 0, got {val!r}")
    if periods < 2 or steps_per_period < 60:
        raise ValueError("periods >= 2 and steps_per_period >= 60 are needed")
    E, w, R, L, R_L, V_f = E_peak_V, omega_e_radps, R_ohm, L_H, R_load_ohm, V_f_V
    s0, s1, s2 = _SHIFTS
    sin = math.sin

    def emf(t: float) -> tuple[float, float, float]:
        a = w * t
        return E * sin(a + s0), E * sin(a + s1), E * sin(a + s2)

    def deriv(t: float, i: list[float], m: list[int]) -> tuple[list[float], list[float], float]:
        """di/dt and the node voltages (open-circuit ones for blocked phases) of mode ``m``, and v_P."""
        e = emf(t)
        v_P = R_L * sum(i[k] for k in range(3) if m[k] > 0)
        v = [v_P + V_f if m[k] > 0 else (-V_f if m[k] < 0 else 0.0) for k in range(3)]
        n_c = (m[0] != 0) + (m[1] != 0) + (m[2] != 0)
        if n_c == 0:
            return [0.0, 0.0, 0.0], list(e), v_P
        v_n = sum(v[k] + R * i[k] - e[k] for k in range(3) if m[k] != 0) / n_c
        di = [(e[k] - R * i[k] - v[k] + v_n) / L if m[k] != 0 else 0.0 for k in range(3)]
        vo = [v[k] if m[k] != 0 else v_n + e[k] for k in range(3)]
        return di, vo, v_P

    def rk4(t: float, i: list[float], m: list[int], dt: float) -> list[float]:
        k1 = deriv(t, i, m)[0]
        k2 = deriv(t + 0.5 * dt, [i[k] + 0.5 * dt * k1[k] for k in range(3)], m)[0]
        k3 = deriv(t + 0.5 * dt, [i[k] + 0.5 * dt * k2[k] for k in range(3)], m)[0]
        k4 = deriv(t + dt, [i[k] + dt * k3[k] for k in range(3)], m)[0]
        return [i[k] + dt / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k]) for k in range(3)]

    def excess(t: float, i: list[float], m: list[int]) -> list[float]:
        """How far each blocked phase's voltage is beyond its window [V] (> 0: its diode conducts)."""
        if m == [0, 0, 0]:
            e = emf(t)
            x = (max(e) - min(e)) - 2.0 * V_f
            return [x if e[k] in (max(e), min(e)) else -math.inf for k in range(3)]
        _di, v, v_P = deriv(t, i, m)
        return [max(v[k] - v_P - V_f, -V_f - v[k]) if m[k] == 0 else -math.inf for k in range(3)]

    def joined(t: float, i: list[float], m: list[int]) -> list[int]:
        e = emf(t)
        if m == [0, 0, 0]:
            return [1 if e[k] == max(e) else (-1 if e[k] == min(e) else 0) for k in range(3)]
        _di, v, v_P = deriv(t, i, m)
        out = list(m)
        for k in range(3):
            if m[k] == 0:
                out[k] = 1 if v[k] - v_P - V_f >= -V_f - v[k] else -1
        return out

    T = 2.0 * math.pi / w
    h = T / steps_per_period
    n_total = periods * steps_per_period
    k_meas = (periods - 1) * steps_per_period
    i = [0.0, 0.0, 0.0]
    m = [0, 0, 0]
    t = 0.0
    acc = dict.fromkeys(("emf", "load", "cu", "diode", "idc", "i2", "overlap"), 0.0)
    e_mag0 = math.nan
    events = 0
    for k in range(n_total):
        if k == k_meas:
            e_mag0 = 0.5 * L * (i[0] ** 2 + i[1] ** 2 + i[2] ** 2)
        measure = k >= k_meas
        t_end = (k + 1) * h
        while t < t_end - 1e-12 * h:
            dt = t_end - t
            i1 = rk4(t, i, m, dt)
            frac, leave, join = 1.0, -1, False
            for p in range(3):
                # a conducting current reaching zero (its diode blocks)
                if m[p] != 0 and m[p] * i[p] > 0.0 and m[p] * i1[p] <= 0.0:
                    fr = i[p] / (i[p] - i1[p])
                    if fr < frac:
                        frac, leave = fr, p
            x0, x1 = excess(t, i, m), excess(t_end, i1, m)
            for p in range(3):
                if x1[p] > 0.0 and math.isfinite(x1[p]):
                    fr = 0.0 if x0[p] >= 0.0 else x0[p] / (x0[p] - x1[p])
                    if fr < frac:
                        frac, leave, join = fr, -1, True
            if frac >= 1.0:
                if measure:
                    _accumulate(acc, emf, t, dt, i, i1, m, R, R_L, V_f)
                t, i = t_end, i1
                break
            dt_e = frac * dt
            i_e = rk4(t, i, m, dt_e) if dt_e > 0.0 else list(i)
            if measure:
                _accumulate(acc, emf, t, dt_e, i, i_e, m, R, R_L, V_f)
            t, i = t + dt_e, i_e
            if join:
                m = joined(t, i, m)
            else:
                i[leave] = 0.0
                m[leave] = 0
                if (m[0] != 0) + (m[1] != 0) + (m[2] != 0) == 1:  # one phase alone carries nothing
                    i, m = [0.0, 0.0, 0.0], [0, 0, 0]
            # Σ i = 0 exactly over the conducting phases
            n_c = (m[0] != 0) + (m[1] != 0) + (m[2] != 0)
            if n_c:
                c = (i[0] + i[1] + i[2]) / n_c
                i = [i[q] - c if m[q] != 0 else 0.0 for q in range(3)]
            events += 1
            if events > 50 * n_total:  # pragma: no cover - chattering mode logic would land here
                raise RuntimeError("switched diode bridge: too many commutation events")
    e_mag1 = 0.5 * L * (i[0] ** 2 + i[1] ** 2 + i[2] ** 2)
    return SwitchedBridgeResult(
        acc["emf"] / T,
        acc["load"] / T,
        acc["cu"] / T,
        acc["diode"] / T,
        (e_mag1 - e_mag0) / T,
        acc["idc"] / T,
        math.sqrt(acc["i2"] / T / 3.0),
        acc["overlap"] / T,
    )


def _accumulate(
    acc: dict[str, float],
    emf: Callable[[float], tuple[float, float, float]],
    t: float,
    dt: float,
    i0: list[float],
    i1: list[float],
    m: list[int],
    R: float,
    R_L: float,
    V_f: float,
) -> None:
    """Simpson means of the powers over [t, t + dt] (the current mid-point linearly interpolated)."""
    if dt <= 0.0:
        return
    im = [0.5 * (i0[k] + i1[k]) for k in range(3)]
    for ii, tt, wgt in ((i0, t, 1.0), (im, t + 0.5 * dt, 4.0), (i1, t + dt, 1.0)):
        c = wgt * dt / 6.0
        e = emf(tt)
        idc = sum(ii[k] for k in range(3) if m[k] > 0)
        sq = ii[0] ** 2 + ii[1] ** 2 + ii[2] ** 2
        acc["emf"] += c * (e[0] * ii[0] + e[1] * ii[1] + e[2] * ii[2])
        acc["load"] += c * R_L * idc * idc
        acc["cu"] += c * R * sq
        acc["diode"] += c * V_f * sum(abs(ii[k]) for k in range(3) if m[k] != 0)
        acc["idc"] += c * idc
        acc["i2"] += c * sq
    if m[0] != 0 and m[1] != 0 and m[2] != 0:
        acc["overlap"] += dt


def averaged_bridge(E_peak_V: float, X_ohm: float, R_ohm: float, R_eq_ohm: float, V_0_V: float) -> tuple[float, float]:
    """Steady (load power 3/2 R_eq |i|², EMF power 3/2 E i_q) of the averaged bridge behind R + jX [W].

    v = R_eq i + V_0 i/|i|; |i| solves (R_t |i| + V_0)² + (X |i|)² = E² with R_t = R + R_eq
    (zeros below the onset E <= V_0); the EMF power is the terminal power plus the copper loss.
    """
    R_t = R_ohm + R_eq_ohm
    a = R_t * R_t + X_ohm * X_ohm
    b = R_t * V_0_V
    c = V_0_V * V_0_V - E_peak_V * E_peak_V
    if c >= 0.0 or a <= 0.0:
        return 0.0, 0.0
    m = (-b + math.sqrt(b * b - a * c)) / a
    return 1.5 * R_eq_ohm * m * m, 1.5 * (R_t * m * m + V_0_V * m)


def overlap_factors(xi: float, nu: float, rho: float = OVERLAP_TABLE_RHO) -> tuple[float, float, float, float]:
    """(κ, χ, load error, EMF-power error) of the averaged bridge fitted to the switched reference.

    ``xi`` = ω_e L / R_L (commutation overlap), ``nu`` = V_f / E (diode drop against the
    EMF), ``rho`` = R / R_L. The averaged bridge v = R_eq i + V_0 i/|i| behind R + jχX with
    R_eq = κ R_L (V_0 = 4/π V_f kept) reproduces both the load power and the EMF power
    (the braking torque) of :func:`switched_diode_bridge` at κ, χ (Newton from the plain
    averaged values 6/π², 1). The errors are the relative ones left at the solution.
    """
    from scipy.optimize import least_squares

    R_L, E, w = 1.0, 10.0, 1000.0
    L = xi * R_L / w
    R = rho * R_L
    V_f = nu * E
    tau_w = 2.0 * xi / (2.0 * rho + 1.0)  # ω_e · the two-phase time constant 2L/(2R + R_L)
    steps = int(min(20000, max(1200, 5.0 * 2.0 * math.pi / tau_w)))
    periods = int(max(6, math.ceil(10.0 * tau_w / (2.0 * math.pi)) + 2))  # 10 time constants to settle
    ref = switched_diode_bridge(E, w, R, L, R_L, V_f, periods=periods, steps_per_period=steps)
    X = w * L
    V_0 = 4.0 / math.pi * V_f

    def res(x: Any) -> list[float]:
        # the load power first (weight 3), the EMF power (torque) second
        p_l, p_e = averaged_bridge(E, x[1] * X, R, x[0] * R_L, V_0)
        return [3.0 * (p_l / ref.power_load_W - 1.0), p_e / ref.power_emf_W - 1.0]

    sol = least_squares(res, [6.0 / math.pi**2, 1.0], bounds=([0.05, 0.0], [5.0, 20.0]), xtol=1e-12, ftol=1e-12)
    e = res(sol.x)
    return float(sol.x[0]), float(sol.x[1]), float(e[0] / 3.0), float(e[1])


def overlap_table(
    xi_nodes: tuple[float, ...] = OVERLAP_XI, nu_nodes: tuple[float, ...] = OVERLAP_NU
) -> tuple[tuple[tuple[float, float], ...], ...]:
    """(κ, χ) of :func:`overlap_factors` on the grid (rows ξ, columns ν): what :data:`OVERLAP_TABLE` holds."""
    return tuple(tuple(overlap_factors(x, n)[:2] for n in nu_nodes) for x in xi_nodes)


def overlap_lookup(xi: float, nu: float) -> tuple[float, float]:
    """(κ, χ) at ξ = ω_e L/R_L, ν = V_f/E: bilinear in (log ξ, ν) on :data:`OVERLAP_TABLE`, clamped at its edges."""
    xs, ns = _LOG_XI, OVERLAP_NU
    lx = math.log(xi) if xi > 0.0 else xs[0]
    lx = min(max(lx, xs[0]), xs[-1])
    nu = min(max(nu, ns[0]), ns[-1])
    a = bisect.bisect_right(xs, lx) - 1
    a = min(max(a, 0), len(xs) - 2)
    b = bisect.bisect_right(ns, nu) - 1
    b = min(max(b, 0), len(ns) - 2)
    fx = (lx - xs[a]) / (xs[a + 1] - xs[a])
    fn = (nu - ns[b]) / (ns[b + 1] - ns[b])
    t = OVERLAP_TABLE
    k00, c00 = t[a][b]
    k01, c01 = t[a][b + 1]
    k10, c10 = t[a + 1][b]
    k11, c11 = t[a + 1][b + 1]
    k = (k00 * (1 - fn) + k01 * fn) * (1 - fx) + (k10 * (1 - fn) + k11 * fn) * fx
    c = (c00 * (1 - fn) + c01 * fn) * (1 - fx) + (c10 * (1 - fn) + c11 * fn) * fx
    return k, c
