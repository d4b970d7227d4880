"""PMSM dq model, averaged power stages and their losses (thesis §2.2, §4, §5.1, §6.1).

Contract used by the corner (``regen_suspension.plant.corner``)
------------------------------------------------------------------
``MachineParams`` holds every machine, power-stage and current-controller
parameter; ``load_machine_params(calibration)`` reads it from
``config/machine.yaml`` (calibrations ``"prototype"`` and ``"design"``). The
time stepper that uses it is :class:`regen_suspension.plant.drive.Drive`.

Conventions
-----------
Currents are in the **generator convention**: ``i`` flows out of the machine
terminals, so a positive ``i_q`` brakes the rotor (``T_m = 3/2 K_e i_q`` opposes
rotation, thesis Eq. 6.3) and ``P_em = T_m * Omega`` is the power leaving the
shaft. Voltages are terminal voltages (the same in either convention). With
``omega_e = p * Omega`` the dq model (Eq. 5.19, motor convention
``v = R i + L di/dt + ...``, rewritten for ``i -> -i``) reads::

    L di_d/dt = -R i_d + omega_e L i_q - v_d
    L di_q/dt = K_e Omega - R i_q - omega_e L i_d - v_q

In complex form (``i = i_d + j i_q``): ``L di/dt = j K_e Omega - (R + j omega_e L) i - v``.
All amplitudes are amplitude-invariant (peak phase values); powers carry the 3/2
factor (Eq. 5.20); the magnetic energy is ``3/4 L |i|^2``.

Power stages
------------
``"inverter"``
    Three-phase MOSFET bridge with averaged SVM: ``|v_dq| <= V_dc/sqrt(3)``.
    Conduction (series resistance ``R_cond`` in the current path), switching
    (``(3/pi) f_sw t_sw V_dc |i|``) and control-supply losses; t_sw is fitted to the
    electrical efficiency of Table 6.2 on the static bench with the corner's own models
    (:func:`regen_suspension.studies.bench_static.fit_inverter_loss`).
    With the bridge off the body diodes form a diode bridge into the DC bus.
``"diode_bridge"``
    Road-test stage (§6.3.2): a three-phase diode rectifier into a resistor
    (55, 135 or 465 mOhm).
``"shunt"``
    A pure resistance ``R_ext`` across each phase, ``v = R_ext i`` (Eq. 2.2-2.3).

Averaged six-pulse diode bridge (continuous conduction, no commutation overlap):
the phase-voltage fundamental is aligned with the current and has amplitude
``(2/pi) (V_o + 2 V_f)`` where ``V_o`` is the DC-side voltage; the DC current is
``(3/pi) |i|``. Into a resistor ``R_L`` this is ``v = (6/pi^2) R_L i + (4/pi) V_f i/|i|``;
into the battery ``v = (2/pi)(V_dc + 2 V_f) i/|i|``. It conducts only when the
back-EMF amplitude ``K_e Omega`` exceeds that voltage (:func:`diode_bridge_onset_speed`);
for the 48 V bus that is above 12 krpm, beyond the speeds reached on the road, so
with the bridge off the machine adds no torque (only the pump's losses damp).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from regen_suspension.config import load_calibration
from regen_suspension.errors import ConfigError

__all__ = [
    "CALIBRATIONS",
    "POWER_STAGES",
    "RPM_PER_RADPS",
    "MachineParams",
    "ceq_to_piston_damping",
    "diode_bridge_equivalent",
    "diode_bridge_onset_speed",
    "electromagnetic_torque",
    "inverter_losses",
    "load_machine_config",
    "load_machine_params",
    "machine_derivatives",
    "piston_to_ceq",
    "shunt_piston_damping",
    "shunt_steady_state",
    "steady_state_electrical_efficiency",
]

CALIBRATIONS: tuple[str, ...] = ("prototype", "design")
POWER_STAGES: tuple[str, ...] = ("inverter", "diode_bridge", "shunt")
RPM_PER_RADPS = 60.0 / (2.0 * math.pi)

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class MachineParams:
    """Machine, power-stage and current-controller parameters of one corner.

    Every field is validated on construction; an invalid value raises
    ``ValueError`` naming the field. Units are in the field names. The values
    live in ``config/machine.yaml`` only: build one with :func:`load_machine_params`
    and vary it with :meth:`with_changes`.
    """

    back_emf_constant_Vs_per_rad: float
    phase_resistance_ohm: float
    inductance_H: float
    pole_pairs: int
    rotor_inertia_kgm2: float
    current_limit_A: float
    winding_limit_C: float
    magnet_limit_C: float
    transmission_ratio_m_per_rad: float
    dc_bus_voltage_V: float
    switching_frequency_Hz: float
    outer_loop_frequency_Hz: float
    conduction_resistance_ohm: float
    switching_time_s: float
    control_supply_W: float
    control_supply_from_dc_bus: bool
    diode_forward_voltage_V: float
    overcurrent_A: float
    dc_overvoltage_V: float
    current_loop_natural_frequency_Hz: float
    current_loop_damping_ratio: float
    speed_filter_cutoff_Hz: float
    hall_timeout_s: float
    hall_min_speed_rpm: float
    resistance_reference_temperature_C: float
    resistance_temperature_coefficient_per_K: float

    def __post_init__(self) -> None:
        positive = (
            "back_emf_constant_Vs_per_rad",
            "phase_resistance_ohm",
            "inductance_H",
            "rotor_inertia_kgm2",
            "current_limit_A",
            "transmission_ratio_m_per_rad",
            "dc_bus_voltage_V",
            "switching_frequency_Hz",
            "outer_loop_frequency_Hz",
            "overcurrent_A",
            "dc_overvoltage_V",
            "current_loop_natural_frequency_Hz",
            "current_loop_damping_ratio",
            "speed_filter_cutoff_Hz",
            "hall_timeout_s",
        )
        non_negative = (
            "conduction_resistance_ohm",
            "switching_time_s",
            "control_supply_W",
            "diode_forward_voltage_V",
            "hall_min_speed_rpm",
            "resistance_temperature_coefficient_per_K",
        )
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "control_supply_from_dc_bus":
                if not isinstance(value, bool):
                    raise ValueError(f"control_supply_from_dc_bus: must be a bool, got {value!r}")
                continue
            if f.name == "pole_pairs":
                if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                    raise ValueError(f"pole_pairs: must be an integer >= 1, got {value!r}")
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{f.name}: must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{f.name}: must be finite, got {value!r}")
            if f.name in positive and value <= 0.0:
                raise ValueError(f"{f.name}: must be > 0, got {value!r}")
            if f.name in non_negative and value < 0.0:
                raise ValueError(f"{f.name}: must be >= 0, got {value!r}")
        if self.current_loop_damping_ratio == 1.0:
            raise ValueError("current_loop_damping_ratio: 1.0 (double pole) is not supported, use e.g. 0.99")
        if self.switching_frequency_Hz < self.outer_loop_frequency_Hz:
            raise ValueError("outer_loop_frequency_Hz: must not exceed switching_frequency_Hz")
        if self.overcurrent_A < self.current_limit_A:
            raise ValueError(
                f"overcurrent_A: must be >= current_limit_A ({self.current_limit_A}), got {self.overcurrent_A}"
            )

    # ------------------------------------------------------------------ derived
    @property
    def torque_constant_Nm_per_A(self) -> float:
        """K_t = 3/2 K_e (Eq. 6.3, 4.17) [N·m/A]."""
        return 1.5 * self.back_emf_constant_Vs_per_rad

    def phase_resistance_at(self, temperature_C: float) -> float:
        """Winding resistance at winding temperature T, R (1 + alpha (T - T_ref)) (copper) [ohm].

        Raises
        ------
        ValueError
            ``temperature_C`` not finite or not above -273.15 °C.
        """
        t = float(temperature_C)
        if not (math.isfinite(t) and t > -273.15):
            raise ValueError(f"temperature_C: must be finite and above -273.15, got {temperature_C!r}")
        # R(T) = R_ref (1 + alpha (T - T_ref))
        return self.phase_resistance_ohm * (
            1.0 + self.resistance_temperature_coefficient_per_K * (t - self.resistance_reference_temperature_C)
        )

    @property
    def voltage_limit_V(self) -> float:
        """Largest dq voltage amplitude of linear SVM, V_dc/sqrt(3) [V]."""
        return self.dc_bus_voltage_V / math.sqrt(3.0)

    @property
    def short_circuit_damping_Nms_per_rad(self) -> float:
        """c_sc = 3/2 K_e^2 / R, rotary, winding resistance only (Eq. 4.8) [N·m·s/rad]."""
        return 1.5 * self.back_emf_constant_Vs_per_rad**2 / self.phase_resistance_ohm

    @property
    def piston_short_circuit_damping_Nspm(self) -> float:
        """c_sc / tau^2, the short-circuit damping seen at the piston, losses ignored [N·s/m]."""
        return self.short_circuit_damping_Nms_per_rad / self.transmission_ratio_m_per_rad**2

    @property
    def ceq_to_Nspm(self) -> float:
        """Piston damping per unit c_eq: K_t * (60/2pi) * 1e-3 / tau^2 [N·s/m per mA/rpm] (ideal)."""
        return ceq_to_piston_damping(1.0, self)

    @property
    def current_loop_gains(self) -> tuple[float, float]:
        """PI gains (K_p [ohm], K_i [ohm/s]) by pole placement on the series resistance R + R_cond.

        L s^2 + (R_t + K_p) s + K_i = 0 with s^2 + 2 zeta w_n s + w_n^2.
        """
        w_n = 2.0 * math.pi * self.current_loop_natural_frequency_Hz
        R_t = self.phase_resistance_ohm + self.conduction_resistance_ohm
        K_p = 2.0 * self.current_loop_damping_ratio * w_n * self.inductance_H - R_t
        K_i = w_n * w_n * self.inductance_H
        return K_p, K_i

    def with_changes(self, **changes: Any) -> MachineParams:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


_YAML_KEYS: dict[str, str] = {
    "machine.back_emf_constant_Vs_per_rad": "back_emf_constant_Vs_per_rad",
    "machine.phase_resistance_ohm": "phase_resistance_ohm",
    "machine.inductance_H": "inductance_H",
    "machine.pole_pairs": "pole_pairs",
    "machine.rotor_inertia_kgm2": "rotor_inertia_kgm2",
    "machine.current_limit_A": "current_limit_A",
    "machine.winding_limit_C": "winding_limit_C",
    "machine.resistance_reference_temperature_C": "resistance_reference_temperature_C",
    "machine.resistance_temperature_coefficient_per_K": "resistance_temperature_coefficient_per_K",
    "machine.magnet_limit_C": "magnet_limit_C",
    "kinematics.transmission_ratio_m_per_rad": "transmission_ratio_m_per_rad",
    "inverter.dc_bus_voltage_V": "dc_bus_voltage_V",
    "inverter.switching_frequency_Hz": "switching_frequency_Hz",
    "inverter.outer_loop_frequency_Hz": "outer_loop_frequency_Hz",
    "inverter.conduction_resistance_ohm": "conduction_resistance_ohm",
    "inverter.switching_time_s": "switching_time_s",
    "inverter.control_supply_W": "control_supply_W",
    "inverter.control_supply_from_dc_bus": "control_supply_from_dc_bus",
    "inverter.diode_forward_voltage_V": "diode_forward_voltage_V",
    "inverter.overcurrent_A": "overcurrent_A",
    "inverter.dc_overvoltage_V": "dc_overvoltage_V",
    "controller.current_loop_natural_frequency_Hz": "current_loop_natural_frequency_Hz",
    "controller.current_loop_damping_ratio": "current_loop_damping_ratio",
    "controller.speed_filter_cutoff_Hz": "speed_filter_cutoff_Hz",
    "controller.hall_timeout_s": "hall_timeout_s",
    "controller.hall_min_speed_rpm": "hall_min_speed_rpm",
}


def load_machine_config(calibration: str = "prototype", path: str | None = None) -> tuple[dict[str, Any], str]:
    """The merged ``common`` + ``calibrations.<calibration>`` mapping of machine.yaml and its source path.

    Raises
    ------
    ConfigError
        Unknown calibration, missing file or malformed content.
    """
    return load_calibration("machine", calibration, path)


def load_machine_params(calibration: str = "prototype", path: str | None = None) -> MachineParams:
    """Machine, power-stage and controller parameters of a calibration from ``config/machine.yaml``.

    Parameters
    ----------
    calibration
        ``"prototype"`` or ``"design"`` (the keys of ``calibrations`` in the file).
    path
        Alternative YAML file (default: the shipped ``config/machine.yaml``).

    Raises
    ------
    ConfigError
        Naming the key and file for a missing or invalid value.
    """
    merged, src = load_machine_config(calibration, path)
    kwargs: dict[str, Any] = {}
    for key, name in _YAML_KEYS.items():
        node: Any = merged
        for part in key.split("."):
            if not isinstance(node, Mapping) or part not in node:
                raise ConfigError("missing key", f"common.{key}", src)
            node = node[part]
        if name == "pole_pairs" or name == "control_supply_from_dc_bus":
            kwargs[name] = node
        elif isinstance(node, int | float) and not isinstance(node, bool):
            kwargs[name] = float(node)
        else:
            raise ConfigError(f"expected a number, got {node!r}", f"common.{key}", src)
    try:
        return MachineParams(**kwargs)
    except ValueError as exc:
        raise ConfigError(str(exc), None, src) from None


# ---------------------------------------------------------------------- model
def machine_derivatives(
    i_d: float | FloatArray,
    i_q: float | FloatArray,
    v_d: float | FloatArray,
    v_q: float | FloatArray,
    omega: float | FloatArray,
    params: MachineParams,
    series_resistance_ohm: float = 0.0,
) -> tuple[Any, Any]:
    """(di_d/dt, di_q/dt) of the dq model, generator convention (Eq. 5.19) [A/s].

    ``series_resistance_ohm`` adds a resistance in series with the winding (the
    bridge's conduction path). Broadcasts over arrays.
    """
    L = params.inductance_H
    R = params.phase_resistance_ohm + series_resistance_ohm
    w_e = params.pole_pairs * np.asarray(omega)
    # L di_d/dt = -R i_d + w_e L i_q - v_d
    did = (-R * i_d + w_e * L * i_q - v_d) / L
    # L di_q/dt = K_e Omega - R i_q - w_e L i_d - v_q
    diq = (params.back_emf_constant_Vs_per_rad * np.asarray(omega) - R * i_q - w_e * L * i_d - v_q) / L
    return did, diq


def electromagnetic_torque(i_q: float | FloatArray, params: MachineParams) -> Any:
    """T_m = 3/2 K_e i_q, braking torque on the rotor (Eq. 2.4 with L_d = L_q, Eq. 6.3) [N·m]."""
    return 1.5 * params.back_emf_constant_Vs_per_rad * i_q


def shunt_steady_state(omega: float | FloatArray, resistance_ohm: float, params: MachineParams) -> tuple[Any, Any]:
    """Steady (i_d, i_q) with a shunt R_ext across each phase (Eq. 2.2-2.3 with d/dt = 0) [A].

    i = j K_e Omega / (R + R_ext + j p Omega L).
    """
    w = np.asarray(omega, dtype=float)
    R_t = params.phase_resistance_ohm + resistance_ohm
    X = params.pole_pairs * w * params.inductance_H
    E = params.back_emf_constant_Vs_per_rad * w
    den = R_t * R_t + X * X
    return E * X / den, E * R_t / den


def shunt_piston_damping(resistance_ohm: float, params: MachineParams) -> float:
    """Ideal shunt damping at the piston 3/2 K_e^2 / ((R + R_ext) tau^2) (Eq. 2.28, 4.7) [N·s/m]."""
    if not (math.isfinite(resistance_ohm) and resistance_ohm >= 0.0):
        raise ValueError(f"resistance_ohm: must be finite and >= 0, got {resistance_ohm!r}")
    return (
        1.5
        * params.back_emf_constant_Vs_per_rad**2
        / ((params.phase_resistance_ohm + resistance_ohm) * params.transmission_ratio_m_per_rad**2)
    )


def ceq_to_piston_damping(ceq_mA_per_rpm: float, params: MachineParams) -> float:
    """Ideal piston damping of the thesis gain c_eq: i_q,ref = c_eq * Omega[rpm] * 1e-3 A [N·s/m].

    F = T_m / tau = K_t i_q / tau and Omega = v / tau, so c = K_t c_eq (60/2pi) 1e-3 / tau^2
    (≈ 212.3 N·s/m per mA/rpm).
    """
    return (
        params.torque_constant_Nm_per_A * ceq_mA_per_rpm * RPM_PER_RADPS * 1e-3 / params.transmission_ratio_m_per_rad**2
    )


def piston_to_ceq(coefficient_Nspm: float, params: MachineParams) -> float:
    """Inverse of :func:`ceq_to_piston_damping` [mA/rpm]."""
    return coefficient_Nspm / ceq_to_piston_damping(1.0, params)


def diode_bridge_equivalent(
    params: MachineParams, load_resistance_ohm: float | None = None, load_voltage_V: float | None = None
) -> tuple[float, float]:
    """Averaged diode bridge seen from the machine: ``v = R_eq i + V_0 i/|i|`` → (R_eq [ohm], V_0 [V]).

    Into a resistor ``R_L``: ``R_eq = 6/pi^2 R_L``, ``V_0 = 4/pi V_f``.
    Into a voltage source ``V`` (the body diodes into the DC bus): ``R_eq = 0``,
    ``V_0 = 2/pi (V + 2 V_f)``. Exactly one of the two loads must be given.
    """
    V_f = params.diode_forward_voltage_V
    if (load_resistance_ohm is None) == (load_voltage_V is None):
        raise ValueError("diode bridge: give exactly one of load_resistance_ohm, load_voltage_V")
    if load_resistance_ohm is not None:
        if not (math.isfinite(load_resistance_ohm) and load_resistance_ohm > 0.0):
            raise ValueError(f"load_resistance_ohm: must be finite and > 0, got {load_resistance_ohm!r}")
        return 6.0 / math.pi**2 * load_resistance_ohm, 4.0 / math.pi * V_f
    assert load_voltage_V is not None
    if not (math.isfinite(load_voltage_V) and load_voltage_V >= 0.0):
        raise ValueError(f"load_voltage_V: must be finite and >= 0, got {load_voltage_V!r}")
    return 0.0, 2.0 / math.pi * (load_voltage_V + 2.0 * V_f)


def diode_bridge_onset_speed(params: MachineParams, load_voltage_V: float | None = None) -> float:
    """Rotor speed above which the diode bridge conducts, K_e Omega = V_0 [rad/s].

    Default load: the DC bus (the MOSFET body diodes with the bridge off). The
    averaged model's onset; the exact line-to-line peak criterion
    sqrt(3) K_e Omega = V_dc + 2 V_f is about 10 % lower, both far above 12 krpm
    for the 48 V bus.
    """
    V = params.dc_bus_voltage_V if load_voltage_V is None else load_voltage_V
    _, V_0 = diode_bridge_equivalent(params, load_voltage_V=V)
    return V_0 / params.back_emf_constant_Vs_per_rad


def inverter_losses(current_amplitude_A: float | FloatArray, params: MachineParams) -> tuple[Any, Any, float]:
    """(P_cond, P_sw, P_ctrl) of the switching bridge at dq current amplitude |i| [W].

    P_cond = 3/2 R_cond |i|^2; P_sw = (3/pi) f_sw t_sw V_dc |i|; P_ctrl constant.
    """
    i = np.abs(current_amplitude_A)
    p_cond = 1.5 * params.conduction_resistance_ohm * i * i
    p_sw = 3.0 / math.pi * params.switching_frequency_Hz * params.switching_time_s * params.dc_bus_voltage_V * i
    return p_cond, p_sw, params.control_supply_W


def steady_state_electrical_efficiency(
    omega: float | FloatArray, torque_Nm: float | FloatArray, params: MachineParams
) -> Any:
    """eta_e = P_dc / (T_m Omega) in steady state with i_d = 0 (Eq. 2.18, 6.7) [-].

    The control supply counts only if ``control_supply_from_dc_bus``.
    """
    w = np.asarray(omega, dtype=float)
    T = np.asarray(torque_Nm, dtype=float)
    i_q = T / params.torque_constant_Nm_per_A
    p_em = T * w
    p_cu = 1.5 * params.phase_resistance_ohm * i_q * i_q
    p_cond, p_sw, p_ctrl = inverter_losses(i_q, params)
    p_dc = p_em - p_cu - p_cond - p_sw - (p_ctrl if params.control_supply_from_dc_bus else 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(p_em > 0.0, p_dc / p_em, np.nan)
