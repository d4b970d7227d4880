"""One motor-pump damper corner: twin-tube hydraulics + gerotor + machine drive + control.

Thesis §2.2 (Eq. 2.7–2.19), §5.2 (state machine of Table 5.1), §6.1 (Eq. 6.1–6.10).

Contract (stable, used by the corner_controller node, the benches and studies)
-------------------------------------------------------------------------------
::

    from regen_suspension.plant.corner import Corner, CornerOutput, load_corner_config
    corner = Corner.from_config(calibration="prototype", fidelity="fast")  # corners.yaml + machine.yaml
    out = corner.step(stroke_m, stroke_velocity_mps, dt_s,
                      body_velocity_mps=None, hub_velocity_mps=None,
                      stroke_acceleration_mps2=0.0)                    # -> CornerOutput
    out.force, out.force_slope      # N (+ resists extension), dF/dv [N·s/m]
    corner.set_damping(mode=..., **values)   # DampingCommand of the drive; ValueError with reason
    corner.command("enable" | "idle" | "reset") -> (accepted, state, message)
    corner.inject_fault(code, duration_s, value)
    corner.state                    # ControlState (S1 READY / S2 EXECUTING / S3 FAULT)

:class:`CornerOutput` field names equal those of ``regen_suspension_msgs/CornerState``
(pressures, flows, pump speed, torques, currents, voltages, powers, ``eta_*`` as
fractions, temperatures, energies, ``fault_flags``) so a node copies them by
name; extra fields (``energy_mechanical``, ``energy_stored``, ``energy_residual``,
``cavity_volume``, ...) follow. A freshly constructed corner is in S1 READY (bridge
off, passive loss damping); ``command("enable")`` goes to S2.

Signs: stroke and velocity + in extension; force + resists extension; the
reported force excludes the constant static gas force of the accumulator at the
static position (carried by the spring seat; the gas stiffness around it is
included). Pump speed >= 0.

Numerics
--------
``fidelity="fast"`` (studies, 500 Hz nodes): the pump-inlet pressure is
quasi-static, ``ΔP_g = H(Q_in − V_g·Ω)`` (the accumulator-side chambers share
the accumulator pressure, MODEL.md; the oil compressibility of the high side is
dropped), precomputed as a table; the rotor ``J·dΩ/dt = V_g·ΔP_g − T_m − T_loss``
is integrated with the implicit midpoint rule (Newton on Ω, predictor with
the drive's torque slope, corrector with the drive's actual torque). One
evaluation per step, scalar floats only.

``fidelity="detailed"``: the pump-inlet side is a compressible chamber (Eq. 2.9,
``β`` over the high-side volume) with the optional gerotor flow ripple, sub-stepped
at ``detailed_substep_s`` with a linearly implicit midpoint rule on
``(P_high, Ω)``; the drive runs its 40 kHz FOC inside each sub-step.

Coupling to the vehicle (second order in the step)
--------------------------------------------------
The excitation of step k gives ``x_k, v_k`` and the stroke acceleration ``a_k``
(body minus hub acceleration, + extension). The corner integrates the step with
the velocity varying linearly, ``v(t) = v_k + a_k·(t − t_k)``: its midpoint rule
sees the step-mean velocity ``v̄ = v_k + a_k·dt/2`` (``stroke_velocity_mean``)
and produces the step-mean force ``F̄`` (``force_mean``) and slope ``s``. The
reply keeps the vehicle's contract ``F ≈ F_k + s·(v − v_k)``: ``force`` is the
step's linearisation evaluated at the excitation's velocity,
``F_k = F̄ − s·(v̄ − v_k)``, so the vehicle applies ``F̄ + s·(v̄_actual − v̄)``.
``a_k = 0`` gives the first-order coupling (velocity held over the step).
``power_damper`` is ``F̄·v̄``, the corner's own mechanical input.

The predicted ``v̄`` misses the vehicle's realised step-mean velocity by ≈ 1.5 %
rms on a random road at 2 ms (the road under the tyre and the damper's own
reflected rotor inertia change the stroke acceleration within the step), which
left the corner's mechanical input +1.1 % above the vehicle's damper work. A
coupled run therefore steps through :class:`CouplingCorrector` (``CornerUnit``
and :class:`DamperAdapter` do): at the next excitation the realised mean velocity
is known exactly from the strokes, ``v̄_real = (x_{k+1} − x_k)/dt``, and the
corner re-integrates step k with it from a snapshot of its state
(:meth:`Corner.correct`), so its state and energies follow the motion the vehicle
actually made. What the vehicle applied over step k (the linearisation
``F_k + s·(v̄_real − v_k)``) differs from the re-integrated ``F̄(v̄_real)`` only by
the curvature of ``F̄(v̄)`` (valve, freewheel and rotor-stop kinks); that impulse
defect is added to the next reply (impulse-conserving defect correction, the
idea of NEPCE in co-simulation), and the powers of the reply carry the
correction of the step before. Result (quarter and full car, ISO C 35 km/h,
prototype, c_eq 5): corner input = vehicle damper work within 0.04 % at 2 ms
(test/unit/plant/test_coupling.py). The price is a second corner step per step.

Energies: every power term is evaluated at the step midpoint so that the
cumulative balance ``energy_mechanical = energy_dc + energy_losses +
energy_stored`` closes (``energy_residual`` is what is left, from the drive's
evaluation speed and the gas law's curvature).
"""

from __future__ import annotations

import copy
import enum
import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

from regen_suspension.config import load_calibration
from regen_suspension.errors import ConfigError
from regen_suspension.faults import FAULT_CODES, STATE_MACHINE_FAULTS, FaultCode, fault_code
from regen_suspension.physics.hydraulics import (
    CAVITY_RESIDUE_M3,
    P_ATM_PA,
    CircuitParams,
    MonotoneTable,
    OilProperties,
    PumpLossParams,
    TwinTubeCircuit,
    check_param,
)

if TYPE_CHECKING:
    from regen_suspension.plant.drive import Drive

__all__ = [
    "CALIBRATIONS",
    "FAULT_CODES",  # re-exported from regen_suspension.faults
    "FIDELITIES",
    "Corner",
    "CornerConfig",
    "CornerOutput",
    "CorrectableCorner",
    "CoupledReply",
    "CouplingCorrector",
    "DamperAdapter",
    "checked_step_inputs",
    "load_corner_config",
]

FIDELITIES: tuple[str, ...] = ("fast", "detailed")
CALIBRATIONS: tuple[str, ...] = ("prototype", "design")
_NAN = float("nan")
_SM_FAULTS = frozenset(int(c) for c in STATE_MACHINE_FAULTS)  # trip the bridge
_CAVITATION_BIT = 1 << FaultCode.CAVITATION
_OVERPRESSURE_BIT = 1 << FaultCode.OVERPRESSURE
_FORCES_OFF = frozenset((int(FaultCode.OVERCURRENT), int(FaultCode.OVERTEMPERATURE)))


def checked_step_inputs(
    stroke_m: float, stroke_velocity_mps: float, stroke_acceleration_mps2: float, dt_s: float
) -> tuple[float, float, float, float]:
    """A step's excitation as floats ``(x, v, a, dt)``; ValueError naming the argument if it is not
    finite or ``dt_s`` is outside (0, 1) s (:meth:`Corner.step` and the kernel-backed corner's)."""
    x = float(stroke_m)
    v = float(stroke_velocity_mps)
    a = float(stroke_acceleration_mps2)
    dt = float(dt_s)
    if not (dt > 0.0 and dt < 1.0):
        raise ValueError(f"dt_s: must be in (0, 1) s, got {dt_s!r}")
    if not (math.isfinite(x) and math.isfinite(v) and math.isfinite(a)):
        raise ValueError(
            "stroke_m/stroke_velocity_mps/stroke_acceleration_mps2: must be finite, got "
            f"{stroke_m!r}, {stroke_velocity_mps!r}, {stroke_acceleration_mps2!r}"
        )
    return x, v, a, dt


@dataclass(slots=True)
class CornerOutput:
    """Everything one corner step produced (fields named as in ``CornerState.msg``).

    Units SI; efficiencies are fractions (NaN when the denominator is ~0); powers
    [W] are step means; energies [J] are cumulative since start/reset.
    """

    control_state: int = 1
    damping_mode: str = ""
    step: int = 0
    dt: float = 0.0
    stroke: float = 0.0
    stroke_velocity: float = 0.0
    force: float = 0.0
    force_slope: float = 0.0
    force_friction: float = 0.0
    pressure_rebound_chamber: float = 0.0
    pressure_compression_chamber: float = 0.0
    pressure_accumulator: float = 0.0
    pressure_pump_delta: float = 0.0
    flow_pump: float = 0.0
    flow_leakage: float = 0.0
    accumulator_gas_volume: float = 0.0
    cavitation: bool = False
    relief_valve_open: bool = False
    rotor_overrun: bool = False
    pump_speed: float = 0.0
    pump_speed_estimate: float = 0.0
    electrical_angle: float = 0.0
    torque_hydraulic: float = 0.0
    torque_machine: float = 0.0
    torque_loss: float = 0.0
    current_d: float = 0.0
    current_q: float = 0.0
    current_d_ref: float = 0.0
    current_q_ref: float = 0.0
    voltage_d: float = 0.0
    voltage_q: float = 0.0
    voltage_d_ref: float = 0.0
    voltage_q_ref: float = 0.0
    dc_bus_voltage: float = 0.0
    dc_bus_current: float = 0.0
    regenerative: bool = False
    voltage_limited: bool = False
    current_limited: bool = False
    power_damper: float = 0.0
    power_hydraulic: float = 0.0
    power_pump_mechanical: float = 0.0
    power_electromagnetic: float = 0.0
    power_dc: float = 0.0
    power_loss_valves: float = 0.0
    power_loss_friction: float = 0.0
    power_loss_leakage: float = 0.0
    power_loss_pump_torque: float = 0.0
    power_loss_copper: float = 0.0
    power_loss_inverter_conduction: float = 0.0
    power_loss_inverter_switching: float = 0.0
    power_loss_control_supply: float = 0.0
    power_load: float = 0.0
    eta_v: float = _NAN
    eta_hm: float = _NAN
    eta_e: float = _NAN
    eta_t: float = _NAN
    temperature_winding: float = 25.0
    temperature_magnet: float = 25.0
    temperature_housing: float = 25.0
    energy_damper: float = 0.0
    energy_dc: float = 0.0
    energy_losses: float = 0.0
    energy_load: float = 0.0
    fault_flags: int = 0
    # extras (not in the message)
    flow_relief: float = 0.0
    flow_freewheel: float = 0.0
    cavity_volume: float = 0.0
    power_loss_relief: float = 0.0
    power_loss_freewheel: float = 0.0
    energy_mechanical: float = 0.0
    energy_stored: float = 0.0
    energy_residual: float = 0.0
    energy_hydraulic: float = 0.0
    force_mean: float = 0.0
    stroke_velocity_mean: float = 0.0


# --------------------------------------------------------------------------------------------
# configuration
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CornerConfig:
    """Everything ``config/corners.yaml`` says about one calibration."""

    calibration: str
    oil: OilProperties
    circuit: CircuitParams
    losses: PumpLossParams
    detailed_substep_s: float = 5e-5
    flow_ripple: bool = False
    source: str = "corners"
    resistance_update_step_K: float = 0.5


def load_corner_config(calibration: str = "prototype", path: str | None = None) -> CornerConfig:
    """Read one calibration (``common`` merged with ``calibrations.<name>``) of ``config/corners.yaml``.

    Raises
    ------
    ConfigError
        Unknown calibration, unknown or invalid key (naming key and file).
    """
    m, src = load_calibration("corners", calibration, path)
    try:
        oil = OilProperties(**{k: float(v) for k, v in dict(m.get("oil", {})).items()})
        circuit = CircuitParams.from_mapping(dict(m.get("circuit", {})), src)
        losses = PumpLossParams(**{k: float(v) for k, v in dict(m.get("pump_losses", {})).items()})
        losses.validate()
        circuit.validate()
        num = dict(m.get("numerics", {}))
        sub = check_param("numerics.detailed_substep_s", num.get("detailed_substep_s", 5e-5), lo=1e-7, hi=1e-2)
        ripple = bool(num.get("flow_ripple", False))
        r_step = check_param(
            "numerics.resistance_update_step_K", num.get("resistance_update_step_K", 0.5), lo=0.0, hi=50.0, lo_open=True
        )
    except (TypeError, ValueError) as exc:
        raise ConfigError(str(exc), f"calibrations.{calibration}", src) from None
    return CornerConfig(calibration, oil, circuit, losses, sub, ripple, src, r_step)


# --------------------------------------------------------------------------------------------
# drive output fields copied by name
# --------------------------------------------------------------------------------------------
_DRIVE_FIELDS = (
    ("current_d", "i_d"),
    ("current_q", "i_q"),
    ("current_d_ref", "i_d_ref"),
    ("current_q_ref", "i_q_ref"),
    ("voltage_d", "v_d"),
    ("voltage_q", "v_q"),
    ("voltage_d_ref", "v_d_ref"),
    ("voltage_q_ref", "v_q_ref"),
    ("dc_bus_voltage", "dc_bus_voltage"),
    ("dc_bus_current", "dc_bus_current"),
    ("power_loss_copper", "power_loss_copper"),
    ("power_loss_inverter_conduction", "power_loss_inverter_conduction"),
    ("power_loss_inverter_switching", "power_loss_inverter_switching"),
    ("power_loss_control_supply", "power_loss_control_supply"),
    ("power_load", "power_load"),
)


def _get(obj: Any, name: str, default: float = 0.0) -> Any:
    return getattr(obj, name, default)


class _CylinderStep(NamedTuple):
    """Phase-averaged cylinder quantities of one step (:meth:`Corner._cylinder`)."""

    q_in: float  # mean flow into the pump-inlet node [m³/s]
    f_normal: float  # fraction of the step in normal (non-void) operation
    pc: float  # compression-chamber pressure [Pa] (rebound) or valve drop above P_r (compression)
    void_fraction: float  # fraction of the step with the rebound chamber at vapour pressure
    q_base: float  # base-valve refill flow [m³/s]
    loss_valves: float  # valve dissipation [W]
    dv_cav: float  # change of the cavity volume over the step [m³]
    slope_valves: float  # valves' dF/dv [N·s/m]


class _RotorStep(NamedTuple):
    """Result of the rotor solvers (:meth:`Corner._rotor_fast`, :meth:`Corner._rotor_detailed`)."""

    omega_end: float  # Ω at the end of the step [rad/s]
    omega_mid: float  # Ω at the midpoint [rad/s]
    dp_mean: float  # mean ΔP_g [Pa]
    dH: float  # dΔP_g/dq at the node [Pa·s/m³]
    torque_machine: float  # mean T_m [N·m]
    torque_loss: float  # mean T_loss [N·m]
    drive_out: Any  # the drive's last output
    power_electrical: float  # mean T_m·Ω at the drive's evaluation speed [W]
    slope_omega: float  # dΩ_m/dq_in [rad/m³]
    oil_energy_delta: float  # change of the high-side oil energy [J]
    q_out: float  # mean flow out of the node [m³/s]
    power_mech: float  # mean V_g·ΔP_g·Ω [W]
    loss_node: float  # node dissipation (leakage, relief, freewheel) [W]
    loss_torque: float  # T_loss·Ω [W]


# --------------------------------------------------------------------------------------------
# the corner
# --------------------------------------------------------------------------------------------
class Corner:
    """One EHA motor-pump damper (see the module docstring for the contract).

    Parameters
    ----------
    config
        Hydraulic calibration (:func:`load_corner_config`).
    drive
        The machine drive (:class:`regen_suspension.plant.drive.Drive`).
    state_machine
        :class:`regen_suspension.control.state_machine.CornerStateMachine` or None
        (then the bridge is always on and commands are accepted trivially).
    rotor_inertia_kgm2
        J of rotor + gerotor (from the machine parameters).
    fidelity
        ``"fast"`` or ``"detailed"``.
    thermal
        Lumped machine network (:class:`regen_suspension.physics.thermal.ThermalNetwork`) or
        None (temperatures then stay at 25 °C). Copper loss plus the iron loss at the rotor
        speed heat the winding node, the magnet eddy loss the magnet node; the mean losses
        are passed to the network every ``thermal_update_s`` (its time constants are
        minutes, the stepper is exact for losses held over an update). The hydraulic losses
        heat the oil and damper body, not this network. Winding/magnet temperatures above
        the limits trip the state machine (OVERTEMPERATURE, transition c). The winding
        resistance follows the winding temperature (copper, ``MachineParams.phase_resistance_at``),
        re-evaluated only when it has moved by more than ``resistance_update_step_K``
        (corners.yaml numerics); without a network it stays at the reference value.
    thermal_update_s
        Interval of the thermal update [s] (0.1).
    """

    def __init__(
        self,
        config: CornerConfig,
        drive: Drive,
        state_machine: Any | None = None,
        *,
        rotor_inertia_kgm2: float = 4e-5,
        fidelity: str = "fast",
        thermal: Any | None = None,
        machine_params: Any | None = None,
        thermal_update_s: float = 0.1,
    ) -> None:
        if fidelity not in FIDELITIES:
            raise ValueError(f"fidelity: must be one of {', '.join(FIDELITIES)}, got {fidelity!r}")
        self.config = config
        self.fidelity = fidelity
        self.drive = drive
        self.state_machine = state_machine
        self.thermal = thermal
        self.thermal_update_s = check_param("thermal_update_s", thermal_update_s, lo=0.0, hi=10.0, lo_open=True)
        self.machine_params = machine_params
        self.circuit = TwinTubeCircuit(config.circuit, config.oil, config.losses)
        self.J = check_param("rotor_inertia_kgm2", rotor_inertia_kgm2, lo=0.0, hi=1.0, lo_open=True)
        self.ripple = bool(config.flow_ripple) and fidelity == "detailed"
        self.substep_s = config.detailed_substep_s
        self._damping_mode = "open_circuit"
        self._bridge_forced: bool | None = None
        self._faults: dict[int, float] = {}  # code -> remaining s (inf = latched until reset)
        self._fault_values: dict[int, float] = {}
        self._r_step_K = float(config.resistance_update_step_K)
        self._r_temp_C = math.nan
        self._correcting = False
        self._stateful: tuple[Any, ...] = ()
        self._snap_plan: dict[int, tuple[int, tuple[str, ...]]] = {}
        self._precompute()
        self.reset()

    # -- construction ------------------------------------------------------------------------
    @classmethod
    def from_config(
        cls,
        calibration: str = "prototype",
        fidelity: str = "fast",
        *,
        corners_path: str | None = None,
        machine_path: str | None = None,
    ) -> Corner:
        """Build a corner from ``config/corners.yaml`` and ``config/machine.yaml``."""
        from regen_suspension.physics.machine import load_machine_params
        from regen_suspension.plant.drive import Drive

        cfg = load_corner_config(calibration, corners_path)
        mp = load_machine_params(calibration, machine_path)
        # one τ: machine.yaml (Eq. 3.3); the rod area of corners.yaml must give V_g/A_rod = τ
        tau = cfg.circuit.displacement_m3prad / (math.pi / 4.0 * cfg.circuit.rod_diameter_m**2)
        if abs(tau / mp.transmission_ratio_m_per_rad - 1.0) > 1e-5:
            raise ConfigError(
                f"V_g/A_rod = {tau:.6e} m/rad differs from transmission_ratio_m_per_rad "
                f"{mp.transmission_ratio_m_per_rad:.6e} (machine.yaml); make the rod area V_g/tau",
                "common.circuit.rod_diameter_m",
                corners_path or "corners.yaml",
            )
        drive = Drive.create(mp, fidelity)
        from regen_suspension.control.state_machine import CornerStateMachine

        sm = CornerStateMachine.from_params(mp)
        thermal = None
        try:
            from regen_suspension.physics import thermal as thermal_mod

            thermal = _make_thermal(thermal_mod, calibration, machine_path)
        except ImportError:  # pragma: no cover
            thermal = None
        corner = cls(
            cfg,
            drive,
            sm,
            rotor_inertia_kgm2=mp.rotor_inertia_kgm2,
            fidelity=fidelity,
            thermal=thermal,
            machine_params=mp,
        )
        return corner

    def _precompute(self) -> None:
        c = self.circuit
        p = c.params
        self.A_p = c.a_piston
        self.A_r = c.a_rod
        self.A_a = c.a_annulus
        self.V_g = c.pump.v_g
        self.p_vap = self.config.oil.vapour_pressure_Pa
        self.C_high = p.high_side_volume_m3 / self.config.oil.bulk_modulus_Pa
        self.f_static = c.static_rod_force()
        # base valve: largest refill flow vs the drop reservoir -> chamber (tabulated inverse)
        dps = [8e6 * (i / 400) ** 2 for i in range(401)]
        qs = [c.base_valve.max_flow(d) for d in dps]
        xs, ys = [dps[0]], [qs[0]]
        for d, q in zip(dps[1:], qs[1:], strict=False):
            if q > ys[-1]:
                xs.append(d)
                ys.append(q)
        self._base_refill = MonotoneTable(xs, ys)
        # forward node characteristic q(ΔP) for the detailed mode
        node = c._node
        self._node_fwd = MonotoneTable(node.y, node.x)
        self._ctrl_from_bus = bool(getattr(self.machine_params, "control_supply_from_dc_bus", False))
        self._node_eval = c._node.eval_slope
        sm = self.state_machine
        self._i_trip = float(getattr(sm, "overcurrent_A", math.inf))
        self._v_trip = float(getattr(sm, "dc_overvoltage_V", math.inf))
        self._tw_trip = float(getattr(sm, "winding_limit_C", math.inf))
        self._tm_trip = float(getattr(sm, "magnet_limit_C", math.inf))
        lp = c.pump.losses
        self._tl = (
            lp.torque_static_Nm,
            lp.torque_smoothing_radps,
            lp.torque_viscous_Nmspr,
            lp.torque_quadratic_Nms2pr2,
        )
        self._f_c = p.friction_viscous_Nspm
        self._f_st = p.friction_static_N
        self._f_vs = p.friction_smoothing_mps
        th = self.thermal
        if th is not None:
            tp = th.params
            # iron losses in f = p·Ω/2π (thermal.iron_losses): P_fe = k_h f + k_e f², P_pm = k_pm f²
            k_f = tp.pole_pairs / (2.0 * math.pi)
            self._th_k = (
                k_f * tp.iron_hysteresis_W_per_Hz,
                k_f * k_f * tp.iron_eddy_W_per_Hz2,
                k_f * k_f * tp.magnet_eddy_W_per_Hz2,
            )

    def reset(self) -> None:
        """Initial state: at rest, static position, accumulator at preload; energies zeroed."""
        self.omega = 0.0
        self.theta = 0.0
        self.v_gas = self.circuit.accumulator.v0
        self.v_cav = 0.0
        self.p_high = self.circuit.accumulator.p0  # detailed mode: pump-inlet chamber pressure
        self._t_pred = 0.0
        self._k_pred = 0.0
        self.k = 0
        self.time_s = 0.0
        self.e_mech = 0.0
        self.e_dc = 0.0
        self.e_loss = 0.0
        self.e_load = 0.0
        self.e_hyd = 0.0
        self.e_kin = 0.0
        self.e_gas0 = self.circuit.accumulator.stored_work(self.v_gas)
        self.stroke_integral = 0.0
        self._e_oil = 0.0
        self._e_mag0 = float(getattr(self.drive, "magnetic_energy", 0.0))
        self._th_acc = [0.0, 0.0, 0.0]  # time, winding J, magnet J since the last thermal update
        self._temps: tuple[float, float, float]
        if self.thermal is not None:
            # a fresh network at the configured initial temperature; the winding resistance follows it
            self.thermal = type(self.thermal)(self.thermal.params)
            self._temps = self.thermal.temperatures
            self._set_winding_temperature(self._temps[0])
        else:
            self._temps = (25.0, 25.0, 25.0)
        self.last: CornerOutput | None = None
        self._snapshot: Snapshot | None = None
        self._trial_args: tuple[float, float, float, Any] | None = None

    def _set_winding_temperature(self, temperature_C: float) -> None:
        """Winding resistance R(T) of the drive (copper), re-evaluated only on a change > the step."""
        self._r_temp_C = float(temperature_C)
        setter = getattr(self.drive, "set_winding_temperature", None)
        if setter is not None:
            setter(temperature_C)

    def reset_energies(self) -> None:
        """Zero the cumulative energies (keeps the physical state)."""
        self._drop_snapshot()
        self.e_mech = self.e_dc = self.e_loss = self.e_load = self.e_hyd = 0.0
        self.e_kin = 0.5 * self.J * self.omega**2
        self.e_gas0 = self._gas_energy()
        self.stroke_integral = 0.0
        self._e_oil = 0.0
        self._e_mag0 = float(getattr(self.drive, "magnetic_energy", 0.0))

    # -- control -----------------------------------------------------------------------------
    @property
    def state(self) -> Any:
        """Current :class:`ControlState` (S1 READY, S2 EXECUTING, S3 FAULT)."""
        if self.state_machine is None:
            return _FallbackState.EXECUTING if self._bridge_forced is not False else _FallbackState.READY
        return self.state_machine.state

    @property
    def bridge_on(self) -> bool:
        """True in S2 (FOC active); outside S2 only the passive loss damping remains."""
        if self.state_machine is None:
            return self._bridge_forced is not False
        return bool(_state_value(self.state_machine.state) == 2)

    def set_damping(self, mode: str, **values: float) -> None:
        """Set the damping law (``DampingCommand(mode=..., **values)``); ``ValueError`` with reason."""
        self._drop_snapshot()
        from regen_suspension.control.laws import DampingCommand

        cmd = DampingCommand(mode=mode, **values)
        self.drive.set_law(cmd)
        self._damping_mode = mode

    def set_power_stage(self, power_stage: str, load_resistance_ohm: float | None = None) -> None:
        """Select the drive's power stage: ``"inverter"``, ``"shunt"`` (R_ext across each phase,
        Eq. 2.2–2.3) or ``"diode_bridge"`` (road-test rectifier); ``ValueError`` with reason.

        The passive stages ignore the damping law and the bridge state; the harvested
        power is ``power_load`` (``3/2·R_ext·|i|²`` for the shunt, Eq. 2.41).
        """
        self._drop_snapshot()
        self.drive.set_power_stage(power_stage, load_resistance_ohm)
        self._damping_mode = (
            "shunt_stage"
            if power_stage == "shunt"
            else ("diode_bridge" if power_stage == "diode_bridge" else self.drive.law.mode)
        )

    def command(self, name: str) -> tuple[bool, Any, str]:
        """``"enable"`` (S1→S2), ``"idle"`` (S2→S1), ``"reset"`` (S3→S1 without faults)."""
        self._drop_snapshot()
        if name not in ("enable", "idle", "reset"):
            raise ValueError(f"command: must be enable, idle or reset, got {name!r}")
        if self.state_machine is None:
            self._bridge_forced = name != "idle"
            return True, self.state, f"{name} accepted"
        return _sm_command(self.state_machine, name)

    def inject_fault(self, code: str | int, duration_s: float, value: float | None = None) -> None:
        """Raise fault ``code`` (name or number of Fault.msg) for ``duration_s`` (inf = until reset)."""
        self._drop_snapshot()
        num = int(fault_code(code))
        d = float(duration_s)
        if math.isnan(d) or d < 0.0:
            raise ValueError(f"duration_s: must be >= 0, got {duration_s!r}")
        if self.state_machine is not None and num in _SM_FAULTS:
            self.state_machine.inject_fault(num, d, value)
            return
        self._faults[num] = d if d > 0.0 else 1e-12
        self._fault_values[num] = float("nan") if value is None else float(value)

    # -- stepping ----------------------------------------------------------------------------
    def step(
        self,
        stroke_m: float,
        stroke_velocity_mps: float,
        dt_s: float,
        body_velocity_mps: float | None = None,
        hub_velocity_mps: float | None = None,
        stroke_acceleration_mps2: float = 0.0,
    ) -> CornerOutput:
        """Advance by ``dt_s`` from the excitation at the start of the step.

        Parameters
        ----------
        stroke_m, stroke_velocity_mps
            Stroke [m] and stroke velocity [m/s] at the start of the step (+ extension).
        dt_s
            Step [s].
        body_velocity_mps, hub_velocity_mps
            Absolute velocities for the semi-active laws [m/s] (None: not used).
        stroke_acceleration_mps2
            Stroke acceleration at the start of the step [m/s²] (+ extension, i.e.
            body minus hub acceleration); 0 gives the first-order coupling.

        Returns
        -------
        CornerOutput
            ``force``/``force_slope`` is the reply to the vehicle: the step's force
            linearised about the excitation's velocity (see the module docstring,
            "Coupling"); ``force_mean``/``stroke_velocity_mean`` are the step means.
        """
        x, v, a, dt = checked_step_inputs(stroke_m, stroke_velocity_mps, stroke_acceleration_mps2, dt_s)
        aux = None
        if body_velocity_mps is not None or hub_velocity_mps is not None:
            aux = (body_velocity_mps or 0.0, hub_velocity_mps or 0.0)
        # v(t) = v_k + a_k·(t − t_k): the midpoint rule sees the step-mean velocity v̄ = v_k + a_k·dt/2
        vbar = v + 0.5 * a * dt
        if self._correcting:
            self._snapshot = _take_snapshot(self._stateful, self._snap_plan)
            self._trial_args = (x, v, dt, aux)
        return self._advance(x, vbar, dt, aux, None, v)

    # -- coupling correction -------------------------------------------------------------------
    def enable_correction(self, on: bool = True) -> None:
        """Keep a snapshot before every :meth:`step` so that :meth:`correct` can redo it."""
        self._correcting = bool(on)
        self._stateful = _stateful_objects(self) if on else ()
        self._snap_plan = {}
        self._snapshot = None
        self._trial_args = None

    @property
    def can_correct(self) -> bool:
        """A step was taken with correction on and nothing changed the corner since."""
        return self._snapshot is not None

    def _drop_snapshot(self) -> None:
        """A command, setting or fault changed the corner after its step: that step stays as it was."""
        self._snapshot = None
        self._trial_args = None

    def correct(self, stroke_velocity_mean_mps: float) -> CornerOutput:
        """Redo the last :meth:`step` with the step-mean stroke velocity the vehicle realised [m/s].

        The state goes back to the snapshot taken before that step and the step is
        integrated again with ``stroke_velocity_mean_mps`` (same stroke, excitation
        velocity, length and semi-active inputs); returns the corrected output (also
        :attr:`last`). Needs :meth:`enable_correction` and one step since the last correction.
        """
        snap, args = self._snapshot, self._trial_args
        if snap is None or args is None:
            raise RuntimeError("correct: no step to correct (enable_correction() and step() first)")
        vbar = float(stroke_velocity_mean_mps)
        if not math.isfinite(vbar):
            raise ValueError(f"stroke_velocity_mean_mps: must be finite, got {stroke_velocity_mean_mps!r}")
        _restore_snapshot(snap)
        self._snapshot = self._trial_args = None
        x, v, dt, aux = args
        return self._advance(x, vbar, dt, aux, None, v)

    def step_pump(self, flow_m3ps: float, dt_s: float, outlet_pressure_Pa: float | None = None) -> CornerOutput:
        """Static-bench step (§6.1): an ideal flow source feeds the gerotor inlet, no cylinder.

        The outlet is held at ``outlet_pressure_Pa`` (bench accumulator; default the preload).
        ``force``/``stroke_velocity`` are the equivalent piston values of Eq. 3.19.
        """
        q = float(flow_m3ps)
        if not (math.isfinite(q) and q >= 0.0):
            raise ValueError(f"flow_m3ps: must be finite and >= 0, got {flow_m3ps!r}")
        v = q / self.A_r
        return self._advance(0.0, v, float(dt_s), None, outlet_pressure_Pa or self.circuit.accumulator.p0, v)

    # -- internals ---------------------------------------------------------------------------
    def _gas_energy(self) -> float:
        return self.circuit.accumulator.stored_work(self.v_gas)

    def _cylinder(self, v: float, dt: float, p_a: float) -> _CylinderStep:
        """Phase-averaged cylinder quantities over the step (cavitation aware).

        Returns (q_in, f_normal, pc_avg, pr_void_frac, q_base, loss_valves, dv_cav, slope_valves).
        ``q_in`` is the mean flow into the pump-inlet node; ``f_normal`` the fraction of the
        step in normal (non-void) operation; pressures of the normal part are completed later.
        """
        p_vap = self.p_vap
        if v >= 0.0:
            d = self.A_p * v
            q_max = self._base_refill(p_a - p_vap) if p_a > p_vap else 0.0
            if self.v_cav <= 0.0 and d <= q_max:
                dp_bv, s_bv = self.circuit.base_valve.drop_and_slope(d)
                # normal rebound: compression chamber refilled through the base valve
                return _CylinderStep(self.A_a * v, 1.0, p_a - dp_bv, 0.0, d, d * dp_bv, 0.0, self.A_p * self.A_p * s_bv)
            rate = d - q_max  # growth of the void [m³/s]
            f_cav = 1.0
            if rate < 0.0 and self.v_cav + rate * dt < 0.0:
                f_cav = self.v_cav / (-rate * dt)
            dp_bv, s_bv = self.circuit.base_valve.drop_and_slope(d)
            pc = f_cav * p_vap + (1.0 - f_cav) * (p_a - dp_bv)
            q_b = f_cav * q_max + (1.0 - f_cav) * d
            loss = f_cav * q_max * (p_a - p_vap) + (1.0 - f_cav) * d * dp_bv
            return _CylinderStep(
                self.A_a * v, 1.0, pc, 0.0, q_b, loss, f_cav * rate * dt, (1.0 - f_cav) * self.A_p**2 * s_bv
            )
        u = -v
        if self.v_cav > 0.0:
            q_max = self._base_refill(p_a - p_vap) if p_a > p_vap else 0.0
            rate = -(self.A_r * u + q_max)
            f_cav = min(1.0, self.v_cav / (-rate * dt))
        else:
            f_cav = 0.0
            q_max = 0.0
            rate = 0.0
        d = self.A_p * u
        dp_pv, s_pv = self.circuit.piston_valve.drop_and_slope(d)
        f_n = 1.0 - f_cav
        # pc here is the valve drop above P_r for the normal part (completed by the caller)
        return _CylinderStep(
            f_n * self.A_r * u,
            f_n,
            dp_pv,
            f_cav,
            f_cav * q_max,
            f_n * d * dp_pv + f_cav * q_max * (p_a - p_vap),
            f_cav * rate * dt,
            f_n * self.A_p**2 * s_pv,
        )

    def _advance(
        self, x: float, v: float, dt: float, aux: Any, bench_outlet: float | None, v_exc: float
    ) -> CornerOutput:
        """One step with the step-mean stroke velocity ``v``; ``v_exc`` is the excitation's velocity."""
        c = self.circuit
        V_g = self.V_g
        bench = bench_outlet is not None
        if bench:
            p_a = float(bench_outlet)  # type: ignore[arg-type]
            q_in, f_n, pc_x, f_void, q_b, loss_valves, dv_cav, s_valves = (
                v * self.A_r,
                1.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
            )
        else:
            p_a0 = c.accumulator.pressure(self.v_gas)
            q_in, f_n, pc_x, f_void, q_b, loss_valves, dv_cav, s_valves = self._cylinder(v, dt, p_a0)
            # accumulator at the step midpoint (the reservoir gains q_in, loses the base refill q_b)
            p_a = c.accumulator.pressure(self.v_gas + 0.5 * (q_b - q_in) * dt)
        sm = self.state_machine
        bridge = sm.bridge_on if sm is not None else (self._bridge_forced is not False and not self._fault_forces_off())
        omega0 = self.omega
        law_aux = None
        if aux is not None:
            from regen_suspension.control.laws import LawInputs

            law_aux = LawInputs(body_velocity_mps=aux[0], hub_velocity_mps=aux[1])
        if self.fidelity == "fast":
            r = self._rotor_fast(q_in, omega0, dt, bridge, law_aux)
        else:
            r = self._rotor_detailed(q_in, omega0, dt, bridge, law_aux, p_a)
        (
            omega1,
            omega_m,
            dp_g,
            dH,
            t_m,
            t_loss,
            dout,
            _p_el,
            slope_omega,
            e_oil_delta,
            q_out,
            p_mech,
            l_node,
            l_torque,
        ) = r
        self.omega = omega1
        # split of the pump-inlet node loss (leakage / relief / freewheel) at the mean ΔP_g
        q_rv = c.relief_flow(dp_g) if dp_g > c.params.relief_dp_Pa else 0.0
        q_fw = c.freewheel_flow(-dp_g) if dp_g < 0.0 else 0.0
        l_rv = q_rv * dp_g
        l_fw = -q_fw * dp_g
        l_leak = l_node - l_rv - l_fw
        q_leak = l_leak / dp_g if (dp_g > 1.0 or dp_g < -1.0) else c.pump.leakage(dp_g)[0]
        p_h = p_a + dp_g
        A_a, A_p, A_r = self.A_a, self.A_p, self.A_r
        # cylinder pressures and force (absolute, then relative to the static gas force)
        if bench:
            p_r = p_h
            p_c = p_a
            f_rep = A_r * dp_g  # Eq. 3.19: F = A_p·ΔP_g
            slope = A_r * A_r * dH * (1.0 - V_g * slope_omega)
        elif v >= 0.0:
            p_r = p_h
            p_c = pc_x
            f_rep = p_r * A_a - p_c * A_p + P_ATM_PA * A_r - self.f_static
            slope = A_a * A_a * dH * (1.0 - V_g * slope_omega) + s_valves
        else:
            p_r = f_n * p_h + f_void * self.p_vap
            p_c = f_n * (p_h + pc_x) + f_void * self.p_vap
            f_rep = p_r * A_a - p_c * A_p + P_ATM_PA * A_r - self.f_static
            slope = f_n * A_r * A_r * dH * (1.0 - V_g * slope_omega) + s_valves
        if bench:
            f_fric = 0.0
        else:
            # Eq. 2.14 with the sign smoothed
            th = math.tanh(v / self._f_vs)
            f_fric = self._f_c * v + self._f_st * th
            slope += self._f_c + self._f_st / self._f_vs * (1.0 - th * th)
        force = f_rep + f_fric
        # volumes
        if not bench:
            v_cav = self.v_cav + dv_cav
            self.v_cav = v_cav if v_cav > CAVITY_RESIDUE_M3 else 0.0
            self.v_gas += (q_b - q_out) * dt
            self.stroke_integral += v * dt
        # powers (step means)
        p_damper = force * v
        p_hyd = dp_g * q_in
        p_fric = f_fric * v
        p_dc = dout.power_dc
        p_em = t_m * omega_m
        p_load = dout.power_load
        # electrical losses as the drive reports them
        loss_el = (
            dout.power_loss_copper
            + dout.power_loss_inverter_conduction
            + dout.power_loss_inverter_switching
            + p_load
            + (dout.power_loss_control_supply if self._ctrl_from_bus else 0.0)
        )
        losses = loss_valves + p_fric + l_node + l_torque + loss_el
        # energies
        self.e_mech += (p_hyd if bench else p_damper) * dt
        self.e_hyd += p_hyd * dt
        self.e_dc += p_dc * dt
        self.e_loss += losses * dt
        self.e_load += p_load * dt
        self.k += 1
        self.time_s += dt
        self._e_oil += e_oil_delta
        e_stored = 0.5 * self.J * omega1 * omega1 - self.e_kin + dout.magnetic_energy - self._e_mag0 + self._e_oil
        if not bench:
            e_stored += (
                c.accumulator.stored_work(self.v_gas)
                - self.e_gas0
                + (c.accumulator.p0 - P_ATM_PA) * A_r * self.stroke_integral
                + (P_ATM_PA - self.p_vap) * self.v_cav
            )
        residual = self.e_mech - self.e_dc - self.e_loss - e_stored
        # efficiencies (Eq. 2.16-2.19)
        q_g = V_g * omega_m + q_leak
        t_h = V_g * dp_g
        eta_v = V_g * omega_m / q_g if q_g > 1e-9 else _NAN
        eta_hm = t_m / t_h if t_h > 1e-6 else _NAN
        eta_e = p_dc / p_em if p_em > 1e-6 else _NAN
        eta_t = p_dc / (dp_g * q_g) if dp_g * q_g > 1e-6 else _NAN
        flags = 0
        if self._faults:
            self._tick_faults(dt)
            for code in self._faults:
                flags |= 1 << code
        if self.thermal is not None:
            acc = self._th_acc
            w = omega_m
            acc[0] += dt
            acc[1] += (dout.power_loss_copper + self._th_k[0] * w + self._th_k[1] * w * w) * dt
            acc[2] += self._th_k[2] * w * w * dt
            if acc[0] >= self.thermal_update_s:
                self._temps = self.thermal.step(acc[0], acc[1] / acc[0], acc[2] / acc[0], 0.0)
                acc[0] = acc[1] = acc[2] = 0.0
                t_w = self._temps[0]
                if abs(t_w - self._r_temp_C) > self._r_step_K:
                    self._set_winding_temperature(t_w)
        if sm is not None:
            i_pk = dout.current_amplitude_peak
            v_dc = dout.dc_bus_voltage
            t_w, t_mag = self._temps[0], self._temps[1]
            # the state machine only needs a full evaluation when something may be active
            if (
                sm._injected
                or sm._measured
                or i_pk > self._i_trip
                or v_dc > self._v_trip
                or t_w > self._tw_trip
                or t_mag > self._tm_trip
            ):
                sm.update(dt, i_pk, t_w, t_mag, v_dc, True)
                flags |= sm.fault_flags
            state = sm._state
        else:
            state = self.state
        cav = (not bench) and (self.v_cav > 0.0 or f_void > 0.0 or dv_cav > CAVITY_RESIDUE_M3 or p_r < self.p_vap)
        if cav:
            flags |= _CAVITATION_BIT
        if q_rv > 0.0:
            flags |= _OVERPRESSURE_BIT
        # positional (keywords cost ~2 µs per step); test_corner_output_fields_are_placed_by_name pins the order
        out = CornerOutput(
            int(state),
            self._damping_mode,
            self.k,
            dt,
            x,
            v_exc,
            # the reply: the step's force linearised about the excitation's velocity, F̄ + s·(v_k − v̄)
            force + slope * (v_exc - v),
            slope,
            f_fric,
            p_r,
            p_c,
            p_a,
            dp_g,
            q_g,
            q_leak,
            self.v_gas,
            cav,
            q_rv > 0.0,
            dp_g < 0.0 and omega_m > 0.0,
            omega1,
            dout.speed_estimate,
            dout.electrical_angle,
            t_h,
            t_m,
            t_loss,
            dout.i_d,
            dout.i_q,
            dout.i_d_ref,
            dout.i_q_ref,
            dout.v_d,
            dout.v_q,
            dout.v_d_ref,
            dout.v_q_ref,
            dout.dc_bus_voltage,
            dout.dc_bus_current,
            dout.regenerative,
            dout.voltage_limited,
            dout.current_limited,
            p_damper,
            p_hyd,
            p_mech,
            p_em,
            p_dc,
            loss_valves,
            p_fric,
            l_leak,
            l_torque,
            dout.power_loss_copper,
            dout.power_loss_inverter_conduction,
            dout.power_loss_inverter_switching,
            dout.power_loss_control_supply,
            p_load,
            eta_v,
            eta_hm,
            eta_e,
            eta_t,
            *self._temps,
            self.e_hyd if bench else self.e_mech,
            self.e_dc,
            self.e_loss,
            self.e_load,
            flags,
            q_rv,
            q_fw,
            self.v_cav,
            l_rv,
            l_fw,
            self.e_mech,
            e_stored,
            residual,
            self.e_hyd,
            force,
            v,
        )
        self.last = out
        return out

    def _drive_step(self, omega: float, dt: float, bridge: bool, law_aux: Any) -> Any:
        # positional arguments: the cheapest call on the hot path
        if law_aux is None:
            return self.drive.step(omega, dt, bridge)
        return self.drive.step(omega, dt, bridge, law_aux)

    def _rotor_fast(self, q_in: float, omega0: float, dt: float, bridge: bool, law_aux: Any) -> _RotorStep:
        """Implicit midpoint on Ω with the quasi-static node ``ΔP_g = H(q_in − V_g·Ω)``."""
        V_g = self.V_g
        a = 2.0 * self.J / dt
        node = self._node_eval
        t_st, w_s, c_m, c_2 = self._tl
        vg2 = V_g * V_g
        tanh = math.tanh
        # predictor: drive torque linearised about the previous evaluation (Newton, 2 iterations)
        t0, k0 = self._t_pred, self._k_pred
        # (one Newton iteration from Ω_0: linearly implicit)
        wm = omega0
        dp, dH = node(q_in - V_g * wm)
        th = tanh(wm / w_s)
        # T_loss = T_st·tanh(Ω/ω_s) + c_m·Ω + c_2·Ω|Ω|
        g = -V_g * dp + t0 + t_st * th + c_m * wm + c_2 * wm * wm
        dg = a + vg2 * dH + k0 + t_st / w_s * (1.0 - th * th) + c_m + 2.0 * c_2 * wm
        wm -= g / dg
        if wm < 0.0:
            wm = 0.0
        dout = self._drive_step(wm, dt, bridge, law_aux)
        t_m = dout.torque_Nm
        k_m = dout.dtorque_domega
        w_eval = wm
        # corrector: the drive's torque over the step (one Newton iteration)
        dp, dH_c = node(q_in - V_g * wm)
        th = tanh(wm / w_s)
        g = a * (wm - omega0) - V_g * dp + t_m + t_st * th + c_m * wm + c_2 * wm * abs(wm)
        dg = a + vg2 * dH_c + t_st / w_s * (1.0 - th * th) + c_m + 2.0 * c_2 * abs(wm) + k_m
        wm -= g / dg
        omega1 = 2.0 * wm - omega0
        dp, dH = node(q_in - V_g * wm)
        if omega1 < 0.0:
            # the rotor stops within the step: Coulomb friction holds it (pump turns one way)
            omega1 = 0.0
            wm = 0.5 * omega0
            dp, dH = node(q_in - V_g * wm)
            tls = V_g * dp - t_m + a * omega0 * 0.5 if wm > 0.0 else 0.0
        else:
            # the loss torque that closes the discrete rotor balance (equal to T_loss(Ω_m) to Newton accuracy)
            tls = V_g * dp - t_m - a * (wm - omega0)
        self._t_pred, self._k_pred = t_m, k_m
        # dΩ_m/dq_in of the discrete rotor balance, with the node slope of the final Ω_m in the
        # numerator and the denominator: 0 <= V_g·slope_omega < 1, so the force slope stays
        # positive where H' jumps between the corrector's point and the final one (at a check
        # or relief valve the stale H' gave -1e7 N·s/m and a -290 kN reply once a road run)
        slope_omega = V_g * dH / (dg + vg2 * (dH - dH_c))
        return _RotorStep(
            omega1,
            wm,
            dp,
            dH,
            t_m,
            tls,
            dout,
            t_m * w_eval,
            slope_omega,
            0.0,
            q_in,
            V_g * dp * wm,
            (q_in - V_g * wm) * dp,
            tls * wm,
        )

    def _rotor_detailed(
        self, q_in: float, omega0: float, dt: float, bridge: bool, law_aux: Any, p_a: float
    ) -> _RotorStep:
        """Compressible pump-inlet chamber (Eq. 2.9) + rotor, sub-stepped, linearly implicit midpoint."""
        c = self.circuit
        V_g = self.V_g
        n = max(1, math.ceil(dt / self.substep_s - 1e-9))
        h = dt / n
        C = self.C_high
        a_p = 2.0 * C / h
        a_w = 2.0 * self.J / h
        fwd = self._node_fwd
        tl = c.pump.torque_loss
        P = self.p_high
        w = omega0
        acc = [0.0] * 8  # dp·h, t_m·h, P_loss,torque·h, P_el·h, q_out·h, ΔE_oil, P_node·h, P_mech·h
        dout: Any = None
        t_prev, k_prev = self._t_pred, self._k_pred
        p_atm = P_ATM_PA
        for _ in range(n):
            r = 1.0 + (c.pump.ripple(self.theta) if self.ripple else 0.0)
            # predictor with the linearised drive torque
            Pm, wm = P, w
            for _ in range(2):
                q, dq = fwd.eval_slope(Pm - p_a)
                tls, dtl = tl(wm)
                e1 = a_p * (Pm - P) - (q_in - V_g * r * wm - q)
                e2 = a_w * (wm - w) - (V_g * r * (Pm - p_a) - (t_prev + k_prev * (wm - w)) - tls)
                j11, j12 = a_p + dq, V_g * r
                j21, j22 = -V_g * r, a_w + dtl + k_prev
                det = j11 * j22 - j12 * j21
                Pm -= (e1 * j22 - e2 * j12) / det
                wm -= (j11 * e2 - j21 * e1) / det
                if wm < 0.0:
                    wm = 0.0
            dout = self._drive_step(wm, h, bridge, law_aux)
            t_m = float(dout.torque_Nm)
            k_m = float(_get(dout, "dtorque_domega", 0.0))
            w_eval = wm
            # corrector with the actual torque
            q, dq = fwd.eval_slope(Pm - p_a)
            tls, dtl = tl(wm)
            e1 = a_p * (Pm - P) - (q_in - V_g * r * wm - q)
            e2 = a_w * (wm - w) - (V_g * r * (Pm - p_a) - t_m - tls)
            j11, j12 = a_p + dq, V_g * r
            j21, j22 = -V_g * r, a_w + dtl + k_m
            det = j11 * j22 - j12 * j21
            Pm -= (e1 * j22 - e2 * j12) / det
            wm -= (j11 * e2 - j21 * e1) / det
            P1 = 2.0 * Pm - P
            w1 = 2.0 * wm - w
            dpm = Pm - p_a
            if w1 < 0.0:
                w1 = 0.0
                wm = 0.5 * w
            # loss torque and node flow that close the discrete balances (= T_loss(Ω_m), q(ΔP_m)
            # to Newton accuracy)
            tls = V_g * r * dpm - t_m - a_w * (wm - w)
            q_eff = q_in - V_g * r * wm - a_p * (Pm - P)
            acc[0] += dpm * h
            acc[1] += t_m * h
            acc[2] += tls * wm * h
            acc[3] += t_m * w_eval * h
            acc[4] += (V_g * r * wm + q_eff) * h
            acc[5] += 0.5 * C * ((P1 - p_atm) ** 2 - (P - p_atm) ** 2)
            acc[6] += q_eff * dpm * h
            acc[7] += V_g * r * wm * dpm * h
            self.theta = (self.theta + wm * h) % (2.0 * math.pi)
            P, w = P1, w1
            t_prev, k_prev = t_m, k_m
        self.p_high = P
        self._t_pred, self._k_pred = t_prev, k_prev
        dp_mean = acc[0] / dt
        omega_m = 0.5 * (omega0 + w)
        t_loss = acc[2] / dt / omega_m if omega_m > 1e-9 else 0.0
        dH = self.circuit.node_pressure(q_in - V_g * omega_m)[1]
        dg = 2.0 * self.J / dt + V_g * V_g * dH
        slope_omega = V_g * dH / dg
        return _RotorStep(
            w,
            omega_m,
            dp_mean,
            dH,
            acc[1] / dt,
            t_loss,
            dout,
            acc[3] / dt,
            slope_omega,
            acc[5],
            acc[4] / dt,
            acc[7] / dt,
            acc[6] / dt,
            acc[2] / dt,
        )

    def _fault_forces_off(self) -> bool:
        return self.state_machine is None and bool(_FORCES_OFF.intersection(self._faults))

    def _tick_faults(self, dt: float) -> None:
        if not self._faults:
            return
        done = []
        for code, rem in self._faults.items():
            rem -= dt
            if rem <= 0.0:
                done.append(code)
            else:
                self._faults[code] = rem
        for code in done:
            del self._faults[code]


class _FallbackState:
    READY = 1
    EXECUTING = 2
    FAULT = 3


def _state_value(state: Any) -> int:
    v = getattr(state, "value", state)
    return int(v)


def _sm_command(sm: Any, name: str) -> tuple[bool, Any, str]:
    if name == "enable":
        res = sm.enable()
    elif name == "idle":
        res = sm.force_idle()
    else:
        res = sm.fault_reset()
    return bool(res.accepted), res.state, str(res.message)


def _make_thermal(mod: Any, calibration: str, machine_path: str | None = None) -> Any:
    """The machine's thermal network of ``calibration`` (``config/machine.yaml``)."""
    return mod.ThermalNetwork(mod.load_thermal_params(calibration, machine_path))


class CoupledReply(NamedTuple):
    """One coupled step of a corner: what the vehicle gets and what the corner reports."""

    output: CornerOutput  #: the step as integrated with the predicted velocity (published state)
    force: float  #: reply force at the excitation's velocity, with the last step's impulse defect [N]
    slope: float  #: dF/dv of the reply [N·s/m]
    power_damper: float  #: this step's damper power plus the last step's correction [W]
    power_dc: float  #: this step's DC power plus the last step's correction [W]


class CorrectableCorner(Protocol):
    """What :class:`CouplingCorrector` steps: :class:`Corner` or the kernel-backed
    :class:`~regen_suspension.plant.kernel_corner.KernelCorner`."""

    def step(
        self,
        stroke_m: float,
        stroke_velocity_mps: float,
        dt_s: float,
        body_velocity_mps: float | None = None,
        hub_velocity_mps: float | None = None,
        stroke_acceleration_mps2: float = 0.0,
    ) -> CornerOutput: ...

    def enable_correction(self, on: bool = True) -> None: ...

    @property
    def can_correct(self) -> bool: ...

    def correct(self, stroke_velocity_mean_mps: float) -> CornerOutput: ...


class CouplingCorrector:
    """Steps a corner coupled to a vehicle and corrects each step with the motion realised.

    See the module docstring ("Coupling"). :meth:`close` redoes the previous step
    with ``v̄_real = (x_now − x_previous)/dt_previous`` (when ``continues``: the call is
    the step right after the previous one, and nothing changed the corner in
    between); :meth:`step` closes the previous step if that was not done and
    integrates the new one with the predicted velocity. The reply's force carries the
    previous step's impulse defect ``F̄(v̄_real) − (F_k + s·(v̄_real − v_k))``; its
    powers carry the previous step's correction, so that summed over a run they are
    the corrected energies (the last step of a run stays uncorrected).
    """

    def __init__(self, corner: CorrectableCorner) -> None:
        self.corner = corner
        corner.enable_correction()
        self._x = math.nan
        self._dt = 0.0
        self._trial: CornerOutput | None = None
        self._eps = 0.0
        self._d_e_pd = 0.0
        self._d_e_pdc = 0.0

    def reset(self) -> None:
        """Forget the last step (the next one starts a new run or follows a gap)."""
        self._trial = None
        self._eps = self._d_e_pd = self._d_e_pdc = 0.0
        self.corner.enable_correction()

    def close(self, stroke_m: float, continues: bool = True) -> CornerOutput | None:
        """Correct the previous step with the stroke now reached; the corrected output or None."""
        trial = self._trial
        self._trial = None
        if trial is None or not continues or not self.corner.can_correct:
            return None
        dt0 = self._dt
        vbar = (stroke_m - self._x) / dt0
        fixed = self.corner.correct(vbar)
        # what the vehicle applied over the last step: the reply's linearisation at v̄_real
        self._eps = fixed.force_mean - (trial.force + trial.force_slope * (vbar - trial.stroke_velocity))
        self._d_e_pd = (fixed.power_damper - trial.power_damper) * dt0
        self._d_e_pdc = (fixed.power_dc - trial.power_dc) * dt0
        return fixed

    def step(
        self,
        stroke_m: float,
        stroke_velocity_mps: float,
        dt_s: float,
        body_velocity_mps: float | None,
        hub_velocity_mps: float | None,
        stroke_acceleration_mps2: float,
        continues: bool = True,
    ) -> CoupledReply:
        """The coupled step (arguments as :meth:`Corner.step`)."""
        if self._trial is not None:
            self.close(stroke_m, continues)
        out = self.corner.step(
            stroke_m, stroke_velocity_mps, dt_s, body_velocity_mps, hub_velocity_mps, stroke_acceleration_mps2
        )
        eps, d_pd, d_pdc = self._eps, self._d_e_pd / dt_s, self._d_e_pdc / dt_s
        self._eps = self._d_e_pd = self._d_e_pdc = 0.0
        self._x, self._dt, self._trial = stroke_m, dt_s, out
        return CoupledReply(out, out.force + eps, out.force_slope, out.power_damper + d_pd, out.power_dc + d_pdc)


_HYDRAULICS = TwinTubeCircuit.__module__


def _stateful_objects(root: Any) -> tuple[Any, ...]:
    """``root`` and the project objects reachable from it that hold state (not parameters, enums, frozen records).

    test/unit/plant/test_coupling.py pins that a snapshot of these restores everything a step changes.
    """
    seen: dict[int, Any] = {}

    def walk(o: Any) -> None:
        mod = type(o).__module__
        # hydraulic components are parameter objects (nothing in them changes in a step)
        if id(o) in seen or not mod.startswith("regen_suspension") or mod == _HYDRAULICS or isinstance(o, enum.Enum):
            return
        if getattr(o, "__dict__", None) is None:
            return
        params = getattr(o, "__dataclass_params__", None)
        if params is not None and params.frozen:
            return
        seen[id(o)] = o
        for v in vars(o).values():
            if isinstance(v, (list, tuple)):
                for item in v:
                    walk(item)
            else:
                walk(v)

    walk(root)
    return tuple(seen.values())


def _needs_copy(v: Any) -> bool:
    """True for attribute values a step updates in place (containers, arrays, slotted records)."""
    if isinstance(v, (float, int, bool, str, complex, tuple, frozenset, enum.Enum)) or v is None or callable(v):
        return False
    t = type(v)
    if t is dict or t is list or t is set:
        return True
    if hasattr(v, "__array__"):
        return False  # numpy state is replaced by assignment, never updated in place (the thermal network)
    # project objects with a __dict__ have their own snapshot entry (or are parameters)
    params = getattr(t, "__dataclass_params__", None)
    return hasattr(t, "__slots__") and params is not None and not params.frozen


def _dup(v: Any) -> Any:
    t = type(v)
    if t is dict:
        if not v:
            return {}
        return {k: copy.copy(x) if _needs_copy(x) or hasattr(x, "__dict__") else x for k, x in v.items()}
    if t is list or t is set:
        return v.copy()
    dup = getattr(v, "copy", None)  # records with their own cheap copy (DriveEnergy.copy)
    return dup() if dup is not None else copy.copy(v)


#: the corner's own bookkeeping of the correction and its last output: restored by reference
_NOT_COPIED = frozenset(("_snap_plan", "_snapshot", "_trial_args", "_stateful", "last"))

Snapshot = list[tuple[Any, dict[str, Any], tuple[str, ...]]]


def _take_snapshot(objs: tuple[Any, ...], plan: dict[int, tuple[int, tuple[str, ...]]]) -> Snapshot:
    """Copies of the objects' attribute dicts; ``plan`` caches per object which values to duplicate."""
    snap = []
    for o in objs:
        d = o.__dict__.copy()
        p = plan.get(id(o))
        if p is None or p[0] != len(d):
            p = (len(d), tuple(k for k, v in d.items() if k not in _NOT_COPIED and _needs_copy(v)))
            plan[id(o)] = p
        for k in p[1]:
            d[k] = _dup(d[k])
        snap.append((o, d, p[1]))
    return snap


def _restore_snapshot(snap: Snapshot) -> None:
    for o, d, _ in snap:
        o.__dict__.clear()
        o.__dict__.update(d)


class DamperAdapter:
    """Makes a :class:`Corner` follow the vehicle's damper protocol (arrays of one corner).

    ``step(stroke_m, stroke_velocity_mps, dt_s, stroke_acceleration_mps2=None) ->
    (force_N, dforce_dv_Nspm)`` with arrays shaped ``(..., n_corners)`` or scalars;
    keeps the last :class:`CornerOutput` of each corner.
    """

    def __init__(self, corners: Corner | list[Corner]) -> None:
        self.corners = corners if isinstance(corners, list) else [corners]
        self.outputs: list[CornerOutput | None] = [None] * len(self.corners)
        self.couplers = [CouplingCorrector(c) for c in self.corners]

    def reset_coupling(self) -> None:
        """Forget the last step (a new run starts: its first step is not a continuation)."""
        for cc in self.couplers:
            cc.reset()

    #: :func:`regen_suspension.physics.vehicle.simulate` passes ``stroke_acceleration_mps2``.
    accepts_stroke_acceleration = True

    def step(
        self, stroke_m: Any, stroke_velocity_mps: Any, dt_s: float, stroke_acceleration_mps2: Any = None
    ) -> tuple[Any, Any]:
        """Step every corner; ``stroke_acceleration_mps2`` (same shape, + extension) or None (0)."""
        import numpy as np

        x = np.asarray(stroke_m, dtype=float).reshape(-1)
        v = np.asarray(stroke_velocity_mps, dtype=float).reshape(-1)
        if x.size != len(self.corners):
            raise ValueError(f"stroke_m: expected {len(self.corners)} corner(s), got shape {np.shape(stroke_m)}")
        acc = (
            np.zeros(x.size)
            if stroke_acceleration_mps2 is None
            else np.broadcast_to(np.asarray(stroke_acceleration_mps2, dtype=float).reshape(-1), x.shape)
        )
        f = np.empty(x.size)
        s = np.empty(x.size)
        for i, cc in enumerate(self.couplers):
            r = cc.step(float(x[i]), float(v[i]), dt_s, None, None, float(acc[i]))
            self.outputs[i] = r.output
            f[i] = r.force
            s[i] = r.slope
        shape = np.shape(stroke_m)
        return f.reshape(shape), s.reshape(shape)


def corner_output_fields() -> tuple[str, ...]:
    """Names of the :class:`CornerOutput` fields in order."""
    return tuple(f.name for f in fields(CornerOutput))
