"""Damping laws: from a command and the measured speeds to the current references (thesis §2.2.3, §5.2.1).

A :class:`DampingCommand` names the active law and its values; it validates
itself (``ValueError`` naming the field). :func:`reference_current` is the outer
loop of Algorithm 2 generalised to every law: it turns the (filtered) rotor
speed, and for skyhook/groundhook the body and hub velocities, into
``(i_d,ref, i_q,ref)`` in the generator convention of
:mod:`regen_suspension.physics.machine` (``i_q > 0`` brakes), saturated at the
current limit (40 A).

Laws (``mode``)
---------------
``constant_ceq``    i_q,ref = c_eq * Omega[rpm] * 1e-3 A (Algorithm 2; ``ceq_mA_per_rpm``).
``linear``          piston damping c [N·s/m] (``coefficient_Nspm``): F = c |v| with
                    |v| = tau Omega, so i_q,ref = c tau^2 Omega / K_t (ideal conversion).
``shunt``           emulated resistor R_ext (``resistance_ohm``): i_q,ref = K_e Omega / (R + R_ext)
                    (Eq. 2.28); the physical shunt is the power stage ``"shunt"`` of the Drive.
``skyhook``         semi-active skyhook: F = c_sky |z_s'| when z_s' (z_s' - z_u') > 0, else the
                    passive floor ``coefficient_Nspm`` |v| (``skyhook_gain_Nspm``).
``groundhook``      semi-active groundhook: F = c_gnd |z_u'| when -z_u' (z_s' - z_u') > 0, else
                    the floor (``groundhook_gain_Nspm``).
``open_circuit``    i_ref = 0 (the power stage imposes null current, §6.1.2).
``short_circuit``   the current of the zero voltage vector, i = j K_e Omega / (R + R_cond + j p Omega L),
                    within the current limit.

Regeneration (Fig. 2.9): a law regenerates while its rotary damping is below the
short-circuit damping c_sc = 3/2 K_e^2/R; above it the machine draws battery
power (active damper). :func:`law_rotary_damping` and :func:`is_regenerative_damping`
tell which; the Drive also reports it per step from the terminal power.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from regen_suspension.physics.machine import MachineParams

__all__ = [
    "DAMPING_MODES",
    "CEQ_MAX_mA_PER_RPM",
    "COEFFICIENT_MAX_Nspm",
    "DampingCommand",
    "LawInputs",
    "RESISTANCE_MAX_ohm",
    "is_regenerative_damping",
    "law_rotary_damping",
    "reference_current",
]

DAMPING_MODES: tuple[str, ...] = (
    "constant_ceq",
    "linear",
    "shunt",
    "skyhook",
    "groundhook",
    "open_circuit",
    "short_circuit",
)
CEQ_MAX_mA_PER_RPM = 500.0  # above ≈ 4.5 × the short-circuit gain (≈ 110 mA/rpm)
COEFFICIENT_MAX_Nspm = 1.0e5
RESISTANCE_MAX_ohm = 1.0e3
_RPM_PER_RADPS = 60.0 / (2.0 * math.pi)


def _check(name: str, value: float, lo: float, hi: float, lo_open: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{name}: must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{name}: must be finite, got {value!r}")
    if value < lo or (lo_open and value == lo) or value > hi:
        left = "(" if lo_open else "["
        raise ValueError(f"{name}: must be in {left}{lo:g}, {hi:g}], got {value!r}")


@dataclass(frozen=True)
class DampingCommand:
    """The active damping law and its values (validated on construction).

    Parameters
    ----------
    mode
        One of :data:`DAMPING_MODES`.
    ceq_mA_per_rpm
        Thesis gain c_eq for ``constant_ceq`` [mA/rpm], 0..500.
    coefficient_Nspm
        Piston damping for ``linear``; passive floor for ``skyhook``/``groundhook`` [N·s/m].
    resistance_ohm
        Emulated shunt for ``shunt`` [ohm], > 0.
    skyhook_gain_Nspm, groundhook_gain_Nspm
        Gains of the semi-active laws [N·s/m].
    """

    mode: str = "constant_ceq"
    ceq_mA_per_rpm: float = 0.0
    coefficient_Nspm: float = 0.0
    resistance_ohm: float = 0.0
    skyhook_gain_Nspm: float = 0.0
    groundhook_gain_Nspm: float = 0.0

    def __post_init__(self) -> None:
        if self.mode not in DAMPING_MODES:
            raise ValueError(f"mode: unknown damping law {self.mode!r} (known: {', '.join(DAMPING_MODES)})")
        _check("ceq_mA_per_rpm", self.ceq_mA_per_rpm, 0.0, CEQ_MAX_mA_PER_RPM)
        _check("coefficient_Nspm", self.coefficient_Nspm, 0.0, COEFFICIENT_MAX_Nspm)
        _check("skyhook_gain_Nspm", self.skyhook_gain_Nspm, 0.0, COEFFICIENT_MAX_Nspm)
        _check("groundhook_gain_Nspm", self.groundhook_gain_Nspm, 0.0, COEFFICIENT_MAX_Nspm)
        if self.mode == "shunt":
            _check("resistance_ohm", self.resistance_ohm, 0.0, RESISTANCE_MAX_ohm, lo_open=True)
        else:
            _check("resistance_ohm", self.resistance_ohm, 0.0, RESISTANCE_MAX_ohm)

    @property
    def needs_velocities(self) -> bool:
        """True for the laws that need body and hub velocity (:class:`LawInputs`)."""
        return self.mode in ("skyhook", "groundhook")


@dataclass(frozen=True)
class LawInputs:
    """Extra inputs of the skyhook/groundhook laws: absolute vertical velocities, + up [m/s].

    Stroke velocity (+ extension) is ``body_velocity_mps - hub_velocity_mps``.
    """

    body_velocity_mps: float = 0.0
    hub_velocity_mps: float = 0.0

    def __post_init__(self) -> None:
        for name in ("body_velocity_mps", "hub_velocity_mps"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"{name}: must be finite, got {v!r}")


def law_rotary_damping(cmd: DampingCommand, params: MachineParams) -> float | None:
    """Rotary damping T_m/Omega the law asks for below the current limit [N·m·s/rad].

    ``None`` for the velocity-dependent laws (skyhook, groundhook).
    """
    K_t = params.torque_constant_Nm_per_A
    K_e = params.back_emf_constant_Vs_per_rad
    tau = params.transmission_ratio_m_per_rad
    if cmd.mode == "constant_ceq":
        return K_t * cmd.ceq_mA_per_rpm * 1e-3 * _RPM_PER_RADPS
    if cmd.mode == "linear":
        return cmd.coefficient_Nspm * tau * tau
    if cmd.mode == "shunt":
        return K_t * K_e / (params.phase_resistance_ohm + cmd.resistance_ohm)
    if cmd.mode == "open_circuit":
        return 0.0
    if cmd.mode == "short_circuit":
        return K_t * K_e / (params.phase_resistance_ohm + params.conduction_resistance_ohm)
    return None


def is_regenerative_damping(rotary_damping_Nms_per_rad: float, params: MachineParams) -> bool:
    """Fig. 2.9: regenerative while the damping is at most the short-circuit damping c_sc."""
    return rotary_damping_Nms_per_rad <= params.short_circuit_damping_Nms_per_rad


def reference_current(
    cmd: DampingCommand,
    omega_radps: float,
    params: MachineParams,
    inputs: LawInputs | None = None,
) -> tuple[float, float, bool, float, float]:
    """Outer loop (Algorithm 2, every law): current references from the filtered rotor speed.

    Parameters
    ----------
    cmd
        Active law.
    omega_radps
        Filtered rotor speed estimate Omega >= 0 [rad/s].
    params
        Machine parameters (K_e, R, L, tau, current limit).
    inputs
        Body/hub velocities; required by skyhook and groundhook.

    Returns
    -------
    tuple
        ``(i_d_ref, i_q_ref, current_limited, di_d_ref/dOmega, di_q_ref/dOmega)``
        [A, A, -, A·s/rad, A·s/rad]; the derivatives are zero where the reference
        does not depend on speed (saturation, skyhook).
    """
    mode = cmd.mode
    I_max = params.current_limit_A
    K_t = params.torque_constant_Nm_per_A
    w = omega_radps if omega_radps > 0.0 else 0.0
    i_d = 0.0
    dd = 0.0
    if mode == "constant_ceq":
        # i_q,ref = c_eq Omega[rpm] 1e-3
        k = cmd.ceq_mA_per_rpm * 1e-3 * _RPM_PER_RADPS
        i_q, dq = k * w, k
    elif mode == "linear":
        # F = c tau Omega, T = F tau, i_q = T / K_t
        tau = params.transmission_ratio_m_per_rad
        k = cmd.coefficient_Nspm * tau * tau / K_t
        i_q, dq = k * w, k
    elif mode == "shunt":
        # Eq. 2.28: i_q = K_e Omega / (R + R_ext)
        k = params.back_emf_constant_Vs_per_rad / (params.phase_resistance_ohm + cmd.resistance_ohm)
        i_q, dq = k * w, k
    elif mode == "open_circuit":
        i_q, dq = 0.0, 0.0
    elif mode == "short_circuit":
        # zero vector: i = j K_e Omega / (R_t + j p Omega L)
        R_t = params.phase_resistance_ohm + params.conduction_resistance_ohm
        X = params.pole_pairs * w * params.inductance_H
        den = R_t * R_t + X * X
        E = params.back_emf_constant_Vs_per_rad * w
        i_d, i_q = E * X / den, E * R_t / den
        # numerical slope is cheap enough here (rarely on the fast path of a study)
        h = 1e-3 * (w + 1.0)
        X2 = params.pole_pairs * (w + h) * params.inductance_H
        den2 = R_t * R_t + X2 * X2
        E2 = params.back_emf_constant_Vs_per_rad * (w + h)
        dd, dq = (E2 * X2 / den2 - i_d) / h, (E2 * R_t / den2 - i_q) / h
    else:  # skyhook / groundhook
        if inputs is None:
            raise ValueError(f"mode: {mode!r} needs body and hub velocities (pass LawInputs as aux)")
        zs, zu = inputs.body_velocity_mps, inputs.hub_velocity_mps
        v_rel = zs - zu
        tau = params.transmission_ratio_m_per_rad
        floor = cmd.coefficient_Nspm * abs(v_rel)
        if mode == "skyhook":
            # F_des = c_sky z_s', feasible when it resists the stroke (F v_rel > 0)
            F = cmd.skyhook_gain_Nspm * abs(zs) if zs * v_rel > 0.0 else 0.0
        else:
            # F_des = -c_gnd z_u', feasible when -z_u' v_rel > 0
            F = cmd.groundhook_gain_Nspm * abs(zu) if -zu * v_rel > 0.0 else 0.0
        F = F if F > floor else floor
        i_q, dq = F * tau / K_t, 0.0
    mag2 = i_d * i_d + i_q * i_q
    if mag2 > I_max * I_max:
        s = I_max / math.sqrt(mag2)
        return i_d * s, i_q * s, True, 0.0, 0.0
    return i_d, i_q, False, dd, dq
