"""Hydraulics of the EHA corner: twin-tube rectifier, valves, orifices, accumulator, gerotor losses.

Thesis §2.2.1 (Eq. 2.7–2.15, Fig. 2.3–2.5), §3 (gerotor, Table 3.2) and §6.1.2
(loss model, Eq. 6.9–6.10). Everything here is plain-float scalar code: the
components precompute their constants (and, where an inverse is needed, a
monotonic table) when they are built, never per step.

Components
----------
:class:`Orifice`
    Eq. 2.11–2.13, ``Q = C_d·A·sqrt(2/ρ)·ΔP / (ΔP² + ΔP_cr²)^(1/4)`` with the
    laminar/turbulent transition at ``ΔP_cr = ρ/2·(Re_cr·ν/(C_d·d_h))²``.
:class:`CheckValve`
    An orifice whose area grows linearly from the leakage area ``A_v0`` at the
    cracking pressure ``ΔP_v0`` to ``A_v1`` at ``ΔP_v1`` (Fig. 2.4). The same law
    with a high cracking pressure is the pressure-relief valve.
:class:`ValveAssembly`
    A check valve in series with its port orifice (the piston and base valves
    of the twin tube); ``pressure_drop(Q)`` is tabulated.
:class:`Accumulator`
    Polytropic gas ``P·V^γ = P0·V0^γ`` (Eq. 2.10), with the stored work.
:func:`chamber_pressure_rate`
    Eq. 2.9, ``dP/dt = β/V·ΣQ``.
:func:`piston_friction`
    Eq. 2.14, ``F_f = c_p·v + F_st·sign(v)`` (sign smoothed over ``v_s``).
:class:`GerotorPump`
    Ideal transformer ``T = V_g·ΔP``, ``Q = V_g·Ω`` (Eq. 2.7–2.8) plus the
    calibrated losses: internal leakage ``Q_leak(ΔP)`` (piecewise, the change near
    19 bar of Fig. 6.4/6.6) and torque loss ``T_loss(Ω) = T_st·sign(Ω) + c_m·Ω + c_2·Ω²``
    (Eq. 2.6 with a quadratic term); optional flow ripple from the pulsation index.
:class:`TwinTubeCircuit`
    The rectifying circuit of one corner: geometry, the two valve assemblies,
    the relief valve, the freewheel (overrun) path and the pump-inlet node
    characteristic ``ΔP_g = H(q)`` that the fast corner uses.

Conventions: pressures absolute in Pa unless called a drop (``dp``), flows in
m³/s, the pump pressure ``ΔP_g`` is inlet minus outlet (outlet = reservoir).
"""

from __future__ import annotations

import bisect
import functools
import itertools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import Any

__all__ = [
    "CAVITY_RESIDUE_M3",
    "P_ATM_PA",
    "Accumulator",
    "CheckValve",
    "CircuitParams",
    "GerotorPump",
    "MonotoneTable",
    "OilProperties",
    "Orifice",
    "PumpLossParams",
    "TwinTubeCircuit",
    "ValveAssembly",
    "ValveParams",
    "chamber_pressure_rate",
    "check_param",
    "make_table",
    "piston_friction",
]

P_ATM_PA = 101325.0  # standard atmosphere [Pa]
#: a cavity volume at or below this is a rounding residue of the refill balance, not a cavity [m³]
#: (a cube of 0.1 mm; road cavities are ~1e-7 m³): the corner keeps 0 and raises no CAVITATION
CAVITY_RESIDUE_M3 = 1e-15


def check_param(
    name: str,
    value: float,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
) -> float:
    """Return ``float(value)`` or raise ``ValueError`` naming ``name`` when NaN/inf/out of range."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: not a number ({value!r})") from None
    if not math.isfinite(v):
        raise ValueError(f"{name}: must be finite, got {v}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise ValueError(f"{name}: must be {'>' if lo_open else '>='} {lo}, got {v}")
    if hi is not None and v > hi:
        raise ValueError(f"{name}: must be <= {hi}, got {v}")
    return v


# --------------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------------
class MonotoneTable:
    """Piecewise-linear ``y(x)`` on sorted knots with linear extrapolation; O(log n) lookup.

    Parameters
    ----------
    x, y
        Knots, ``x`` strictly increasing, shape ``(n,)`` with ``n >= 2``.
    """

    __slots__ = ("_n", "_s", "_x", "_y")

    def __init__(self, x: list[float], y: list[float]) -> None:
        if len(x) != len(y) or len(x) < 2:
            raise ValueError("table: x and y need the same length >= 2")
        for a, b in itertools.pairwise(x):
            if not b > a:
                raise ValueError("table: x must be strictly increasing")
        self._x = list(x)
        self._y = list(y)
        self._s = [(y[i + 1] - y[i]) / (x[i + 1] - x[i]) for i in range(len(x) - 1)]
        self._n = len(x)

    def __call__(self, xq: float) -> float:
        i = bisect.bisect_right(self._x, xq) - 1
        if i < 0:
            i = 0
        elif i > self._n - 2:
            i = self._n - 2
        return self._y[i] + self._s[i] * (xq - self._x[i])

    def eval_slope(self, xq: float) -> tuple[float, float]:
        """Value and slope dy/dx at ``xq``."""
        i = bisect.bisect_right(self._x, xq) - 1
        if i < 0:
            i = 0
        elif i > self._n - 2:
            i = self._n - 2
        s = self._s[i]
        return self._y[i] + s * (xq - self._x[i]), s

    @property
    def x(self) -> list[float]:
        return list(self._x)

    @property
    def y(self) -> list[float]:
        return list(self._y)


def _strictly_increasing(x: list[float], y: list[float]) -> tuple[list[float], list[float]]:
    """Drop knots that do not increase ``x`` (for inverting non-strict monotone samples)."""
    xo, yo = [x[0]], [y[0]]
    for a, b in zip(x[1:], y[1:], strict=False):
        if a > xo[-1] + 1e-300 and a - xo[-1] > 1e-15 * max(1.0, abs(a)):
            xo.append(a)
            yo.append(b)
    return xo, yo


# --------------------------------------------------------------------------------------------
# Fluid
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class OilProperties:
    """Hydraulic oil (thesis Table 3.2).

    Attributes
    ----------
    density_kgpm3
        ρ [kg/m³] (836).
    bulk_modulus_Pa
        β [Pa] (2.15e9).
    kinematic_viscosity_m2ps
        ν [m²/s] (22.7 cSt = 22.7e-6 at 300 K).
    vapour_pressure_Pa
        Absolute pressure at which a chamber cavitates (gas release) [Pa].
    critical_reynolds
        Re_cr of the orifice transition (Eq. 2.12).
    """

    density_kgpm3: float = 836.0
    bulk_modulus_Pa: float = 2.15e9
    kinematic_viscosity_m2ps: float = 22.7e-6
    vapour_pressure_Pa: float = 5000.0
    critical_reynolds: float = 1000.0

    def __post_init__(self) -> None:
        check_param("oil.density_kgpm3", self.density_kgpm3, lo=100.0, hi=3000.0)
        check_param("oil.bulk_modulus_Pa", self.bulk_modulus_Pa, lo=1e6, hi=1e11)
        check_param("oil.kinematic_viscosity_m2ps", self.kinematic_viscosity_m2ps, lo=1e-8, hi=1e-2, lo_open=True)
        check_param("oil.vapour_pressure_Pa", self.vapour_pressure_Pa, lo=0.0, hi=P_ATM_PA)
        check_param("oil.critical_reynolds", self.critical_reynolds, lo=1.0, hi=1e5)


def chamber_pressure_rate(bulk_modulus_Pa: float, volume_m3: float, net_inflow_m3ps: float) -> float:
    """Eq. 2.9: ``dP/dt = β / V_ch · ΣQ`` [Pa/s]."""
    return bulk_modulus_Pa / volume_m3 * net_inflow_m3ps


def piston_friction(v_mps: float, c_p_Nspm: float, f_st_N: float, v_s_mps: float) -> tuple[float, float]:
    """Eq. 2.14 piston friction and its slope.

    ``F_f = c_p·v + F_st·tanh(v/v_s)`` (the sign function smoothed over ``v_s``).

    Returns
    -------
    (force_N, dforce_dv_Nspm)
        Force resisting the motion (+ resists extension).
    """
    t = math.tanh(v_mps / v_s_mps)
    return c_p_Nspm * v_mps + f_st_N * t, c_p_Nspm + f_st_N / v_s_mps * (1.0 - t * t)


# --------------------------------------------------------------------------------------------
# Orifice and valves
# --------------------------------------------------------------------------------------------
class Orifice:
    """Sharp orifice with laminar/turbulent transition (Eq. 2.11–2.13).

    Parameters
    ----------
    area_m2
        Cross section A_or [m²] (> 0).
    oil
        Fluid properties.
    discharge_coefficient
        C_d (0, 1].
    name
        Used in error messages.
    """

    def __init__(
        self, area_m2: float, oil: OilProperties, discharge_coefficient: float = 0.7, name: str = "orifice"
    ) -> None:
        self.area_m2 = check_param(f"{name}.area_m2", area_m2, lo=0.0, hi=1e-2, lo_open=True)
        self.cd = check_param(f"{name}.discharge_coefficient", discharge_coefficient, lo=0.0, hi=1.0, lo_open=True)
        self.rho = oil.density_kgpm3
        # Eq. 2.13: hydraulic diameter of a circular section
        self.d_h = math.sqrt(4.0 * self.area_m2 / math.pi)
        # Eq. 2.12: critical pressure drop of the laminar/turbulent transition
        self.dp_cr = self.rho / 2.0 * (oil.critical_reynolds * oil.kinematic_viscosity_m2ps / (self.cd * self.d_h)) ** 2
        self._k = self.cd * self.area_m2 * math.sqrt(2.0 / self.rho)

    def flow(self, dp_Pa: float) -> float:
        """Eq. 2.11: ``Q = C_d·A·sqrt(2/ρ)·ΔP / (ΔP² + ΔP_cr²)^(1/4)`` [m³/s], sign of ``dp``."""
        return self._k * dp_Pa / (dp_Pa * dp_Pa + self.dp_cr * self.dp_cr) ** 0.25

    def pressure_drop(self, q_m3ps: float) -> float:
        """Inverse of :meth:`flow` (closed form): the drop that passes ``q`` [Pa]."""
        if q_m3ps == 0.0:
            return 0.0
        q4 = q_m3ps**4
        k4 = self._k**4
        # Q⁴(ΔP² + ΔP_cr²) = k⁴ΔP⁴ is a quadratic in y = ΔP²
        y = (q4 + math.sqrt(q4 * q4 + 4.0 * k4 * q4 * self.dp_cr**2)) / (2.0 * k4)
        return math.copysign(math.sqrt(y), q_m3ps)

    def laminar_conductance(self) -> float:
        """Limit ``Q/ΔP`` for ``ΔP ≪ ΔP_cr``: ``C_d·A·sqrt(2/ρ)/sqrt(ΔP_cr)`` [m³/(s·Pa)]."""
        return self._k / math.sqrt(self.dp_cr)


@dataclass(frozen=True)
class ValveParams:
    """A check valve (Fig. 2.4) and, optionally, its series port orifice.

    Attributes
    ----------
    leak_area_m2
        A_v0, closed-valve leakage area [m²] (>= 0; 0 means perfectly tight).
    open_area_m2
        A_v1, fully open area [m²] (> leak area).
    cracking_dp_Pa
        ΔP_v0, cracking pressure drop [Pa].
    full_open_dp_Pa
        ΔP_v1, drop at full aperture [Pa] (> cracking).
    discharge_coefficient
        C_d of the valve and of its port.
    port_area_m2
        Series port orifice area [m²]; 0 = no port orifice.
    """

    leak_area_m2: float = 0.0
    open_area_m2: float = 5e-5
    cracking_dp_Pa: float = 1e4
    full_open_dp_Pa: float = 5e4
    discharge_coefficient: float = 0.7
    port_area_m2: float = 0.0

    def validate(self, name: str) -> None:
        """Raise ``ValueError`` naming the bad field."""
        check_param(f"{name}.leak_area_m2", self.leak_area_m2, lo=0.0, hi=1e-2)
        check_param(f"{name}.open_area_m2", self.open_area_m2, lo=0.0, hi=1e-2, lo_open=True)
        if self.open_area_m2 <= self.leak_area_m2:
            raise ValueError(f"{name}.open_area_m2: must exceed leak_area_m2 ({self.leak_area_m2})")
        check_param(f"{name}.cracking_dp_Pa", self.cracking_dp_Pa, lo=0.0, hi=1e8)
        check_param(f"{name}.full_open_dp_Pa", self.full_open_dp_Pa, lo=0.0, hi=1e8, lo_open=True)
        if self.full_open_dp_Pa <= self.cracking_dp_Pa:
            raise ValueError(f"{name}.full_open_dp_Pa: must exceed cracking_dp_Pa ({self.cracking_dp_Pa})")
        check_param(f"{name}.discharge_coefficient", self.discharge_coefficient, lo=0.0, hi=1.0, lo_open=True)
        check_param(f"{name}.port_area_m2", self.port_area_m2, lo=0.0, hi=1e-2)


class CheckValve:
    """Check valve with the linear area law of Fig. 2.4 and Eq. 2.11–2.13 at each aperture.

    ``A_v = A_v0`` for ``ΔP <= ΔP_v0``; linear up to ``A_v1`` at ``ΔP_v1``; ``A_v1`` above.
    Reverse drops see the leakage area only. The pressure-relief valve is this
    law with a cracking drop at the relief setting.
    """

    def __init__(self, params: ValveParams, oil: OilProperties, name: str = "check_valve") -> None:
        params.validate(name)
        self.p = params
        self.name = name
        self.rho = oil.density_kgpm3
        self._re_nu = oil.critical_reynolds * oil.kinematic_viscosity_m2ps
        self._sqrt2rho = math.sqrt(2.0 / self.rho)
        self._slope = (params.open_area_m2 - params.leak_area_m2) / (params.full_open_dp_Pa - params.cracking_dp_Pa)

    def area(self, dp_Pa: float) -> float:
        """Aperture area A_v(ΔP) of Fig. 2.4 [m²]."""
        p = self.p
        if dp_Pa <= p.cracking_dp_Pa:
            return p.leak_area_m2
        if dp_Pa >= p.full_open_dp_Pa:
            return p.open_area_m2
        # Fig. 2.4: linear growth between cracking and full aperture
        return p.leak_area_m2 + self._slope * (dp_Pa - p.cracking_dp_Pa)

    def flow(self, dp_Pa: float) -> float:
        """Flow through the valve for a drop ``dp`` (inlet minus outlet) [m³/s]."""
        a = self.area(dp_Pa)
        if a <= 0.0:
            return 0.0
        cd = self.p.discharge_coefficient
        d_h = math.sqrt(4.0 * a / math.pi)  # Eq. 2.13
        dp_cr = self.rho / 2.0 * (self._re_nu / (cd * d_h)) ** 2  # Eq. 2.12
        # Eq. 2.11
        return cd * a * self._sqrt2rho * dp_Pa / (dp_Pa * dp_Pa + dp_cr * dp_cr) ** 0.25


def _invert_increasing(
    f: Callable[[float], float], y: float, hi: float, iterations: int, cap: float = math.inf
) -> float:
    """``x >= 0`` with ``f(x) = y`` for an increasing ``f`` with ``f(0) <= y``: the bracket [0, hi] doubled
    until ``f(hi) >= y`` (``hi`` itself once it passes ``cap``), then ``iterations`` bisections."""
    lo = 0.0
    while f(hi) < y:
        hi *= 2.0
        if hi > cap:
            return hi
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if f(mid) < y:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _valve_drop(valve: CheckValve, q_m3ps: float) -> float:
    """Drop across ``valve`` that passes ``q >= 0`` (bisection on its flow law) [Pa]."""
    if q_m3ps <= 0.0:
        return 0.0
    return _invert_increasing(valve.flow, q_m3ps, 1e5, 80, cap=1e10)


@functools.lru_cache(maxsize=64)
def _valve_table(params: ValveParams, oil: OilProperties, q_max_m3ps: float, n: int) -> tuple[MonotoneTable, float]:
    """The drop table of a valve assembly (valve + port; knots at Q = q_max·(i/n)², i = 0..n) and its
    last drop [Pa].

    Computed once per (parameters, oil, q_max, n) in a process (≈ 0.1 s of bisections a table, two a
    corner): the other corners of the same design (the rest of a car, a study's variants, the road
    vehicle's fail-safe models, the node processes ``up`` forks from one template) take the same
    immutable table.
    """
    valve = CheckValve(params, oil)
    port = Orifice(params.port_area_m2, oil, params.discharge_coefficient) if params.port_area_m2 > 0.0 else None
    qs = [q_max_m3ps * (i / n) ** 2 for i in range(n + 1)]
    dps = [_valve_drop(valve, q) + (port.pressure_drop(q) if port is not None else 0.0) for q in qs]
    return MonotoneTable(qs, dps), dps[-1]


class ValveAssembly:
    """A check valve in series with its port orifice; ``pressure_drop(Q)`` tabulated for Q >= 0.

    Parameters
    ----------
    params
        Valve and port parameters.
    oil
        Fluid.
    q_max_m3ps
        Largest flow of the table; above it the drop is extrapolated as ``∝ Q²``.
    """

    def __init__(
        self, params: ValveParams, oil: OilProperties, q_max_m3ps: float = 3e-3, name: str = "valve", n: int = 600
    ) -> None:
        self.valve = CheckValve(params, oil, name)
        self.port = (
            Orifice(params.port_area_m2, oil, params.discharge_coefficient, f"{name}.port")
            if (params.port_area_m2 > 0.0)
            else None
        )
        self.name = name
        self.q_max = q_max_m3ps
        self._table, self._dp_max = _valve_table(params, oil, q_max_m3ps, n)

    def valve_drop(self, q_m3ps: float) -> float:
        """Drop across the check valve alone that passes ``q >= 0`` (bisection) [Pa]."""
        return _valve_drop(self.valve, q_m3ps)

    def pressure_drop(self, q_m3ps: float) -> float:
        """Total drop (valve + port) passing ``q >= 0`` [Pa]; 0 for q <= 0."""
        if q_m3ps <= 0.0:
            return 0.0
        if q_m3ps > self.q_max:
            return self._dp_max * (q_m3ps / self.q_max) ** 2
        return self._table(q_m3ps)

    def drop_and_slope(self, q_m3ps: float) -> tuple[float, float]:
        """Drop [Pa] and d(drop)/dQ [Pa·s/m³] at ``q >= 0``."""
        if q_m3ps <= 0.0:
            return 0.0, self._table.eval_slope(0.0)[1]
        if q_m3ps > self.q_max:
            r = q_m3ps / self.q_max
            return self._dp_max * r * r, 2.0 * self._dp_max * r / self.q_max
        return self._table.eval_slope(q_m3ps)

    def max_flow(self, dp_Pa: float) -> float:
        """Flow passed at a total drop ``dp`` (inverse of :meth:`pressure_drop`) [m³/s]."""
        if dp_Pa <= 0.0:
            return 0.0
        return _invert_increasing(self.pressure_drop, dp_Pa, self.q_max, 60)


# --------------------------------------------------------------------------------------------
# Accumulator
# --------------------------------------------------------------------------------------------
class Accumulator:
    """Gas-loaded accumulator, polytropic ``P·V^γ = P0·V0^γ`` (Eq. 2.10).

    Parameters
    ----------
    preload_Pa
        Absolute gas pressure P0 at gas volume V0 [Pa].
    gas_volume_m3
        V0 [m³].
    polytropic_index
        γ in [1, 1.67] (1 isothermal, 1.4 adiabatic N₂).
    """

    def __init__(self, preload_Pa: float, gas_volume_m3: float, polytropic_index: float = 1.4) -> None:
        self.p0 = check_param("accumulator.preload_Pa", preload_Pa, lo=0.0, hi=5e7, lo_open=True)
        self.v0 = check_param("accumulator.gas_volume_m3", gas_volume_m3, lo=0.0, hi=1e-1, lo_open=True)
        self.gamma = check_param("accumulator.polytropic_index", polytropic_index, lo=1.0, hi=1.67)
        self._c = self.p0 * self.v0**self.gamma

    def pressure(self, gas_volume_m3: float) -> float:
        """Eq. 2.10: ``P = P0·(V0/V)^γ`` [Pa]."""
        v = gas_volume_m3 if gas_volume_m3 > 1e-3 * self.v0 else 1e-3 * self.v0
        return self._c / v**self.gamma

    def stored_work(self, gas_volume_m3: float) -> float:
        """Work done on the gas, relative to the atmosphere, from V0 to V: ``-∫(P - P_atm) dV`` [J]."""
        v = gas_volume_m3
        if self.gamma == 1.0:
            w_gas = -self._c * math.log(v / self.v0)
        else:
            w_gas = -self._c * (v ** (1.0 - self.gamma) - self.v0 ** (1.0 - self.gamma)) / (1.0 - self.gamma)
        return w_gas + P_ATM_PA * (v - self.v0)


# --------------------------------------------------------------------------------------------
# Gerotor pump
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PumpLossParams:
    """Calibrated gerotor losses (§6.1.2, Eq. 6.9–6.10, Eq. 2.6).

    Leakage (``ΔP >= 0``; reverse leakage uses the low branch, antisymmetric):
    ``Q_leak = a_low·ΔP`` below ``jump_dp``; above it the gears reach pressure
    balance and the law changes to ``Q_jump - drop + a_high·(ΔP - jump_dp)``,
    kept non-decreasing (a plateau until the new branch catches up), so the
    pump-inlet characteristic stays single-valued.

    An optional quadratic term ``+ b·ΔP·|ΔP|`` (``leak_coeff_quadratic_m3psPa2``) is added
    on every branch (the "suitable polynomials" of §6.1.2; 0 for the prototype).

    Torque loss: ``T_loss = T_st·tanh(Ω/ω_s) + c_m·Ω + c_2·Ω²``.
    """

    leak_coeff_low_m3psPa: float = 1.5e-11
    leak_coeff_high_m3psPa: float = 1.0e-11
    leak_jump_dp_Pa: float = 19e5
    leak_jump_drop_m3ps: float = 0.0
    torque_static_Nm: float = 0.05
    torque_viscous_Nmspr: float = 1e-3
    torque_quadratic_Nms2pr2: float = 0.0
    torque_smoothing_radps: float = 5.0
    leak_coeff_quadratic_m3psPa2: float = 0.0

    def validate(self) -> None:
        """Raise ``ValueError`` naming the bad field."""
        for f in fields(self):
            check_param(f"pump_losses.{f.name}", getattr(self, f.name), lo=0.0)
        check_param("pump_losses.torque_smoothing_radps", self.torque_smoothing_radps, lo=0.0, lo_open=True)
        check_param("pump_losses.leak_coeff_low_m3psPa", self.leak_coeff_low_m3psPa, lo=0.0, hi=1e-8, lo_open=True)
        check_param("pump_losses.leak_coeff_high_m3psPa", self.leak_coeff_high_m3psPa, lo=0.0, hi=1e-8)
        check_param("pump_losses.leak_coeff_quadratic_m3psPa2", self.leak_coeff_quadratic_m3psPa2, lo=0.0, hi=1e-13)


class GerotorPump:
    """Gerotor as a transformer with losses (Eq. 2.7–2.8, 6.9–6.10).

    Parameters
    ----------
    displacement_m3prad
        V_g [m³/rad] (3.6 cm³/rev = 5.7296e-7).
    losses
        Leakage and torque-loss calibration.
    inner_teeth
        N_g (6); the ripple frequency is N_g per revolution.
    pulsation_index
        (Q_max - Q_min)/Q_mean of the displacement (4.36 %), used when ripple is on.
    """

    def __init__(
        self,
        displacement_m3prad: float,
        losses: PumpLossParams,
        inner_teeth: int = 6,
        pulsation_index: float = 0.0436,
    ) -> None:
        self.v_g = check_param("pump.displacement_m3prad", displacement_m3prad, lo=0.0, hi=1e-4, lo_open=True)
        losses.validate()
        self.losses = losses
        self.inner_teeth = int(check_param("pump.inner_teeth", inner_teeth, lo=3, hi=30))
        self.pulsation_index = check_param("pump.pulsation_index", pulsation_index, lo=0.0, hi=0.5)
        lp = losses
        self._a_lo = lp.leak_coeff_low_m3psPa
        self._a_hi = lp.leak_coeff_high_m3psPa
        self._dpj = lp.leak_jump_dp_Pa
        self._qj = self._a_lo * self._dpj
        self._qj_new = max(0.0, self._qj - lp.leak_jump_drop_m3ps)
        self._b = lp.leak_coeff_quadratic_m3psPa2

    def leakage(self, dp_Pa: float) -> tuple[float, float]:
        """Internal leakage ``Q_leak(ΔP)`` [m³/s] (Eq. 6.9, ΔP only) and its slope."""
        b = self._b
        # quadratic term b·ΔP·|ΔP| of the polynomial fit (0 for the prototype)
        qb = b * dp_Pa * abs(dp_Pa)
        sb = 2.0 * b * abs(dp_Pa)
        if dp_Pa <= self._dpj:
            return self._a_lo * dp_Pa + qb, self._a_lo + sb
        # above the jump pressure: new branch after the drop, never below the plateau
        q_new = self._qj_new + self._a_hi * (dp_Pa - self._dpj)
        if q_new >= self._qj:
            return q_new + qb, self._a_hi + sb
        return self._qj + qb, sb

    def torque_loss(self, omega_radps: float) -> tuple[float, float]:
        """``T_loss(Ω) = T_st·tanh(Ω/ω_s) + c_m·Ω + c_2·Ω·|Ω|`` [N·m] and dT/dΩ."""
        lp = self.losses
        t = math.tanh(omega_radps / lp.torque_smoothing_radps)
        a = abs(omega_radps)
        return (
            lp.torque_static_Nm * t
            + lp.torque_viscous_Nmspr * omega_radps
            + lp.torque_quadratic_Nms2pr2 * omega_radps * a,
            lp.torque_static_Nm / lp.torque_smoothing_radps * (1.0 - t * t)
            + lp.torque_viscous_Nmspr
            + 2.0 * lp.torque_quadratic_Nms2pr2 * a,
        )

    def ripple(self, theta_rad: float) -> float:
        """Relative displacement ripple ``(δ/2)·sin(N_g·θ)`` (zero mean, peak-to-peak δ)."""
        return 0.5 * self.pulsation_index * math.sin(self.inner_teeth * theta_rad)


# --------------------------------------------------------------------------------------------
# Circuit
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CircuitParams:
    """Geometry and components of one twin-tube EHA corner (one calibration).

    Attributes (SI units)
    ---------------------
    piston_diameter_m, rod_diameter_m
        35 mm / 24.7 mm (rod area = annulus area = A_p, MODEL.md).
    displacement_m3prad
        Pump V_g.
    oil_volume_m3, manifold_volume_m3
        Cylinder fill (340 cm³) and valve/manifold volume (115 cm³).
    high_side_volume_m3
        Oil volume on the pump-inlet side that the compressible node of the
        detailed mode lumps (rebound chamber + manifold).
    accumulator_preload_Pa
        Gauge gas preload at the static position (6–8 bar, §6.2.1).
    accumulator_gas_volume_m3, polytropic_index
        Gas volume at the static position and γ.
    relief_dp_Pa, relief_full_dp_Pa, relief_area_m2
        Pressure-relief valve across the gerotor (≈ 60 bar, §4.4).
    piston_valve, base_valve
        The rectifying check valves with their port orifices.
    friction_viscous_Nspm, friction_static_N, friction_smoothing_mps
        Eq. 2.14.
    rotor_inertia_kgm2
        J of rotor + gerotor.
    """

    piston_diameter_m: float = 0.035
    rod_diameter_m: float = 0.02475
    displacement_m3prad: float = 3.6e-6 / (2.0 * math.pi)
    oil_volume_m3: float = 340e-6
    manifold_volume_m3: float = 115e-6
    high_side_volume_m3: float = 170e-6
    accumulator_preload_Pa: float = 6e5
    accumulator_gas_volume_m3: float = 150e-6
    polytropic_index: float = 1.4
    relief_dp_Pa: float = 60e5
    relief_full_dp_Pa: float = 65e5
    relief_area_m2: float = 2e-5
    piston_valve: ValveParams = ValveParams()
    base_valve: ValveParams = ValveParams()
    friction_viscous_Nspm: float = 20.0
    friction_static_N: float = 15.0
    friction_smoothing_mps: float = 0.005
    rotor_inertia_kgm2: float = 4e-5
    pump_inner_teeth: int = 6
    pump_pulsation_index: float = 0.0436

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first bad parameter."""
        check_param("piston_diameter_m", self.piston_diameter_m, lo=0.005, hi=0.2)
        check_param("rod_diameter_m", self.rod_diameter_m, lo=0.001, hi=0.2)
        if self.rod_diameter_m >= self.piston_diameter_m:
            raise ValueError("rod_diameter_m: must be smaller than piston_diameter_m")
        check_param("displacement_m3prad", self.displacement_m3prad, lo=0.0, hi=1e-4, lo_open=True)
        check_param("oil_volume_m3", self.oil_volume_m3, lo=0.0, hi=0.1, lo_open=True)
        check_param("manifold_volume_m3", self.manifold_volume_m3, lo=0.0, hi=0.1)
        check_param("high_side_volume_m3", self.high_side_volume_m3, lo=0.0, hi=0.1, lo_open=True)
        check_param("accumulator_preload_Pa", self.accumulator_preload_Pa, lo=0.0, hi=5e7)
        check_param("accumulator_gas_volume_m3", self.accumulator_gas_volume_m3, lo=0.0, hi=0.1, lo_open=True)
        check_param("polytropic_index", self.polytropic_index, lo=1.0, hi=1.67)
        check_param("relief_dp_Pa", self.relief_dp_Pa, lo=1e5, hi=1e8)
        check_param("relief_full_dp_Pa", self.relief_full_dp_Pa, lo=1e5, hi=1e8)
        if self.relief_full_dp_Pa <= self.relief_dp_Pa:
            raise ValueError("relief_full_dp_Pa: must exceed relief_dp_Pa")
        check_param("relief_area_m2", self.relief_area_m2, lo=0.0, hi=1e-2, lo_open=True)
        check_param("friction_viscous_Nspm", self.friction_viscous_Nspm, lo=0.0, hi=1e5)
        check_param("friction_static_N", self.friction_static_N, lo=0.0, hi=1e4)
        check_param("friction_smoothing_mps", self.friction_smoothing_mps, lo=0.0, hi=1.0, lo_open=True)
        check_param("rotor_inertia_kgm2", self.rotor_inertia_kgm2, lo=0.0, hi=1.0, lo_open=True)
        check_param("pump_pulsation_index", self.pump_pulsation_index, lo=0.0, hi=0.5)
        self.piston_valve.validate("piston_valve")
        self.base_valve.validate("base_valve")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], source: str = "corners") -> CircuitParams:
        """Build from a flat mapping of the field names (valves as nested mappings)."""
        kwargs: dict[str, Any] = {}
        names = {f.name for f in fields(cls)}
        for key, value in data.items():
            if key not in names:
                raise ValueError(f"{source}: unknown hydraulic parameter {key!r}")
            if key in ("piston_valve", "base_valve"):
                vnames = {f.name for f in fields(ValveParams)}
                for k in value:
                    if k not in vnames:
                        raise ValueError(f"{source}: {key}.{k}: unknown valve parameter")
                try:
                    kwargs[key] = ValveParams(**{k: float(v) for k, v in value.items()})
                except (TypeError, ValueError):
                    raise ValueError(f"{source}: {key}: valve parameters must be numbers") from None
            elif key == "pump_inner_teeth":
                kwargs[key] = int(value)
            else:
                try:
                    kwargs[key] = float(value)
                except (TypeError, ValueError):
                    raise ValueError(f"{source}: {key}: not a number ({value!r})") from None
        return cls(**kwargs)


class TwinTubeCircuit:
    """The rectifying twin-tube circuit of one corner (Fig. 2.3, 2.5; §2.2.2).

    Rebound (v > 0): the annulus A_ann·v is pushed through the gerotor to the
    reservoir; the compression chamber refills through the base valve.
    Compression (v < 0): the compression-chamber fluid crosses the piston valve,
    the rod-volume excess A_rod·|v| goes through the gerotor. When the rotor
    overruns the delivered flow, the pump inlet falls below the reservoir and
    the freewheel path (base + piston check valves in series, from reservoir to
    pump inlet) feeds it: the rotor coasts on its own losses and the
    electrical torque.

    Pump-inlet node (gerotor inlet, outlet = reservoir). With ``q`` the net
    flow delivered to the node in excess of the displacement flow ``V_g·Ω``:
    ``q(ΔP) = Q_leak(ΔP) + Q_relief(ΔP) − Q_freewheel(−ΔP)``, monotonic; the
    fast (quasi-static) corner uses its inverse ``ΔP_g = H(q)``, precomputed.
    """

    def __init__(self, params: CircuitParams, oil: OilProperties, losses: PumpLossParams) -> None:
        params.validate()
        self.params = params
        self.oil = oil
        self.a_piston = math.pi / 4.0 * params.piston_diameter_m**2
        self.a_rod = math.pi / 4.0 * params.rod_diameter_m**2
        self.a_annulus = self.a_piston - self.a_rod
        self.pump = GerotorPump(
            params.displacement_m3prad, losses, params.pump_inner_teeth, params.pump_pulsation_index
        )
        self.accumulator = Accumulator(
            params.accumulator_preload_Pa + P_ATM_PA, params.accumulator_gas_volume_m3, params.polytropic_index
        )
        q_max = 4.0 * self.a_piston  # 4 m/s piston speed
        self.piston_valve = ValveAssembly(params.piston_valve, oil, q_max, "piston_valve")
        self.base_valve = ValveAssembly(params.base_valve, oil, q_max, "base_valve")
        self.relief = CheckValve(
            ValveParams(0.0, params.relief_area_m2, params.relief_dp_Pa, params.relief_full_dp_Pa, 0.7, 0.0),
            oil,
            "relief_valve",
        )
        # freewheel path: base then piston valve (with ports) in series, reservoir -> pump inlet
        self._freewheel_drop = MonotoneTable(
            *_strictly_increasing(
                [q_max * (i / 400) ** 2 for i in range(401)],
                [
                    self.base_valve.pressure_drop(q_max * (i / 400) ** 2)
                    + self.piston_valve.pressure_drop(q_max * (i / 400) ** 2)
                    for i in range(401)
                ],
            )
        )
        self._freewheel_flow = MonotoneTable(*_strictly_increasing(self._freewheel_drop.y, self._freewheel_drop.x))
        self._build_node_table()

    # -- pump-inlet node ---------------------------------------------------------------------
    def freewheel_flow(self, dp_Pa: float) -> float:
        """Flow of the freewheel path for a drop ``dp`` = reservoir minus pump inlet [m³/s]."""
        if dp_Pa <= 0.0:
            return 0.0
        return self._freewheel_flow(dp_Pa)

    def relief_flow(self, dp_Pa: float) -> float:
        """Relief-valve flow across the gerotor at ``ΔP_g`` [m³/s]."""
        if dp_Pa <= self.params.relief_dp_Pa:
            return 0.0
        return self.relief.flow(dp_Pa)

    def node_excess_flow(self, dp_Pa: float) -> float:
        """``q(ΔP_g) = Q_leak + Q_relief − Q_freewheel`` [m³/s] (monotonic)."""
        return self.pump.leakage(dp_Pa)[0] + self.relief_flow(dp_Pa) - self.freewheel_flow(-dp_Pa)

    def _build_node_table(self) -> None:
        lo = -3.0 * (self.params.base_valve.full_open_dp_Pa + self.params.piston_valve.full_open_dp_Pa) - 2e5
        hi = 1.5 * self.params.relief_full_dp_Pa
        grid: list[float] = []
        # fine near zero and around the leakage jump / relief, uniform elsewhere
        n = 1500
        for i in range(n + 1):
            grid.append(lo + (hi - lo) * i / n)
        grid += [lo * (i / 200) ** 2 for i in range(200)]
        for c in (self.pump.losses.leak_jump_dp_Pa, self.params.relief_dp_Pa):
            grid += [c + 2e4 * (j - 50) / 50 for j in range(101)]
        grid = sorted(set(grid))
        qs = [self.node_excess_flow(g) for g in grid]
        qx, dpy = _strictly_increasing(qs, grid)
        self._node = MonotoneTable(qx, dpy)

    def node_pressure(self, q_m3ps: float) -> tuple[float, float]:
        """``ΔP_g = H(q)`` and ``dH/dq`` [Pa, Pa·s/m³] (quasi-static pump-inlet node)."""
        return self._node.eval_slope(q_m3ps)

    def node_losses(self, dp_Pa: float) -> tuple[float, float, float]:
        """Power lost in leakage, relief and freewheel path at ``ΔP_g`` [W] (each >= 0)."""
        q_leak = self.pump.leakage(dp_Pa)[0]
        return q_leak * dp_Pa, self.relief_flow(dp_Pa) * dp_Pa, self.freewheel_flow(-dp_Pa) * (-dp_Pa)

    def static_rod_force(self) -> float:
        """Gas force on the rod at the static position, + resisting extension [N] (negative)."""
        return -(self.accumulator.p0 - P_ATM_PA) * self.a_rod


def make_table(func: Callable[[float], float], x: list[float]) -> MonotoneTable:
    """Tabulate ``func`` on ``x`` (helper for tests and benches)."""
    return MonotoneTable(list(x), [func(v) for v in x])
