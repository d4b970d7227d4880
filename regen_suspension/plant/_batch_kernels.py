"""Per-lane compiled kernels of :class:`~regen_suspension.plant.batch_corner.BatchCorner` (numba).

The kernel is a loop ``for j in range(B)`` over plain arrays: a float row per lane ``fa``
(float64, ``(B, NFA)``: the parameters ``F_*``, the state ``S_*`` and a scratch part ``C_*``,
what a step hands from the drive to the rest of the corner), an int row per lane ``ia``
(int64, ``(B, NIA)``: parameters ``I_*``, state ``J_*``, table hints ``H_*``), the hydraulic
tables ``tf`` (``(3, n)``: all lanes' knots, values and slopes concatenated, each table padded
with ∓inf) with their bucket index ``bk``, and the step's outputs ``of`` (float64, ``(B, NOF)``),
``oi`` (int64, ``(B, NOI)``) and ``ob`` (bool, ``(B, NOB)``), a row per lane, a column per
:class:`CornerOutput` field (a lane writes a few adjacent cache lines). Inside, the arithmetic is that of the scalar fast corner, written once more on scalars:
the same operations in the same order, the branches as plain ``if``s, so a lane equals the
scalar corner to rounding (the C library's ``exp``/``pow``/``tanh``, Python's complex division and
``cmath.exp``; the complex square root follows ``cmath.sqrt``). Lanes never read each other.

:func:`run_lanes` is the one kernel, in three modes:

* ``STEP``: the whole step of every lane (cylinder, implicit-midpoint rotor, Hall
  estimator by events, averaged current loop, node loss split, pressures and force,
  energies, efficiencies, the thermal accumulators, state machine and flags), except that a
  lane whose bridge is off with its diode bridge conducting stops after the drive's Hall
  update and is marked in ``need``, and a lane whose thermal step is due is marked in
  ``due`` (its state-machine check waits for the new temperatures).
* ``FINISH``: the rest of the step of the marked diode lanes once the caller has put the
  diode bridge's averages (the lane's own :meth:`Drive._diode`) into ``sc``.
* ``STATE_MACHINE``: the measured conditions of Table 5.1 (overcurrent, overtemperature,
  DC overvoltage), the FAULT transition and the flags of the given lanes.

Compiled with ``cache=True`` (no ``fastmath``: it would reorder the arithmetic); where no
cache directory is writable the kernels compile in memory instead (:func:`_jit`).
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Callable
from typing import Any

import numba
import numpy as np

from regen_suspension.physics.hydraulics import CAVITY_RESIDUE_M3

__all__ = [
    "FINISH",
    "NFA",
    "NIA",
    "NOB",
    "NOF",
    "NOI",
    "NO_SNAPSHOT",
    "NPF",
    "NPI",
    "NSC",
    "NSF",
    "NSI",
    "OUT_BOOL",
    "OUT_FLOAT",
    "OUT_INT",
    "PF_NAMES",
    "PI_NAMES",
    "RESTORE",
    "RESTORE_REPLY",
    "SAVE",
    "SC_NAMES",
    "SF_NAMES",
    "SI_NAMES",
    "STATE_MACHINE",
    "STEP",
    "battery_step",
    "coupled_reply",
    "run_lanes",
    "vehicle_advance",
    "vehicle_excitation",
]


def _jit(f: Callable[..., Any], **options: Any) -> Any:
    """``numba.njit(cache=True)`` without numba's reference counting (``_nrt=False``: the kernel
    allocates nothing, and a compiled function taking arrays would otherwise pay two atomic
    operations per array per call); compiled in memory where no cache directory is writable."""
    njit: Any = numba.njit
    try:
        return njit(cache=True, _nrt=False, error_model="numpy", **options)(f)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return njit(_nrt=False, error_model="numpy", **options)(f)


def _inline(f: Callable[..., Any]) -> Any:
    """:func:`_jit` inlined into its caller at numba's IR level (see :func:`run_lanes`)."""
    return _jit(f, inline="always")


_SECTOR = math.pi / 3.0
_TWO_PI = 2.0 * math.pi
_P_ATM = 101325.0
_NAN = math.nan
_WALK = 4  # table walk: moves from the last interval before bisecting

#: float parameters per lane, columns of ``pf``
PF_NAMES: tuple[str, ...] = (
    "A_p", "A_r", "A_a", "V_g", "p_vap", "f_static", "J", "t_st", "w_s", "c_m", "c_2", "f_c", "f_st", "f_vs",
    "acc_c", "acc_g", "acc_v0", "acc_p0", "acc_v0g1",
    "rv_dp", "rv_leak", "rv_open", "rv_crack", "rv_full", "rv_cd", "rv_rho", "rv_re_nu", "rv_s2r", "rv_slope",
    "leak_a", "leak_b",
    "bv_qmax", "bv_dpmax", "bv_slope0", "pv_qmax", "pv_dpmax", "pv_slope0",
    "i_trip", "v_trip", "tw_trip", "tm_trip", "th_k0", "th_k1", "th_k2", "th_upd",
    "e_kin", "e_gas0", "e_oil", "e_mag0",
    "K_e", "R_c", "L", "V_dc", "V_lim", "I_max", "K_p", "K_i", "k_sw", "P_ctrl", "w_min", "R_nom", "K_t", "tau",
    "k_lin", "law_coef", "law_sky", "law_gnd", "load_R", "V_0",
    "h_T", "h_alpha", "h_lnb", "h_ept", "h_wmin",
    "phif", "h_bLn", "a_rot", "vg2", "tst_ws", "fst_fvs", "inv_L", "ki4_L",
    "t_x0_0", "t_x0_1", "t_x0_2", "t_x0_3", "t_x0_4", "t_iw0", "t_iw1", "t_iw2", "t_iw3", "t_iw4",
)  # fmt: skip
(
    F_A_P, F_A_R, F_A_A, F_V_G, F_P_VAP, F_F_STATIC, F_J, F_T_ST, F_W_S, F_C_M, F_C_2, F_F_C, F_F_ST, F_F_VS,
    F_ACC_C, F_ACC_G, F_ACC_V0, F_ACC_P0, F_ACC_V0G1,
    F_RV_DP, F_RV_LEAK, F_RV_OPEN, F_RV_CRACK, F_RV_FULL, F_RV_CD, F_RV_RHO, F_RV_RE_NU, F_RV_S2R, F_RV_SLOPE,
    F_LEAK_A, F_LEAK_B,
    F_BV_QMAX, F_BV_DPMAX, F_BV_SLOPE0, F_PV_QMAX, F_PV_DPMAX, F_PV_SLOPE0,
    F_I_TRIP, F_V_TRIP, F_TW_TRIP, F_TM_TRIP, F_TH_K0, F_TH_K1, F_TH_K2, F_TH_UPD,
    F_E_KIN, F_E_GAS0, F_E_OIL, F_E_MAG0,
    F_K_E, F_R_C, F_L, F_V_DC, F_V_LIM, F_I_MAX, F_K_P, F_K_I, F_K_SW, F_P_CTRL, F_W_MIN, F_R_NOM, F_K_T, F_TAU,
    F_K_LIN, F_LAW_COEF, F_LAW_SKY, F_LAW_GND, F_LOAD_R, F_V_0,
    F_H_T, F_H_ALPHA, F_H_LNB, F_H_EPT, F_H_WMIN,
    F_PHIF, F_H_BLN, F_A_ROT, F_VG2, F_TST_WS, F_FST_FVS, F_INV_L, F_KI4_L,
) = range(len(PF_NAMES) - 10)  # fmt: skip
F_T_X0, F_T_IW = len(PF_NAMES) - 10, len(PF_NAMES) - 5  # + table number: first knot, buckets per unit of x
NPF = len(PF_NAMES)

#: int parameters per lane, columns of ``pi`` (t_*: offset and size of the lane's table in xe/ye/se)
PI_NAMES: tuple[str, ...] = (
    "pp", "law", "stage", "ctrl_from_bus", "ctrl_bus", "h_tout", "h_cmin_inf", "h_cmin", "n_s",
    "t_off0", "t_off1", "t_off2", "t_off3", "t_off4", "t_n0", "t_n1", "t_n2", "t_n3", "t_n4",
    "t_b0", "t_b1", "t_b2", "t_b3", "t_b4", "t_nb0", "t_nb1", "t_nb2", "t_nb3", "t_nb4", "bt_off",
)  # fmt: skip
(I_PP, I_LAW, I_STAGE, I_CTRL_FROM_BUS, I_CTRL_BUS, I_H_TOUT, I_H_CMIN_INF, I_H_CMIN, I_N_S) = range(9)
I_T_OFF, I_T_N, I_T_B, I_T_NB = 9, 14, 19, 24  # + table number: padded offset, knots, bucket offset, buckets
I_BT_OFF = 29  # where β^n (n = 0 … samples a step) of the lane's speed filter starts in tf[0]
NPI = len(PI_NAMES)

#: float state per lane, columns of ``sf``
SF_NAMES: tuple[str, ...] = (
    "omega", "v_gas", "v_cav", "t_pred", "k_pred", "e_mech", "e_dc", "e_loss", "e_load", "e_hyd", "stroke_integral",
    "R", "i_re", "i_im", "theta", "integ_re", "integ_im",
    "h_P", "h_raw", "h_s", "h_ang", "h_thp",
    "th_acc0", "th_acc1", "th_acc2", "t_w", "t_mag", "t_house", "r_temp",
)  # fmt: skip
(
    S_OMEGA, S_V_GAS, S_V_CAV, S_T_PRED, S_K_PRED, S_E_MECH, S_E_DC, S_E_LOSS, S_E_LOAD, S_E_HYD, S_STROKE_INT,
    S_R, S_I_RE, S_I_IM, S_THETA, S_INTEG_RE, S_INTEG_IM,
    S_H_P, S_H_RAW, S_H_S, S_H_ANG, S_H_THP,
    S_TH_ACC0, S_TH_ACC1, S_TH_ACC2, S_T_W, S_T_MAG, S_T_HOUSE, S_R_TEMP,
) = range(NPF, NPF + len(SF_NAMES))  # fmt: skip
NSF = len(SF_NAMES)

#: int state per lane, columns of ``si``
SI_NAMES: tuple[str, ...] = ("k", "ctrl_active", "h_k", "h_count", "h_edges", "sm_state")
(J_K, J_CTRL_ACTIVE, J_H_K, J_H_COUNT, J_H_EDGES, J_SM) = range(NPI, NPI + len(SI_NAMES))
NSI = len(SI_NAMES)

#: the lanes' tables (number + the I_T_* / F_T_* columns)
(T_NODE, T_REFILL, T_FW, T_BV, T_PV) = range(5)
NTAB = 5

#: table-walk hints per lane (the knot interval of the query site's last lookup)
(H_NODE0, H_NODE1, H_NODE2, H_REFILL, H_FW, H_BV, H_PV) = range(NPI + NSI, NPI + NSI + 7)
NHINT = 7
#: the int row of a lane in ``ia``: parameters, state, table hints
NIA = NPI + NSI + NHINT

#: the scratch row: what the first half of a step hands to the second
SC_NAMES: tuple[str, ...] = (
    "q_in", "f_n", "pc_x", "f_void", "q_b", "loss_valves", "dv_cav", "s_valves", "p_a", "wm", "omega0", "dg0",
    "w_e", "E", "i0_re", "i0_im", "i1_re", "i1_im", "iavg_re", "iavg_im", "mean_i2", "uavg_re", "uavg_im",
    "uref_re", "uref_im", "ir_re", "ir_im", "dia_re", "dia_im", "p_cond", "p_sw", "p_ctrl", "p_load", "i_pk",
    "vl", "cl", "wf_end", "p_a0", "th0",
)  # fmt: skip
(
    C_Q_IN, C_F_N, C_PC_X, C_F_VOID, C_Q_B, C_LOSS_V, C_DV_CAV, C_S_VAL, C_P_A, C_WM, C_OMEGA0, C_DG0,
    C_W_E, C_E, C_I0_RE, C_I0_IM, C_I1_RE, C_I1_IM, C_IAVG_RE, C_IAVG_IM, C_MI2, C_UAVG_RE, C_UAVG_IM,
    C_UREF_RE, C_UREF_IM, C_IR_RE, C_IR_IM, C_DIA_RE, C_DIA_IM, C_P_COND, C_P_SW, C_P_CTRL, C_P_LOAD, C_I_PK,
    C_VL, C_CL, C_WF_END, C_PA0, C_TH0,
) = range(NPF + NSF, NPF + NSF + len(SC_NAMES))  # fmt: skip
NSC = len(SC_NAMES)
#: the float row of a lane in ``fa``: parameters, state, scratch
NFA = NPF + NSF + NSC

#: the outputs: float rows of ``of``, int rows of ``oi``, bool rows of ``ob``
OUT_INT: tuple[str, ...] = ("control_state", "step", "fault_flags")
(OI_STATE, OI_STEP, OI_FLAGS) = range(3)
NOI = 3
OUT_BOOL: tuple[str, ...] = (
    "cavitation", "relief_valve_open", "rotor_overrun", "regenerative", "voltage_limited", "current_limited",
)  # fmt: skip
(OB_CAV, OB_RELIEF, OB_OVERRUN, OB_REGEN, OB_VL, OB_CL) = range(6)
NOB = 6
OUT_FLOAT: tuple[str, ...] = (
    "dt", "stroke", "stroke_velocity", "force", "force_slope", "force_friction", "pressure_rebound_chamber",
    "pressure_compression_chamber", "pressure_accumulator", "pressure_pump_delta", "flow_pump", "flow_leakage",
    "accumulator_gas_volume", "pump_speed", "pump_speed_estimate", "electrical_angle", "torque_hydraulic",
    "torque_machine", "torque_loss", "current_d", "current_q", "current_d_ref", "current_q_ref", "voltage_d",
    "voltage_q", "voltage_d_ref", "voltage_q_ref", "dc_bus_voltage", "dc_bus_current", "power_damper",
    "power_hydraulic", "power_pump_mechanical", "power_electromagnetic", "power_dc", "power_loss_valves",
    "power_loss_friction", "power_loss_leakage", "power_loss_pump_torque", "power_loss_copper",
    "power_loss_inverter_conduction", "power_loss_inverter_switching", "power_loss_control_supply", "power_load",
    "eta_v", "eta_hm", "eta_e", "eta_t", "temperature_winding", "temperature_magnet", "temperature_housing",
    "energy_damper", "energy_dc", "energy_losses", "energy_load", "flow_relief", "flow_freewheel", "cavity_volume",
    "power_loss_relief", "power_loss_freewheel", "energy_mechanical", "energy_stored", "energy_residual",
    "energy_hydraulic", "force_mean", "stroke_velocity_mean",
)  # fmt: skip
(
    O_DT, O_STROKE, O_STROKE_V, O_FORCE, O_SLOPE, O_F_FRIC, O_P_R, O_P_C, O_P_A, O_DP_G, O_Q_G, O_Q_LEAK, O_V_GAS,
    O_OMEGA, O_SPEED_EST, O_THETA, O_T_H, O_T_M, O_T_LOSS, O_I_D, O_I_Q, O_I_D_REF, O_I_Q_REF, O_V_D, O_V_Q,
    O_V_D_REF, O_V_Q_REF, O_V_DC, O_I_DC, O_P_DAMPER, O_P_HYD, O_P_MECH, O_P_EM, O_P_DC, O_L_VALVES, O_L_FRIC,
    O_L_LEAK, O_L_TORQUE, O_P_CU, O_P_COND, O_P_SW, O_P_CTRL, O_P_LOAD, O_ETA_V, O_ETA_HM, O_ETA_E, O_ETA_T,
    O_T_W, O_T_MAG, O_T_HOUSE, O_E_DAMPER, O_E_DC, O_E_LOSS, O_E_LOAD, O_Q_RV, O_Q_FW, O_V_CAV, O_L_RV, O_L_FW,
    O_E_MECH, O_E_STORED, O_RESIDUAL, O_E_HYD, O_FORCE_MEAN, O_V_MEAN,
) = range(len(OUT_FLOAT))  # fmt: skip
NOF = len(OUT_FLOAT)

#: what :func:`run_lanes` does with a lane's state (float ``S_*``, int ``J_*``) before a ``STEP``
#: (``RESTORE_REPLY``: ``RESTORE``, and of the outputs only what the coupled reply reads, see :func:`_lane_second`)
NO_SNAPSHOT, SAVE, RESTORE, RESTORE_REPLY = 0, 1, 2, 3

_CAV_BIT = 1 << 7  # FaultCode.CAVITATION
_OVP_BIT = 1 << 6  # FaultCode.OVERPRESSURE


# ---------------------------------------------------------------------------------- tables
@_inline
def _lookup(
    tf: Any, bk: Any, off: int, n: int, boff: int, x0: float, iw: float, nb: int, ia: Any, j: int, c: int,
    c2: int, xq: float,
) -> tuple[float, float]:  # fmt: skip
    """``MonotoneTable.eval_slope(xq)`` of the lane's table at ``off`` (n knots): value and slope.

    The padded knots ``tf[0, off] = -inf``, ``tf[0, off + 1 …]`` the knots, ``tf[0, off + n + 1] = +inf``.
    The interval ``tf[0, i] <= xq < tf[0, i + 1]`` (what ``bisect_right`` locates) is the query site's
    last one (``ia[j, c]``) when it still brackets ``xq``, else the last one of the related site
    ``c2`` of the same table (``c2 == c``: none); otherwise it is bisected between the
    bounds of ``xq``'s bucket: ``nb`` uniform buckets from ``x0`` (``iw`` = buckets per unit of x),
    ``bk[boff + b]`` the last knot at or below bucket b's lower edge. The linear piece is the
    interval clipped to the first/last one (linear extrapolation). The hints change the time only:
    any bracketing interval is the one ``bisect_right`` gives.
    """
    i = ia[j, c]
    if not (tf[0, i] <= xq and xq < tf[0, i + 1]) and c2 != c:
        i2 = ia[j, c2]
        if tf[0, i2] <= xq and xq < tf[0, i2 + 1]:
            i = i2
            ia[j, c] = i
    if not (tf[0, i] <= xq and xq < tf[0, i + 1]):
        t = (xq - x0) * iw
        if not t >= 0.0:  # also NaN
            t = 0.0
        elif t > nb - 1:
            t = nb - 1
        b = int(t)
        lo = bk[boff + b]
        hi = bk[boff + b + 1] + 1
        # the buckets' edges are rounded: widen to an exact bracket tf[0, lo] <= xq < tf[0, hi]
        while lo > off and tf[0, lo] > xq:
            lo -= 1
        while hi < off + n + 1 and tf[0, hi] <= xq:
            hi += 1
        while hi - lo > 1:
            mid = (lo + hi) >> 1
            if tf[0, mid] <= xq:
                lo = mid
            else:
                hi = mid
        i = lo
        ia[j, c] = i
    k = i - off - 1
    if k < 0:
        k = 0
    elif k > n - 2:
        k = n - 2
    k += off + 1
    s = tf[2, k]
    return tf[1, k] + s * (xq - tf[0, k]), s


@_inline
def _table(tab: int, tf: Any, bk: Any, fa: Any, ia: Any, j: int, c: int, xq: float) -> tuple[float, float]:
    """:func:`_lookup` of the lane's table number ``tab`` (T_NODE … T_PV)."""
    return _lookup(
        tf, bk, ia[j, I_T_OFF + tab], ia[j, I_T_N + tab], ia[j, I_T_B + tab], fa[j, F_T_X0 + tab],
        fa[j, F_T_IW + tab], ia[j, I_T_NB + tab], ia, j, c, c, xq,
    )  # fmt: skip


@_inline
def _node(tf: Any, bk: Any, fa: Any, ia: Any, j: int, c: int, c2: int, xq: float) -> tuple[float, float]:
    """:func:`_lookup` of the node table ``H(q)`` at query site ``c``, the interval of site ``c2`` its second
    hint (the rotor's three queries of a step lie close together: the predictor's, the corrector's,
    the final speed's)."""
    tab = T_NODE
    return _lookup(
        tf, bk, ia[j, I_T_OFF + tab], ia[j, I_T_N + tab], ia[j, I_T_B + tab], fa[j, F_T_X0 + tab],
        fa[j, F_T_IW + tab], ia[j, I_T_NB + tab], ia, j, c, c2, xq,
    )  # fmt: skip


@_inline
def _valve(
    tab: int, tf: Any, bk: Any, fa: Any, ia: Any, j: int, c: int, q: float,
    q_max: float, dp_max: float, slope0: float,
) -> tuple[float, float]:  # fmt: skip
    """``ValveAssembly.drop_and_slope(q)``: drop [Pa] and slope of a check valve with its port at flow q."""
    if q <= 0.0:
        return 0.0, slope0
    if q > q_max:
        r = q / q_max
        return dp_max * r * r, 2.0 * dp_max * r / q_max
    return _table(tab, tf, bk, fa, ia, j, c, q)


@_inline
def _pressure(fa: Any, j: int, v_gas: float) -> float:
    """``Accumulator.pressure``: Eq. 2.10, P = P0·(V0/V)^γ = c/V^γ (V floored at 1e-3·V0) [Pa]."""
    v0 = 1e-3 * fa[j, F_ACC_V0]
    v = v_gas if v_gas > v0 else v0
    return fa[j, F_ACC_C] / v ** fa[j, F_ACC_G]


@_jit
def _cdivr(z: complex, r: float) -> complex:
    """z / r for a real r, part by part: what CPython's complex / float gives for finite values
    (the complex algorithm with a zero imaginary part), without its branches and third division."""
    return complex(z.real / r, z.imag / r)


@_jit
def _csqrt(z: complex) -> complex:
    """Principal square root by the algorithm of ``cmath.sqrt`` (scaled by 1/8 against overflow)."""
    x = z.real
    y = z.imag
    if x == 0.0 and y == 0.0:
        return complex(0.0, y)
    ax = abs(x) / 8.0
    ay = abs(y) / 8.0
    # hypot(ax, ay) as sqrt(ax² + ay²) (a rounding apart; the 1/8 scaling keeps the squares in range)
    s = 2.0 * math.sqrt(ax + math.sqrt(ax * ax + ay * ay))
    d = abs(y) / (2.0 * s)
    if x >= 0.0:
        return complex(s, math.copysign(d, y))
    return complex(d, math.copysign(s, y))


@_inline
def _cabs(z: complex) -> float:
    """|z| as sqrt(re² + im²): within a rounding of ``abs`` (``hypot``), for the currents' amplitudes."""
    return math.sqrt(z.real * z.real + z.imag * z.imag)


@_inline
def _cexp2(z1: complex, z2: complex) -> tuple[complex, float, complex, float]:
    """``cmath.exp`` of z1 and z2 as numba computes it (e^x·(cos y + j sin y)) with their moduli
    e^x; for finite arguments in one straight run (each cos/sin pair becomes one ``sincos``)."""
    x1 = z1.real
    y1 = z1.imag
    x2 = z2.real
    y2 = z2.imag
    if math.isfinite(x1) and math.isfinite(y1) and math.isfinite(x2) and math.isfinite(y2):
        c1 = math.cos(y1)
        s1 = math.sin(y1)
        c2 = math.cos(y2)
        s2 = math.sin(y2)
        r1 = math.exp(x1)
        r2 = math.exp(x2)
        return complex(r1 * c1, r1 * s1), r1, complex(r2 * c2, r2 * s2), r2
    return cmath.exp(z1), math.exp(x1), cmath.exp(z2), math.exp(x2)


# ---------------------------------------------------------------------------------- Hall estimator
@_jit
def _hold(s: float, w: float, n: int, alpha: float, bL: float) -> tuple[float, float]:
    """The 50 Hz filter over n samples of constant raw speed w: s_n = w + (s − w)·β^n and
    Σ s_i = n·w + (s − w)·β(1 − β^n)/α (β = 1 − α) → (end state, sum); ``bL`` = β^n =
    exp(n·ln β), tabulated per step length (the number ``HallEstimator._hold`` computes)."""
    d = s - w
    return w + d * bL, n * w + d * (1.0 - bL) * (1.0 - alpha) / alpha


@_inline
def _no_edge(j: int, s: float, n: int, fa: Any, ia: Any, tf: Any) -> tuple[float, float]:
    """``HallEstimator._no_edge``: n samples without an edge → (filter state, Σ of the states).

    The captured speed is held while count·T·Ω <= the edge angle, then the estimate decays as
    E/(count·T) (in chunks at their midpoint value) down to the minimum speed, and is zero
    after the timeout.
    """
    alpha = fa[j, F_H_ALPHA]
    bt = ia[j, I_BT_OFF]
    ept = fa[j, F_H_EPT]
    w_min = fa[j, F_H_WMIN]
    t_out = ia[j, I_H_TOUT]
    c0 = ia[j, J_H_COUNT]
    c1 = c0 + n
    ia[j, J_H_COUNT] = c1
    P = fa[j, S_H_P]
    if not (ia[j, J_H_EDGES] > 1 and P > 0.0):
        w = P if P >= w_min else 0.0
        fa[j, S_H_RAW] = w
        return _hold(s, w, n, alpha, tf[0, bt + n])
    total = 0.0
    q = ept / P
    c_h = t_out if q >= t_out else math.floor(q)
    lim = (ia[j, J_H_K] + 1) * _SECTOR
    if c0 < c_h:
        nh = (c1 if c1 < c_h else c_h) - c0
        w = P if P >= w_min else 0.0
        s, tot = _hold(s, w, nh, alpha, tf[0, bt + nh])
        total += tot
        a = fa[j, S_H_ANG] + ia[j, I_PP] * P * fa[j, F_H_T] * nh
        fa[j, S_H_ANG] = a if a < lim else lim
        fa[j, S_H_RAW] = w
        c0 += nh
    if c0 < c1:
        # past the expected edge the angle waits at the next edge
        fa[j, S_H_ANG] = lim
    c_d = c1
    if t_out < c_d:
        c_d = t_out
    if ia[j, I_H_CMIN_INF] == 0 and ia[j, I_H_CMIN] < c_d:
        c_d = ia[j, I_H_CMIN]
    while c0 < c_d:
        width = c0 >> 3
        if width < 4:
            width = 4
        if c0 + width > c_d:
            width = c_d - c0
        w = ept / (c0 + 0.5 * (width + 1))
        s, tot = _hold(s, w, width, alpha, tf[0, bt + width])
        total += tot
        fa[j, S_H_RAW] = w
        c0 += width
    if c0 < c1:
        if c1 > t_out:
            fa[j, S_H_P] = 0.0
        s, tot = _hold(s, 0.0, c1 - c0, alpha, tf[0, bt + c1 - c0])
        total += tot
        fa[j, S_H_RAW] = 0.0
    return s, total


@_inline
def _hall_advance(j: int, theta0: float, dtheta: float, n: int, fa: Any, ia: Any, tf: Any) -> float:
    """``HallEstimator.advance``: n samples at θ_e = θ0 + m·dθ by events → mean filtered speed.

    Jumps from Hall edge to Hall edge (the edge sample from the linear angle); at an edge the
    speed captured is (edges · 60°/p)·f_sw/count (Eq. 5.22) and the angle the edge angle plus
    the rotation since the edge (Eq. 5.23); between edges :func:`_no_edge`.
    """
    S = _SECTOR
    k = ia[j, J_H_K]
    s = fa[j, S_H_S]
    P = fa[j, S_H_P]
    c1 = ia[j, J_H_COUNT] + n
    alpha = fa[j, F_H_ALPHA]
    ept = fa[j, F_H_EPT]
    lim = (k + 1) * S
    if (
        (dtheta <= 0.0 or theta0 + (n - 1) * dtheta < lim)
        and ia[j, J_H_EDGES] > 1
        and P >= fa[j, F_H_WMIN]
        and c1 * P <= ept
        and c1 <= ia[j, I_H_TOUT]
    ):
        # the common step: no edge, the captured speed held throughout
        ia[j, J_H_COUNT] = c1
        bL = fa[j, F_H_BLN]  # exp(n·ln β), computed once per step length
        d = s - P
        fa[j, S_H_S] = P + d * bL
        fa[j, S_H_RAW] = P
        a = fa[j, S_H_ANG] + ia[j, I_PP] * P * fa[j, F_H_T] * n
        fa[j, S_H_ANG] = a if a < lim else lim
        fa[j, S_H_THP] = theta0 + (n - 1) * dtheta
        return P + d * (1.0 - bL) * (1.0 - alpha) / (alpha * n)
    total = 0.0
    m = 0
    while m < n:
        # first sample at or past the next sector boundary
        if dtheta > 0.0:
            mef = ((k + 1) * S - theta0) / dtheta
            if mef > n:
                mef = float(n)
            elif mef < -1.0:
                mef = -1.0
            me = math.ceil(mef)
            if me < m:
                me = m
            if me < n and math.floor((theta0 + me * dtheta) / S) <= k:
                me += 1
        else:
            me = n
        last = me if me < n else n
        if last > m:
            s, tot = _no_edge(j, s, last - m, fa, ia, tf)
            total += tot
        if me >= n:
            break
        kk = math.floor((theta0 + me * dtheta) / S)
        count = ia[j, J_H_COUNT] + 1
        if ia[j, J_H_EDGES] > 0:
            # Eq. 5.22: Omega = theta f_sw / count
            fa[j, S_H_P] = (kk - k) * ept / count
        ia[j, J_H_EDGES] += 1
        ia[j, J_H_K] = k = kk
        ia[j, J_H_COUNT] = 0
        w = fa[j, S_H_P]
        # edge capture: the rotation since the edge at the captured speed
        ang = k * S
        th = theta0 + me * dtheta
        th_prev = theta0 + (me - 1) * dtheta if me > 0 else fa[j, S_H_THP]
        if ia[j, J_H_EDGES] > 1 and th > th_prev:
            f = (th - k * S) / (th - th_prev)
            ang += ia[j, I_PP] * w * (f if f < 1.0 else 1.0) * fa[j, F_H_T]
        fa[j, S_H_ANG] = ang
        if w < fa[j, F_H_WMIN]:
            w = 0.0
        fa[j, S_H_RAW] = w
        s += alpha * (w - s)
        total += s
        m = me + 1
    fa[j, S_H_S] = s
    fa[j, S_H_THP] = theta0 + (n - 1) * dtheta
    return total / n


# ---------------------------------------------------------------------------------- drive
@_jit
def _linear1(i0: complex, i_ss: complex, lam: complex, h: float) -> tuple[complex, complex, complex, float, complex]:
    """``Drive._linear1``: L di/dt = −Z (i − i_ss) exactly over h from i0 (λ = −Z/L) →
    (i(h), mean i, i(h/2), mean |i|², (e^{λh} − 1)/(λh))."""
    d = i0 - i_ss
    eh = cmath.exp(0.5 * lam * h)
    e = eh * eh
    mu = lam * h
    ph = 1.0 + 0.5 * mu if abs(mu) < 1e-6 else (e - 1.0) / mu
    r = 2.0 * lam.real * h
    psi2 = 1.0 + 0.5 * r if abs(r) < 1e-6 else (math.exp(r) - 1.0) / r
    a_ss = abs(i_ss)
    a_d = abs(d)
    mean_i2 = a_ss * a_ss + 2.0 * (i_ss.conjugate() * d * ph).real + a_d * a_d * psi2
    return i_ss + d * e, i_ss + d * ph, i_ss + d * eh, mean_i2, ph


@_inline
def _reference(j: int, wf: float, zs: float, zu: float, fa: Any, ia: Any) -> tuple[float, float, bool, float, float]:
    """``reference_current`` of the non-linear laws → (i_d, i_q, limited, di_d/dΩ, di_q/dΩ).

    Short circuit: the zero vector, i = j K_e Ω/(R_t + j p Ω L) (slope by a difference);
    skyhook F = c_sky|ż_s| where it resists the stroke, groundhook F = c_gnd|ż_u|, both floored
    at c·|v_rel|, i_q = F τ/K_t; the magnitude limited to I_max.
    """
    w = wf if wf > 0.0 else 0.0
    i_d = 0.0
    i_q = 0.0
    dd = 0.0
    dq = 0.0
    law = ia[j, I_LAW]
    if law == 6:
        R_t = fa[j, F_R_NOM] + fa[j, F_R_C]
        pp = ia[j, I_PP]
        L = fa[j, F_L]
        K_e = fa[j, F_K_E]
        X = pp * w * L
        den = R_t * R_t + X * X
        E = K_e * w
        i_d, i_q = E * X / den, E * R_t / den
        h = 1e-3 * (w + 1.0)
        X2 = pp * (w + h) * L
        den2 = R_t * R_t + X2 * X2
        E2 = K_e * (w + h)
        dd, dq = (E2 * X2 / den2 - i_d) / h, (E2 * R_t / den2 - i_q) / h
    else:
        v_rel = zs - zu
        floor = fa[j, F_LAW_COEF] * abs(v_rel)
        if law == 3:
            F = fa[j, F_LAW_SKY] * abs(zs) if zs * v_rel > 0.0 else 0.0
        else:
            F = fa[j, F_LAW_GND] * abs(zu) if -zu * v_rel > 0.0 else 0.0
        F = F if F > floor else floor
        i_q = F * fa[j, F_TAU] / fa[j, F_K_T]
    I_max = fa[j, F_I_MAX]
    mag2 = i_d * i_d + i_q * i_q
    if mag2 > I_max * I_max:
        s = I_max / math.sqrt(mag2)
        return i_d * s, i_q * s, True, 0.0, 0.0
    return i_d, i_q, False, dd, dq


@_inline
def _drive(j: int, w: float, h: float, bridge: bool, zs: float, zu: float, fa: Any, ia: Any, tf: Any) -> bool:
    """``FastDrive._step_impl`` at speed w over h into the scratch row; True: the diode bridge conducts
    (the caller steps it on the lane's own drive, ``Drive._diode``).

    The Hall estimate by events over the step's PWM samples; with the bridge on, the averaged
    FOC loop in closed form: the two-state complex-linear system di/dt = ((jE − Z i) + u)/L,
    u = K_p (i_ref − i) + x, dx/dt = K_i (i_ref − i), its two eigenvalues, the exact step
    means of i, u and |i|²; on the voltage limit the terminal voltage held on the limit
    (one-state system, anti-windup); with it off the shunt stage (v = R_ext i) or the diodes.
    """
    L = fa[j, F_L]
    K_e = fa[j, F_K_E]
    pp = ia[j, I_PP]
    w_e = pp * w
    E = K_e * w
    jE = 1j * E
    n_s = ia[j, I_N_S]
    wf_avg = _hall_advance(j, fa[j, S_THETA], pp * w * h / n_s, n_s, fa, ia, tf)
    fa[j, C_WF_END] = fa[j, S_H_S]
    # slope of the step-mean estimate: the 50 Hz filter's share of a speed change within the step
    dwf = (1.0 - fa[j, F_PHIF]) if w >= fa[j, F_W_MIN] else 0.0
    i0 = complex(fa[j, S_I_RE], fa[j, S_I_IM])
    fa[j, C_W_E] = w_e
    fa[j, C_E] = E
    fa[j, C_I0_RE] = i0.real
    fa[j, C_I0_IM] = i0.imag
    vl = False
    cl = False
    ir = 0j
    u_avg = 0j
    u_ref = 0j
    p_sw = 0.0
    p_ctrl = 0.0
    p_load = 0.0
    stage = ia[j, I_STAGE]
    if stage == 0 and bridge:
        k_lin = fa[j, F_K_LIN]
        I_max = fa[j, F_I_MAX]
        if k_lin >= 0.0:
            i_qr = k_lin * wf_avg
            if i_qr > I_max:
                ir = complex(0.0, I_max)
                cl = True
                dir_dw = 0j
            else:
                ir = complex(0.0, i_qr)
                dir_dw = complex(0.0, k_lin * dwf)
        else:
            i_dr, i_qr, cl, dd, dq = _reference(j, wf_avg, zs, zu, fa, ia)
            ir = complex(i_dr, i_qr)
            dir_dw = complex(dd, dq) * dwf
        R_c = fa[j, F_R_C]
        R_t = fa[j, S_R] + R_c
        Z = complex(R_t, w_e * L)
        u_ss = jE - Z * ir
        K_p = fa[j, F_K_P]
        K_i = fa[j, F_K_I]
        x_ss = -u_ss
        if ia[j, J_CTRL_ACTIVE] == 0:
            # bumpless start: the integrator holds the present current (x = −v − K_p e)
            x0 = -(jE - Z * i0) - K_p * (ir - i0)
        else:
            x0 = complex(fa[j, S_INTEG_RE], fa[j, S_INTEG_IM])
        ia[j, J_CTRL_ACTIVE] = 1
        V_lim = fa[j, F_V_LIM]
        # |u_ss| <= V_lim on the squares (no hypot on the common path)
        if u_ss.real * u_ss.real + u_ss.imag * u_ss.imag <= V_lim * V_lim:
            a11 = _cdivr(-(Z + K_p), L)
            a12 = fa[j, F_INV_L]  # 1/L
            a21 = -K_i
            disc = _csqrt(a11 * a11 - fa[j, F_KI4_L])  # 4 K_i/L
            l1 = 0.5 * (a11 + disc)
            l2 = 0.5 * (a11 - disc)
            dl = l1 - l2
            d0 = i0 - ir
            d1 = x0 - x_ss
            g0 = a11 * d0 + a12 * d1
            g1 = a21 * d0
            # one complex division for the six quotients by λ₁ − λ₂ (a rounding apart)
            inv_dl = 1.0 / dl
            al1 = (g0 - l2 * d0) * inv_dl
            al2 = -(g0 - l1 * d0) * inv_dl
            be1 = (g1 - l2 * d1) * inv_dl
            be2 = -(g1 - l1 * d1) * inv_dl
            e1h, m1, e2h, m2 = _cexp2(0.5 * l1 * h, 0.5 * l2 * h)
            e1 = e1h * e1h
            e2 = e2h * e2h
            ph1 = (e1 - 1.0) / (l1 * h)
            ph2 = (e2 - 1.0) / (l2 * h)
            i1 = ir + al1 * e1 + al2 * e2
            x1 = x_ss + be1 * e1 + be2 * e2
            i_mid = ir + al1 * e1h + al2 * e2h
            i_avg = ir + al1 * ph1 + al2 * ph2
            x_avg = x_ss + be1 * ph1 + be2 * ph2
            # exact mean of |i|^2 over the step; e^{2 Re(λ) h} = |e^{λh/2}|⁴ (a few roundings apart)
            r1 = 2.0 * l1.real * h
            r2 = 2.0 * l2.real * h
            m1 *= m1
            m2 *= m2
            m12 = (l1 + l2.conjugate()) * h
            a1r, a1i, a2r, a2i = al1.real, al1.imag, al2.real, al2.imag
            mean_i2 = (
                ir.real * ir.real
                + ir.imag * ir.imag
                + 2.0 * (ir.conjugate() * (i_avg - ir)).real
                + (a1r * a1r + a1i * a1i) * (m1 * m1 - 1.0) / r1
                + (a2r * a2r + a2i * a2i) * (m2 * m2 - 1.0) / r2
                + 2.0 * (al1 * al2.conjugate() * ((e1 * e2.conjugate() - 1.0) / m12)).real
            )
            u_avg = -(K_p * (ir - i_avg) + x_avg)
            u_ref = u_avg
            integ = x1
            # slope: d avg_i / dOmega = (1 - M_avg) d s_ss / dOmega (A held)
            dd0 = dir_dw
            dd1 = Z * dir_dw + 1j * pp * L * ir - 1j * K_e
            gg0 = a11 * dd0 + a12 * dd1
            di_avg = dir_dw - ((gg0 - l2 * dd0) * inv_dl * ph1 - (gg0 - l1 * dd0) * inv_dl * ph2)
        else:
            vl = True
            u = u_ss * (V_lim / abs(u_ss))
            i_ss = (jE - u) / Z
            i1, i_avg, i_mid, mean_i2, m_avg = _linear1(i0, i_ss, _cdivr(-Z, L), h)
            u_avg = u
            u_ref = u_ss
            # anti-windup: the integrator held on the limit
            integ = -u - K_p * (ir - i1)
            di_avg = (1.0 - m_avg) * (1j * K_e / Z)
        fa[j, S_INTEG_RE] = integ.real
        fa[j, S_INTEG_IM] = integ.imag
        a0, am, a1 = _cabs(i0), _cabs(i_mid), _cabs(i1)
        mean_abs = (a0 + 4.0 * am + a1) / 6.0
        i_pk = max(a0, am, a1)
        p_cond = 1.5 * R_c * mean_i2
        p_sw = fa[j, F_K_SW] * mean_abs
        p_ctrl = fa[j, F_P_CTRL]
    else:
        ia[j, J_CTRL_ACTIVE] = 0
        if stage == 2:
            # Eq. 2.2-2.3: v = R_ext i
            load_R = fa[j, F_LOAD_R]
            Z = complex(fa[j, S_R] + load_R, w_e * L)
            i_ss = jE / Z
            i1, i_avg, i_mid, mean_i2, m_avg = _linear1(i0, i_ss, _cdivr(-Z, L), h)
            u_avg = load_R * i_avg
            p_load = 1.5 * load_R * mean_i2
            p_cond = 0.0
            di_avg = (1.0 - m_avg) * (1j * K_e / Z)
            i_pk = max(_cabs(i0), _cabs(i_mid), _cabs(i1))
        else:
            if stage == 0:
                # the inverter's control electronics stay supplied with the bridge off
                p_ctrl = fa[j, F_P_CTRL]
            fa[j, C_P_CTRL] = p_ctrl
            fa[j, C_P_SW] = 0.0
            fa[j, C_VL] = 0.0
            fa[j, C_CL] = 0.0
            fa[j, C_IR_RE] = 0.0
            fa[j, C_IR_IM] = 0.0
            fa[j, C_UREF_RE] = 0.0
            fa[j, C_UREF_IM] = 0.0
            if not (i0 == 0j and E <= fa[j, F_V_0]):
                return True
            # no current and the back-EMF below the diodes' voltage: they block (Drive._diode's first exit)
            i1 = 0j
            i_avg = 0j
            mean_i2 = 0.0
            di_avg = 0j
            i_pk = 0.0
            p_cond = 0.0
    fa[j, C_I1_RE] = i1.real
    fa[j, C_I1_IM] = i1.imag
    fa[j, C_IAVG_RE] = i_avg.real
    fa[j, C_IAVG_IM] = i_avg.imag
    fa[j, C_MI2] = mean_i2
    fa[j, C_UAVG_RE] = u_avg.real
    fa[j, C_UAVG_IM] = u_avg.imag
    fa[j, C_UREF_RE] = u_ref.real
    fa[j, C_UREF_IM] = u_ref.imag
    fa[j, C_IR_RE] = ir.real
    fa[j, C_IR_IM] = ir.imag
    fa[j, C_DIA_RE] = di_avg.real
    fa[j, C_DIA_IM] = di_avg.imag
    fa[j, C_P_COND] = p_cond
    fa[j, C_P_SW] = p_sw
    fa[j, C_P_CTRL] = p_ctrl
    fa[j, C_P_LOAD] = p_load
    fa[j, C_I_PK] = i_pk
    fa[j, C_VL] = 1.0 if vl else 0.0
    fa[j, C_CL] = 1.0 if cl else 0.0
    return False


# ---------------------------------------------------------------------------------- corner
@_inline
def _lane_first(
    j: int, v: float, dt: float, zs: float, zu: float, fa: Any, ia: Any, tf: Any, bk: Any, snap: int
) -> bool:  # fmt: skip
    """``Corner._advance`` up to the drive: the cylinder (``Corner._cylinder``), the accumulator at the
    step midpoint and the rotor predictor, then :func:`_drive` at the predicted speed. True: the lane
    waits for its diode bridge.

    The accumulator pressure at the step start and the predictor's tanh(Ω_0/ω_s) depend on the state
    only: ``SAVE`` keeps them in the scratch row, ``RESTORE``/``RESTORE_REPLY`` (the same state,
    restored) reuse them."""
    p_vap = fa[j, F_P_VAP]
    A_p = fa[j, F_A_P]
    A_r = fa[j, F_A_R]
    A_a = fa[j, F_A_A]
    v_cav = fa[j, S_V_CAV]
    if snap >= RESTORE:
        p_a0 = fa[j, C_PA0]
    else:
        p_a0 = _pressure(fa, j, fa[j, S_V_GAS])
        if snap == SAVE:
            fa[j, C_PA0] = p_a0
    # Corner._cylinder: phase-averaged cylinder over the step, cavitation aware
    if v >= 0.0:
        d = A_p * v
        q_max = _table(T_REFILL, tf, bk, fa, ia, j, H_REFILL, p_a0 - p_vap)[0] if p_a0 > p_vap else 0.0
        dp_bv, s_bv = _valve(
            T_BV, tf, bk, fa, ia, j, H_BV, d, fa[j, F_BV_QMAX], fa[j, F_BV_DPMAX],
            fa[j, F_BV_SLOPE0],
        )  # fmt: skip
        q_in = A_a * v
        f_n = 1.0
        f_void = 0.0
        if v_cav <= 0.0 and d <= q_max:
            # normal rebound: the compression chamber refilled through the base valve
            pc_x = p_a0 - dp_bv
            q_b = d
            loss = d * dp_bv
            dv_cav = 0.0
            s_val = A_p * A_p * s_bv
        else:
            rate = d - q_max  # growth of the void [m³/s]
            f_cav = 1.0
            if rate < 0.0 and v_cav + rate * dt < 0.0:
                f_cav = v_cav / (-rate * dt)
            pc_x = f_cav * p_vap + (1.0 - f_cav) * (p_a0 - dp_bv)
            q_b = f_cav * q_max + (1.0 - f_cav) * d
            loss = f_cav * q_max * (p_a0 - p_vap) + (1.0 - f_cav) * d * dp_bv
            dv_cav = f_cav * rate * dt
            s_val = (1.0 - f_cav) * A_p**2 * s_bv
    else:
        u = -v
        if v_cav > 0.0:
            q_max = _table(T_REFILL, tf, bk, fa, ia, j, H_REFILL, p_a0 - p_vap)[0] if p_a0 > p_vap else 0.0
            rate = -(A_r * u + q_max)
            f_cav = min(1.0, v_cav / (-rate * dt))
        else:
            f_cav = 0.0
            q_max = 0.0
            rate = 0.0
        d = A_p * u
        dp_pv, s_pv = _valve(
            T_PV, tf, bk, fa, ia, j, H_PV, d, fa[j, F_PV_QMAX], fa[j, F_PV_DPMAX],
            fa[j, F_PV_SLOPE0],
        )  # fmt: skip
        f_n = 1.0 - f_cav
        # pc here is the valve drop above P_r for the normal part (completed after the rotor)
        q_in = f_n * A_r * u
        pc_x = dp_pv
        f_void = f_cav
        q_b = f_cav * q_max
        loss = f_n * d * dp_pv + f_cav * q_max * (p_a0 - p_vap)
        dv_cav = f_cav * rate * dt
        s_val = f_n * A_p**2 * s_pv
    # accumulator at the step midpoint (the reservoir gains q_in, loses the base refill q_b)
    p_a = _pressure(fa, j, fa[j, S_V_GAS] + 0.5 * (q_b - q_in) * dt)
    fa[j, C_Q_IN] = q_in
    fa[j, C_F_N] = f_n
    fa[j, C_PC_X] = pc_x
    fa[j, C_F_VOID] = f_void
    fa[j, C_Q_B] = q_b
    fa[j, C_LOSS_V] = loss
    fa[j, C_DV_CAV] = dv_cav
    fa[j, C_S_VAL] = s_val
    fa[j, C_P_A] = p_a
    # Corner._rotor_fast, predictor: one Newton iteration from Ω_0 with the drive torque linearised
    # about its last evaluation, ΔP_g = H(q_in − V_g·Ω); T_loss = T_st·tanh(Ω/ω_s) + c_m·Ω + c_2·Ω|Ω|
    V_g = fa[j, F_V_G]
    a = fa[j, F_A_ROT]  # 2 J/dt
    t_st = fa[j, F_T_ST]
    w_s = fa[j, F_W_S]
    c_m = fa[j, F_C_M]
    c_2 = fa[j, F_C_2]
    omega0 = fa[j, S_OMEGA]
    wm = omega0
    dp, dH = _node(tf, bk, fa, ia, j, H_NODE0, H_NODE2, q_in - V_g * wm)
    if snap >= RESTORE:
        th = fa[j, C_TH0]
    else:
        th = math.tanh(wm / w_s)
        if snap == SAVE:
            fa[j, C_TH0] = th
    g = -V_g * dp + fa[j, S_T_PRED] + t_st * th + c_m * wm + c_2 * wm * wm
    dg = a + fa[j, F_VG2] * dH + fa[j, S_K_PRED] + fa[j, F_TST_WS] * (1.0 - th * th) + c_m + 2.0 * c_2 * wm
    wm -= g / dg
    if wm < 0.0:
        wm = 0.0
    fa[j, C_WM] = wm
    fa[j, C_OMEGA0] = omega0
    return _drive(j, wm, dt, ia[j, J_SM] == 2, zs, zu, fa, ia, tf)


@_inline
def _lane_second(
    j: int, x: float, v: float, v_exc: float, dt: float, fa: Any, ia: Any, tf: Any, bk: Any, of: Any, ob: Any,
    oi: Any, lean: bool,
) -> bool:  # fmt: skip
    """The rest of ``Corner._advance`` after the drive: ``Drive._finish``, the rotor corrector, the node
    loss split, pressures and force, volumes, powers, energies, efficiencies and the thermal
    accumulators; the outputs of the lane. True: the lane's thermal step is due.

    ``lean``: the state as always, of the outputs only the step means of force, damper and DC power
    and the step number (the other float and bool columns keep what they held)."""
    h = dt
    w = fa[j, C_WM]
    omega0 = fa[j, C_OMEGA0]
    L = fa[j, F_L]
    K_e = fa[j, F_K_E]
    pp = ia[j, I_PP]
    i0 = complex(fa[j, C_I0_RE], fa[j, C_I0_IM])
    i1 = complex(fa[j, C_I1_RE], fa[j, C_I1_IM])
    i_avg_re = fa[j, C_IAVG_RE]
    i_avg_im = fa[j, C_IAVG_IM]
    mean_i2 = fa[j, C_MI2]
    p_cond = fa[j, C_P_COND]
    p_sw = fa[j, C_P_SW]
    p_ctrl = fa[j, C_P_CTRL]
    p_load = fa[j, C_P_LOAD]
    # Drive._finish: advance the angle (rewound by whole turns past 1e6 rad, the estimator with it)
    fa[j, S_I_RE] = i1.real
    fa[j, S_I_IM] = i1.imag
    theta = fa[j, S_THETA] + pp * w * h
    if theta > 1e6:
        turns = math.floor(theta / _TWO_PI)
        theta -= turns * _TWO_PI
        ia[j, J_H_K] -= 6 * turns
        fa[j, S_H_ANG] -= turns * _TWO_PI
        fa[j, S_H_THP] -= turns * _TWO_PI
    fa[j, S_THETA] = theta
    # T_m = 3/2 K_e i_q, P_cu = 3/2 R mean|i|², the terminal power by the balance of the exact solution
    t_m = 1.5 * K_e * i_avg_im
    k_m = 1.5 * K_e * fa[j, C_DIA_IM]
    p_em_d = t_m * w
    p_cu = 1.5 * fa[j, S_R] * mean_i2
    e_l0 = 0.75 * L * (i0.real**2 + i0.imag**2)
    e_l1 = 0.75 * L * (i1.real**2 + i1.imag**2)
    p_mag = (e_l1 - e_l0) / h
    p_term = p_em_d - p_cu - p_mag
    stage = ia[j, I_STAGE]
    if stage == 2:
        p_load = p_term  # = 3/2 R_ext mean|i|^2
        p_dc = 0.0
    elif stage == 1:
        p_load = p_term - p_cond
        p_dc = 0.0
    else:
        p_dc = p_term - p_cond - p_sw - (p_ctrl if ia[j, I_CTRL_BUS] != 0 else 0.0)
    V_dc = fa[j, F_V_DC]
    # Corner._rotor_fast, corrector: the drive's torque over the step (one Newton iteration)
    V_g = fa[j, F_V_G]
    a = fa[j, F_A_ROT]  # 2 J/dt
    t_st = fa[j, F_T_ST]
    w_s = fa[j, F_W_S]
    c_m = fa[j, F_C_M]
    c_2 = fa[j, F_C_2]
    q_in = fa[j, C_Q_IN]
    wm = w
    dp, dH_c = _node(tf, bk, fa, ia, j, H_NODE1, H_NODE0, q_in - V_g * wm)
    th = math.tanh(wm / w_s)
    g = a * (wm - omega0) - V_g * dp + t_m + t_st * th + c_m * wm + c_2 * wm * abs(wm)
    dg = a + fa[j, F_VG2] * dH_c + fa[j, F_TST_WS] * (1.0 - th * th) + c_m + 2.0 * c_2 * abs(wm) + k_m
    wm -= g / dg
    omega1 = 2.0 * wm - omega0
    dp, dH = _node(tf, bk, fa, ia, j, H_NODE2, H_NODE1, q_in - V_g * wm)
    if omega1 < 0.0:
        # the rotor stops within the step: Coulomb friction holds it (pump turns one way)
        omega1 = 0.0
        wm = 0.5 * omega0
        dp, dH = _node(tf, bk, fa, ia, j, H_NODE2, H_NODE1, q_in - V_g * wm)
        t_loss = V_g * dp - t_m + a * omega0 * 0.5 if wm > 0.0 else 0.0
    else:
        # the loss torque that closes the discrete rotor balance
        t_loss = V_g * dp - t_m - a * (wm - omega0)
    fa[j, S_T_PRED] = t_m
    fa[j, S_K_PRED] = k_m
    # dΩ_m/dq_in with the final Ω_m's node slope in numerator and denominator (Corner._rotor_fast)
    slope_omega = V_g * dH / (dg + fa[j, F_VG2] * (dH - dH_c))
    omega_m = wm
    dp_g = dp
    p_mech = V_g * dp * wm
    l_node = (q_in - V_g * wm) * dp
    l_torque = t_loss * wm
    fa[j, S_OMEGA] = omega1
    p_a = fa[j, C_P_A]
    p_h = p_a + dp_g
    A_a = fa[j, F_A_A]
    A_p = fa[j, F_A_P]
    A_r = fa[j, F_A_R]
    p_vap = fa[j, F_P_VAP]
    f_n = fa[j, C_F_N]
    f_void = fa[j, C_F_VOID]
    pc_x = fa[j, C_PC_X]
    # cylinder pressures and force (absolute, then relative to the static gas force)
    if v >= 0.0:
        p_r = p_h
        p_c = pc_x
        slope = A_a * A_a * dH * (1.0 - V_g * slope_omega) + fa[j, C_S_VAL]
    else:
        p_r = f_n * p_h + f_void * p_vap
        p_c = f_n * (p_h + pc_x) + f_void * p_vap
        slope = f_n * A_r * A_r * dH * (1.0 - V_g * slope_omega) + fa[j, C_S_VAL]
    f_rep = p_r * A_a - p_c * A_p + _P_ATM * A_r - fa[j, F_F_STATIC]
    # Eq. 2.14 with the sign smoothed
    f_vs = fa[j, F_F_VS]
    thf = math.tanh(v / f_vs)
    f_fric = fa[j, F_F_C] * v + fa[j, F_F_ST] * thf
    slope += fa[j, F_F_C] + fa[j, F_FST_FVS] * (1.0 - thf * thf)
    force = f_rep + f_fric
    # volumes
    dv_cav = fa[j, C_DV_CAV]
    v_cav = fa[j, S_V_CAV] + dv_cav
    v_cav = v_cav if v_cav > CAVITY_RESIDUE_M3 else 0.0
    fa[j, S_V_CAV] = v_cav
    vg = fa[j, S_V_GAS] + (fa[j, C_Q_B] - q_in) * dt
    fa[j, S_V_GAS] = vg
    s_int = fa[j, S_STROKE_INT] + v * dt
    fa[j, S_STROKE_INT] = s_int
    # powers (step means)
    p_damper = force * v
    p_hyd = dp_g * q_in
    p_fric = f_fric * v
    p_em = t_m * omega_m
    loss_el = p_cu + p_cond + p_sw + p_load + (p_ctrl if ia[j, I_CTRL_FROM_BUS] != 0 else 0.0)
    loss_valves = fa[j, C_LOSS_V]
    losses = loss_valves + p_fric + l_node + l_torque + loss_el
    # energies
    e_mech = fa[j, S_E_MECH] + p_damper * dt
    e_hyd = fa[j, S_E_HYD] + p_hyd * dt
    e_dc = fa[j, S_E_DC] + p_dc * dt
    e_loss = fa[j, S_E_LOSS] + losses * dt
    e_load = fa[j, S_E_LOAD] + p_load * dt
    fa[j, S_E_MECH] = e_mech
    fa[j, S_E_HYD] = e_hyd
    fa[j, S_E_DC] = e_dc
    fa[j, S_E_LOSS] = e_loss
    fa[j, S_E_LOAD] = e_load
    k = ia[j, J_K] + 1
    ia[j, J_K] = k
    # thermal: mean losses over thermal_update_s
    acc0 = fa[j, S_TH_ACC0] + dt
    fa[j, S_TH_ACC0] = acc0
    fa[j, S_TH_ACC1] += (p_cu + fa[j, F_TH_K0] * omega_m + fa[j, F_TH_K1] * omega_m * omega_m) * dt
    fa[j, S_TH_ACC2] += fa[j, F_TH_K2] * omega_m * omega_m * dt
    oi[j, OI_STEP] = k
    if lean:
        # the correction of the batched loop: the coupled reply reads these (coupled_reply), the rest is
        # what only the outputs need (the node loss split, the stored energy, the efficiencies)
        of[j, O_FORCE_MEAN] = force
        of[j, O_P_DAMPER] = p_damper
        of[j, O_P_DC] = p_dc
        return acc0 >= fa[j, F_TH_UPD]
    # split of the pump-inlet node loss (leakage / relief / freewheel) at the mean ΔP_g
    q_rv = 0.0
    if dp_g > fa[j, F_RV_DP]:
        # relief valve: the area law of Fig. 2.4, Eq. 2.11-2.13
        if dp_g <= fa[j, F_RV_CRACK]:
            area = fa[j, F_RV_LEAK]
        elif dp_g >= fa[j, F_RV_FULL]:
            area = fa[j, F_RV_OPEN]
        else:
            area = fa[j, F_RV_LEAK] + fa[j, F_RV_SLOPE] * (dp_g - fa[j, F_RV_CRACK])
        if area > 0.0:
            cd = fa[j, F_RV_CD]
            d_h = math.sqrt(4.0 * area / math.pi)
            dp_cr = fa[j, F_RV_RHO] / 2.0 * (fa[j, F_RV_RE_NU] / (cd * d_h)) ** 2
            q_rv = cd * area * fa[j, F_RV_S2R] * dp_g / (dp_g * dp_g + dp_cr * dp_cr) ** 0.25
    q_fw = 0.0
    if dp_g < 0.0 and -dp_g > 0.0:
        q_fw = _table(T_FW, tf, bk, fa, ia, j, H_FW, -dp_g)[0]
    l_rv = q_rv * dp_g
    l_fw = -q_fw * dp_g
    l_leak = l_node - l_rv - l_fw
    if dp_g > 1.0 or dp_g < -1.0:
        q_leak = l_leak / dp_g
    else:
        q_leak = fa[j, F_LEAK_A] * dp_g + fa[j, F_LEAK_B] * dp_g * abs(dp_g)
    e_stored = 0.5 * fa[j, F_J] * omega1 * omega1 - fa[j, F_E_KIN] + e_l1 - fa[j, F_E_MAG0] + fa[j, F_E_OIL]
    # Accumulator.stored_work: −∫(P − P_atm) dV from V0, P·V^γ = const (Eq. 2.10)
    g1 = 1.0 - fa[j, F_ACC_G]
    w_gas = -fa[j, F_ACC_C] * (vg**g1 - fa[j, F_ACC_V0G1]) / g1
    e_stored += (
        (w_gas + _P_ATM * (vg - fa[j, F_ACC_V0]))
        - fa[j, F_E_GAS0]
        + (fa[j, F_ACC_P0] - _P_ATM) * A_r * s_int
        + (_P_ATM - p_vap) * v_cav
    )
    residual = e_mech - e_dc - e_loss - e_stored
    # efficiencies (Eq. 2.16-2.19)
    q_g = V_g * omega_m + q_leak
    t_h = V_g * dp_g
    pq = dp_g * q_g
    of[j, O_DT] = dt
    of[j, O_STROKE] = x
    of[j, O_STROKE_V] = v_exc
    # the reply: the step's force linearised about the excitation's velocity, F̄ + s·(v_k − v̄)
    of[j, O_FORCE] = force + slope * (v_exc - v)
    of[j, O_SLOPE] = slope
    of[j, O_F_FRIC] = f_fric
    of[j, O_P_R] = p_r
    of[j, O_P_C] = p_c
    of[j, O_P_A] = p_a
    of[j, O_DP_G] = dp_g
    of[j, O_Q_G] = q_g
    of[j, O_Q_LEAK] = q_leak
    of[j, O_V_GAS] = vg
    ob[j, OB_CAV] = v_cav > 0.0 or f_void > 0.0 or dv_cav > CAVITY_RESIDUE_M3 or p_r < p_vap
    ob[j, OB_RELIEF] = q_rv > 0.0
    ob[j, OB_OVERRUN] = dp_g < 0.0 and omega_m > 0.0
    ob[j, OB_REGEN] = p_term >= -1e-9 * (abs(p_em_d) + 1.0)
    ob[j, OB_VL] = fa[j, C_VL] != 0.0
    ob[j, OB_CL] = fa[j, C_CL] != 0.0
    of[j, O_OMEGA] = omega1
    of[j, O_SPEED_EST] = fa[j, C_WF_END]
    of[j, O_THETA] = theta % _TWO_PI
    of[j, O_T_H] = t_h
    of[j, O_T_M] = t_m
    of[j, O_T_LOSS] = t_loss
    of[j, O_I_D] = i_avg_re
    of[j, O_I_Q] = i_avg_im
    of[j, O_I_D_REF] = fa[j, C_IR_RE]
    of[j, O_I_Q_REF] = fa[j, C_IR_IM]
    of[j, O_V_D] = fa[j, C_UAVG_RE]
    of[j, O_V_Q] = fa[j, C_UAVG_IM]
    of[j, O_V_D_REF] = fa[j, C_UREF_RE]
    of[j, O_V_Q_REF] = fa[j, C_UREF_IM]
    of[j, O_V_DC] = V_dc
    of[j, O_I_DC] = p_dc / V_dc
    of[j, O_P_DAMPER] = p_damper
    of[j, O_P_HYD] = p_hyd
    of[j, O_P_MECH] = p_mech
    of[j, O_P_EM] = p_em
    of[j, O_P_DC] = p_dc
    of[j, O_L_VALVES] = loss_valves
    of[j, O_L_FRIC] = p_fric
    of[j, O_L_LEAK] = l_leak
    of[j, O_L_TORQUE] = l_torque
    of[j, O_P_CU] = p_cu
    of[j, O_P_COND] = p_cond
    of[j, O_P_SW] = p_sw
    of[j, O_P_CTRL] = p_ctrl
    of[j, O_P_LOAD] = p_load
    of[j, O_ETA_V] = V_g * omega_m / q_g if q_g > 1e-9 else _NAN
    of[j, O_ETA_HM] = t_m / t_h if t_h > 1e-6 else _NAN
    of[j, O_ETA_E] = p_dc / p_em if p_em > 1e-6 else _NAN
    of[j, O_ETA_T] = p_dc / pq if pq > 1e-6 else _NAN
    of[j, O_E_DAMPER] = e_mech
    of[j, O_E_DC] = e_dc
    of[j, O_E_LOSS] = e_loss
    of[j, O_E_LOAD] = e_load
    of[j, O_Q_RV] = q_rv
    of[j, O_Q_FW] = q_fw
    of[j, O_V_CAV] = v_cav
    of[j, O_L_RV] = l_rv
    of[j, O_L_FW] = l_fw
    of[j, O_E_MECH] = e_mech
    of[j, O_E_STORED] = e_stored
    of[j, O_RESIDUAL] = residual
    of[j, O_E_HYD] = e_hyd
    of[j, O_FORCE_MEAN] = force
    of[j, O_V_MEAN] = v
    return acc0 >= fa[j, F_TH_UPD]


@_inline
def _lane_sm(j: int, fa: Any, ia: Any, meas: Any, of: Any, ob: Any, oi: Any) -> None:
    """The measured conditions of Table 5.1 and the FAULT transition (S3 on any), the fault flags
    (measured, cavitation, relief valve open) and the temperatures of the lane."""
    t_w = fa[j, S_T_W]
    t_mag = fa[j, S_T_MAG]
    oc = abs(fa[j, C_I_PK]) > fa[j, F_I_TRIP]
    ot = t_w > fa[j, F_TW_TRIP] or t_mag > fa[j, F_TM_TRIP]
    ov = fa[j, F_V_DC] > fa[j, F_V_TRIP]
    meas[j, 0] = oc
    meas[j, 1] = ot
    meas[j, 2] = ov
    flags = 0
    if oc or ot or ov:
        ia[j, J_SM] = 3
        flags = (1 if oc else 0) | (2 if ot else 0) | (4 if ov else 0)
    if ob[j, OB_CAV]:
        flags |= _CAV_BIT
    if ob[j, OB_RELIEF]:
        flags |= _OVP_BIT
    oi[j, OI_FLAGS] = flags
    oi[j, OI_STATE] = ia[j, J_SM]
    of[j, O_T_W] = t_w
    of[j, O_T_MAG] = t_mag
    of[j, O_T_HOUSE] = fa[j, S_T_HOUSE]


#: what :func:`run_lanes` does
STEP, FINISH, STATE_MACHINE = 0, 1, 2


@_jit
def run_lanes(
    mode: int, lanes: Any, x: Any, v: Any, v_exc: Any, zs: Any, zu: Any, dt: float, fa: Any, ia: Any, tf: Any,
    bk: Any, meas: Any, of: Any, ob: Any, oi: Any,
    need: Any, due: Any, snap: int, sf: Any, si: Any,
) -> tuple[int, int]:  # fmt: skip
    """The kernel: ``STEP`` one step of every lane (``x``: stroke, ``v``: step-mean and ``v_exc``:
    excitation stroke velocity, ``zs``/``zu``: body and hub velocities of the semi-active laws;
    ``lanes`` unused); ``FINISH`` the rest of the step of ``lanes`` (their diode bridge's averages
    in ``sc``); ``STATE_MACHINE`` :func:`_lane_sm` of ``lanes`` (after their thermal step).
    Returns (lanes waiting for their diode bridge, lanes whose thermal step is due).

    ``snap`` (``STEP`` only): ``SAVE`` copies each lane's state into its rows of ``sf``/``si``
    (``(B, NSF)``, ``(B, NSI)``) before stepping it, ``RESTORE`` copies them back first (the coupling
    correction's snapshot, taken while the lane's row is in the cache); ``RESTORE_REPLY`` restores as
    ``RESTORE`` and writes of the outputs only what :func:`coupled_reply` reads of a correction (also in
    ``FINISH``: the lanes' rest of that step).

    One function with every helper inlined (``inline="always"``), for LLVM to optimise as a whole.
    """
    n_need = 0
    n_due = 0
    lean = snap == RESTORE_REPLY
    n = x.shape[0] if mode == STEP else lanes.shape[0]
    for q in range(n):
        j = q if mode == STEP else lanes[q]
        if mode == STATE_MACHINE:
            _lane_sm(j, fa, ia, meas, of, ob, oi)
            continue
        if mode == STEP:
            if snap == SAVE:
                for c in range(NSF):
                    sf[j, c] = fa[j, NPF + c]
                for c in range(NSI):
                    si[j, c] = ia[j, NPI + c]
            elif snap >= RESTORE:
                for c in range(NSF):
                    fa[j, NPF + c] = sf[j, c]
                for c in range(NSI):
                    ia[j, NPI + c] = si[j, c]
            if _lane_first(j, v[j], dt, zs[j], zu[j], fa, ia, tf, bk, snap):
                need[j] = True
                n_need += 1
                continue
            need[j] = False
        d = _lane_second(j, x[j], v[j], v_exc[j], dt, fa, ia, tf, bk, of, ob, oi, lean)
        due[j] = d
        if d:
            n_due += 1
        else:
            _lane_sm(j, fa, ia, meas, of, ob, oi)
    return n_need, n_due


# ---------------------------------------------------------------------------------- coupling reply
@_jit
def coupled_reply(
    out: Any, trial: Any, fixed: Any, vbar: Any, dt: float, force: Any, slope: Any, p_damper: Any, p_dc: Any
) -> None:  # fmt: skip
    """``CoupledReply`` of every lane from the float output rows (``of``) of the step just taken
    (``out``), of the step before as first integrated (``trial``) and as corrected with the realised
    mean velocity ``vbar`` (``fixed``): the force with the impulse defect
    ε = F̄_fixed − (F_trial + s_trial·(v̄ − v_trial)), the slope, and the damper and DC powers with the
    energy corrections ΔE/dt, ΔE = (P_fixed − P_trial)·dt (``CouplingCorrector``'s operations, in order)."""
    for j in range(out.shape[0]):
        eps = fixed[j, O_FORCE_MEAN] - (trial[j, O_FORCE] + trial[j, O_SLOPE] * (vbar[j] - trial[j, O_STROKE_V]))
        d_pd = (fixed[j, O_P_DAMPER] - trial[j, O_P_DAMPER]) * dt
        d_pdc = (fixed[j, O_P_DC] - trial[j, O_P_DC]) * dt
        force[j] = out[j, O_FORCE] + eps
        slope[j] = out[j, O_SLOPE]
        p_damper[j] = out[j, O_P_DAMPER] + d_pd / dt
        p_dc[j] = out[j, O_P_DC] + d_pdc / dt


# ---------------------------------------------------------------------------------- vehicle
@_jit
def vehicle_excitation(
    x: Any, fN: Any, r: Any, lanes: Any, Cpos: Any, acc_q: Any, acc_F: Any, acc_T: Any, hub_map: Any,
    body_map: Any, delta0: Any, k_u: Any, wk: Any,
    stroke: Any, stroke_v: Any, a_body: Any, a_hub: Any, z_hub: Any, road: Any,
) -> None:  # fmt: skip
    """``LinearVehicle.corner_kinematics`` of every car g (state ``x[g]``, force ``fN[g]``, road ``r[g]``)
    into the lane arrays (car g's corner c is lane ``lanes[g·m + c]``): stroke and its velocity
    (G q, G q̇), body and hub accelerations (the rows of q̈), hub height, road height."""
    G, m = r.shape
    nd = Cpos.shape[0]
    for g in range(G):
        # q̈ = q·acc_q + F·acc_F + (k_u·max(δ0 + r − z_u, 0) − k_u·δ0)·acc_T   (M q̈ = −K q − Gᵀ F + Hᵀ F_tyre)
        for i in range(nd):
            wk[i] = 0.0
        for k in range(nd):
            qk = x[g, k]
            for i in range(nd):
                wk[i] += qk * acc_q[k, i]
        for c in range(m):
            ln = lanes[g * m + c]
            s = 0.0
            sv = 0.0
            zh = 0.0
            for k in range(nd):
                s += x[g, k] * Cpos[k, c]
                sv += x[g, nd + k] * Cpos[k, c]
                zh += x[g, k] * Cpos[k, 2 * m + c]
            defl = delta0[c] + r[g, c] - zh
            tyre = k_u[c] * (defl if defl > 0.0 else 0.0)
            td = tyre - k_u[c] * delta0[c]
            f = fN[g, c]
            for i in range(nd):
                wk[i] += f * acc_F[c, i] + td * acc_T[c, i]
            stroke[ln] = s
            stroke_v[ln] = sv
            z_hub[ln] = zh
            road[ln] = r[g, c]
        for c in range(m):
            ln = lanes[g * m + c]
            ah = 0.0
            ab = 0.0
            for i in range(nd):
                ah += wk[i] * hub_map[c, i]
                ab += wk[i] * body_map[c, i]
            a_hub[ln] = ah
            a_body[ln] = ab


@_jit
def vehicle_advance(
    x: Any, fN: Any, r0: Any, r1: Any, lanes: Any, force: Any, slope: Any, dt: float, S3: Any, c_ref: Any,
    delta0: Any, Phi_T: Any, Gr0_T: Any, Gr1_T: Any, gamma_R: Any, gamma_air: Any, Nm: Any, N_diag: Any,
    N_diagonal: Any, wk: Any,
) -> int:  # fmt: skip
    """``LinearVehicle.advance`` of every car g in place (``x[g]``, ``fN[g]``), its damper force and
    slope ``force``/``slope`` from the lane arrays; returns the cars with a tyre out of contact."""
    G, m = r0.shape
    n = x.shape[1]
    full = (1 << m) - 1
    # scratch: y (3m) | x_free (n) | rhs (m) | R (m) | A (m·m) | d (m) | b (m)
    oy, ox, orh, oR, oA, od = 0, 3 * m, 3 * m + n, 4 * m + n, 5 * m + n, 5 * m + n + m * m
    n_air = 0
    for g in range(G):
        # [stroke, stroke velocity, z_u] = x·S3 at step k
        for c in range(3 * m):
            acc = 0.0
            for i in range(n):
                acc += x[g, i] * S3[i, c]
            wk[oy + c] = acc
        # contact over the step if the tyre is compressed at its start: pattern Σ contact_c·2^c
        code = 0
        for c in range(m):
            if (delta0[c] + r0[g, c] - wk[oy + 2 * m + c]) > 0.0:
                code |= 1 << c
        if code != full:
            n_air += 1
        # x_free = Φ x_k + Γ_r0 r_k + Γ_r1 r_{k+1} (+ Γ_air out of contact)
        for jj in range(n):
            acc = 0.0
            for i in range(n):
                acc += x[g, i] * Phi_T[code, i, jj]
            a2 = 0.0
            for c in range(m):
                a2 += r0[g, c] * Gr0_T[code, c, jj]
            a3 = 0.0
            for c in range(m):
                a3 += r1[g, c] * Gr1_T[code, c, jj]
            v = acc + a2 + a3
            if code != full:
                v = v + gamma_air[code, jj]
            wk[ox + jj] = v
        # R = b + d·(v̄ − v_k), v̄ = v̄_free + R·N, b = F − c_ref·v_k, d = dF/dv − c_ref
        #   →  R·(I − N·diag(d)) = b + d·(v̄_free − v_k)
        for c in range(m):
            ln = lanes[g * m + c]
            v0 = wk[oy + m + c]
            b = force[ln] - c_ref[c] * v0
            d = slope[ln] - c_ref[c]
            acc = 0.0
            for i in range(n):
                acc += wk[ox + i] * S3[i, c]
            vbar_free = (acc - wk[oy + c]) / dt
            wk[orh + c] = b + d * (vbar_free - v0)
            wk[od + c] = d
        if N_diagonal[code]:
            # decoupled corners: scalar solves
            for c in range(m):
                wk[oR + c] = wk[orh + c] / (1.0 - wk[od + c] * N_diag[code, c])
        else:
            # (I − N·diag(d))ᵀ R = rhs by Gaussian elimination with partial pivoting
            for i in range(m):
                for jj in range(m):
                    wk[oA + i * m + jj] = (1.0 if i == jj else 0.0) - Nm[code, jj, i] * wk[od + i]
                wk[oR + i] = wk[orh + i]
            for p in range(m):
                piv = p
                big = abs(wk[oA + p * m + p])
                for i in range(p + 1, m):
                    a = abs(wk[oA + i * m + p])
                    if a > big:
                        big = a
                        piv = i
                if piv != p:
                    for jj in range(m):
                        t = wk[oA + p * m + jj]
                        wk[oA + p * m + jj] = wk[oA + piv * m + jj]
                        wk[oA + piv * m + jj] = t
                    t = wk[oR + p]
                    wk[oR + p] = wk[oR + piv]
                    wk[oR + piv] = t
                for i in range(p + 1, m):
                    f = wk[oA + i * m + p] / wk[oA + p * m + p]
                    if f != 0.0:
                        for jj in range(p + 1, m):
                            wk[oA + i * m + jj] -= f * wk[oA + p * m + jj]
                        wk[oR + i] -= f * wk[oR + p]
            for i in range(m - 1, -1, -1):
                acc = wk[oR + i]
                for jj in range(i + 1, m):
                    acc -= wk[oA + i * m + jj] * wk[oR + jj]
                wk[oR + i] = acc / wk[oA + i * m + i]
        # x_{k+1} = x_free + R·Γ_R; the force acting at the end of the step: c_ref·v_{k+1} + R
        for jj in range(n):
            acc = 0.0
            for c in range(m):
                acc += wk[oR + c] * gamma_R[code, c, jj]
            x[g, jj] = wk[ox + jj] + acc
        for c in range(m):
            acc = 0.0
            for i in range(n):
                acc += x[g, i] * S3[i, m + c]
            fN[g, c] = c_ref[c] * acc + wk[oR + c]
    return n_air


# ---------------------------------------------------------------------------------- battery
@_jit
def battery_step(
    power_in: Any, dt: float, soc: Any, energy: Any, full: Any, V_nom: Any, span: Any, R: Any, aux: Any,
    full_soc: Any, resume_soc: Any, q_As: Any,
) -> None:  # fmt: skip
    """``Battery.step`` of every variant in place (SOC, energy taken in, the full flag with its
    hysteresis): the equations of :mod:`regen_suspension.physics.battery`, in the same order."""
    for j in range(power_in.shape[0]):
        P = power_in[j] - aux[j]
        if soc[j] >= 1.0 and P > 0.0:
            P = 0.0
        # V_oc = V_nom + span·(SOC − 0.5)
        V_oc = V_nom[j] + span[j] * (soc[j] - 0.5)
        r = R[j]
        if r > 0.0:
            # P = (V_oc + R·I)·I  →  I = (−V_oc + sqrt(V_oc² + 4·R·P)) / (2R)
            disc = V_oc * V_oc + 4.0 * r * P
            if disc < 0.0:
                disc = 0.0
            current = (-V_oc + math.sqrt(disc)) / (2.0 * r)
        else:
            current = P / V_oc
        # dSOC/dt = I / Q, clipped to [0, 1]
        s = soc[j] + current * dt / q_As[j]
        if s < 0.0:
            s = 0.0
        if s > 1.0:
            s = 1.0
        soc[j] = s
        energy[j] = energy[j] + P * dt
        if s >= full_soc[j]:
            full[j] = True
        elif s <= resume_soc[j]:
            full[j] = False


def _check() -> None:
    for names, n in ((PF_NAMES, NPF), (SF_NAMES, NSF), (SC_NAMES, NSC), (OUT_FLOAT, NOF)):
        assert len(set(names)) == n
    assert np.dtype(np.float64).itemsize == 8


_check()
