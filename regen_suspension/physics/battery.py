"""The vehicle's 48 V battery (pure): state of charge, terminal voltage and current.

A simple equivalent circuit: open-circuit voltage linear in the state of charge
``SOC`` plus a series resistance. The corners' DC power ``P`` (+ charging) flows
into it; a constant auxiliary load ``P_aux`` draws from it.

``I = P_net / V_t`` with ``V_t = V_oc(SOC) + R_i·I`` (charging current raises the
terminal voltage), solved in closed form; ``dSOC/dt = I / (3600·C)``. When the
battery is full the ECUs switch their corners to the dissipative load (thesis
§2.1.2); :attr:`Battery.full` tells when, with hysteresis so that it does not chatter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Battery", "BatteryParams"]


def _check(name: str, value: float, lo: float, hi: float, lo_open: bool = False) -> float:
    v = float(value)
    if not math.isfinite(v) or v < lo or v > hi or (lo_open and v == lo):
        left = "(" if lo_open else "["
        raise ValueError(f"{name}: must be in {left}{lo:g}, {hi:g}], got {value!r}")
    return v


@dataclass(frozen=True)
class BatteryParams:
    """Battery parameters (all assumed: the thesis only gives the 48 V bus).

    Attributes
    ----------
    nominal_voltage_V
        Open-circuit voltage at 50 % SOC [V].
    voltage_span_V
        OCV rise from 0 to 100 % SOC [V] (``V_oc = V_nom + span·(SOC − 0.5)``).
    capacity_Ah
        Charge capacity [A·h].
    internal_resistance_ohm
        Series resistance R_i [Ω].
    initial_soc
        SOC at start [-] (0..1).
    full_soc, resume_soc
        ``full`` becomes true at ``SOC >= full_soc`` and false again at ``SOC <= resume_soc``.
    auxiliary_load_W
        Constant draw of the 48 V consumers [W] (>= 0).
    """

    nominal_voltage_V: float = 48.0
    voltage_span_V: float = 6.0
    capacity_Ah: float = 10.0
    internal_resistance_ohm: float = 0.05
    initial_soc: float = 0.6
    full_soc: float = 0.98
    resume_soc: float = 0.95
    auxiliary_load_W: float = 0.0

    def __post_init__(self) -> None:
        _check("nominal_voltage_V", self.nominal_voltage_V, 0.0, 1000.0, lo_open=True)
        _check("voltage_span_V", self.voltage_span_V, 0.0, 1000.0)
        _check("capacity_Ah", self.capacity_Ah, 0.0, 1e5, lo_open=True)
        _check("internal_resistance_ohm", self.internal_resistance_ohm, 0.0, 10.0)
        _check("initial_soc", self.initial_soc, 0.0, 1.0)
        _check("full_soc", self.full_soc, 0.0, 1.0)
        _check("resume_soc", self.resume_soc, 0.0, self.full_soc)
        _check("auxiliary_load_W", self.auxiliary_load_W, 0.0, 1e6)


class Battery:
    """48 V battery stepper; state in the object.

    Parameters
    ----------
    params
        :class:`BatteryParams`.
    """

    def __init__(self, params: BatteryParams | None = None) -> None:
        self.params = params or BatteryParams()
        p = self.params
        self._q_As = p.capacity_Ah * 3600.0
        self.soc = p.initial_soc
        self.current_A = 0.0
        self.voltage_V = self.open_circuit_voltage()
        self.power_W = 0.0
        self.energy_in_J = 0.0
        self.full = self.soc >= p.full_soc

    def open_circuit_voltage(self) -> float:
        """V_oc(SOC) [V]."""
        p = self.params
        # V_oc = V_nom + span·(SOC − 0.5)
        return p.nominal_voltage_V + p.voltage_span_V * (self.soc - 0.5)

    def step(self, power_in_W: float, dt_s: float) -> float:
        """Take ``power_in_W`` (+ charging) at the terminals for ``dt_s``; returns the current [A].

        A full battery (SOC = 1) accepts no further charge: the surplus is reported by
        :attr:`full` and handled by the ECUs (dissipative load).
        """
        p = self.params
        P = float(power_in_W) - p.auxiliary_load_W
        if not math.isfinite(P):
            raise ValueError(f"power_in_W: must be finite, got {power_in_W!r}")
        if self.soc >= 1.0 and P > 0.0:
            P = 0.0
        V_oc = self.open_circuit_voltage()
        R = p.internal_resistance_ohm
        # P = V_t·I = (V_oc + R·I)·I  →  I = (−V_oc + sqrt(V_oc² + 4·R·P)) / (2R)
        if R > 0.0:
            disc = V_oc * V_oc + 4.0 * R * P
            I = (-V_oc + math.sqrt(max(disc, 0.0))) / (2.0 * R)
        else:
            I = P / V_oc
        # dSOC/dt = I / Q
        self.soc = min(1.0, max(0.0, self.soc + I * dt_s / self._q_As))
        self.current_A = I
        self.voltage_V = V_oc + R * I
        self.power_W = P
        self.energy_in_J += P * dt_s
        if self.soc >= p.full_soc:
            self.full = True
        elif self.soc <= p.resume_soc:
            self.full = False
        return I
