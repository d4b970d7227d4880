"""The corner's machine drive: SPM machine + power stage + field-oriented control (thesis §5.1-5.2).

Contract used by the corner (``regen_suspension.plant.corner``)
------------------------------------------------------------------
::

    from regen_suspension.plant.drive import DriveOutput, make_drive
    from regen_suspension.physics.machine import load_machine_params
    from regen_suspension.control.laws import DampingCommand, LawInputs

    drive = make_drive(load_machine_params("prototype"), "fast")      # or "detailed"
    drive.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=1.0))
    out = drive.step(omega_radps, dt_s, bridge_on=sm.bridge_on, aux=LawInputs(body_v, hub_v))

``step`` integrates the electrical state over ``dt_s`` at constant mechanical
speed ``omega_radps`` (>= 0; negative values are taken as 0, the rectified pump
turns one way) and returns a :class:`DriveOutput` whose fields are averages over
the step (powers, torque, currents, voltages) or end-of-step values (angle,
speed estimate). ``out.torque_Nm`` is the braking torque on the rotor
(+ opposes rotation); ``out.dtorque_domega`` its slope dT_m/dOmega for the
corner's implicit coupling. ``aux`` (:class:`~regen_suspension.control.laws.LawInputs`)
carries body and hub velocity, needed only by skyhook/groundhook. ``bridge_on``
is ``state is EXECUTING``: with the bridge off (or a passive power stage) no
law applies and the MOSFET body diodes form a diode bridge into the DC bus,
which conducts only above ≈ 14 krpm (:func:`~regen_suspension.physics.machine.diode_bridge_onset_speed`).

Energy: ``drive.energy`` (:class:`DriveEnergy`) accumulates every term and
``drive.magnetic_energy`` is the stored 3/4 L |i|^2, so that
``E_em = E_dc + E_load + E_copper + E_conduction + E_switching (+ E_control if bus-fed) + ΔE_L``.

Fidelities
----------
As scipy's ``OdeSolver``: the base class :class:`Drive` validates the inputs of
:meth:`Drive.step` once and calls the subclass's ``_step_impl``; :func:`make_drive`
(or :meth:`Drive.create`) picks the class by name (:data:`DRIVES`).

:class:`DetailedDrive` (``"detailed"``)
    Algorithm 1 at 40 kHz (:class:`~regen_suspension.control.foc.FocCurrentController`):
    phase currents → Clarke → Park (estimated angle) → PI on i_d, i_q with
    anti-windup → inverse Park → inverse Clarke → SVM duty cycles → averaged
    bridge. The outer loop (Algorithm 2) runs at 4 kHz on the Hall speed estimate
    after its 50 Hz low-pass (:class:`~regen_suspension.control.hall.HallEstimator`,
    §5.2.1). The machine is integrated exactly over each 25 µs PWM period with the
    voltage held.
:class:`FastDrive` (``"fast"``)
    An exact averaged current loop: with Omega constant over the step the
    machine + continuous PI loop is a 2-state complex-linear system
    (``i = i_d + j i_q`` and the integrator), solved in closed form (matrix
    exponential by its two eigenvalues, with exact step averages of i and |i|^2).
    The speed estimate that sets the reference is the same Hall estimator as in
    the detailed mode, run by events over the step's PWM samples
    (:meth:`~regen_suspension.control.hall.HallEstimator.advance`). Its lag (above
    all after the rectified pump stops, when current keeps flowing on a stale
    estimate at no shaft power) costs several % of the battery-side energy at road
    currents, so the true speed must not be used. The angle is the true one (the
    Hall-angle ripple adds ≈ 0.5 % to mean |i| in the detailed mode; not
    modelled). Steady voltage saturation switches to the voltage-limited plant;
    transient saturation within a step is not resolved.

Power stages (:class:`PowerStage`): ``"inverter"`` (the MPPM, default),
``"diode_bridge"`` (road-test rectifier into ``load_resistance_ohm``) and
``"shunt"`` (resistor ``load_resistance_ohm`` across each phase, Eq. 2.2-2.3).
The passive stages ignore the law and ``bridge_on``.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass, fields
from enum import StrEnum
from typing import Any, ClassVar, NamedTuple

from regen_suspension.control.foc import FocCurrentController
from regen_suspension.control.hall import HallEstimator
from regen_suspension.control.laws import DampingCommand, LawInputs, reference_current
from regen_suspension.physics.diode_bridge import overlap_lookup
from regen_suspension.physics.machine import POWER_STAGES, RPM_PER_RADPS, MachineParams, diode_bridge_equivalent

__all__ = [
    "DRIVES",
    "FIDELITIES",
    "DetailedDrive",
    "Drive",
    "DriveEnergy",
    "DriveOutput",
    "FastDrive",
    "PowerStage",
    "make_drive",
]

_SQRT3 = math.sqrt(3.0)
_TWO_PI = 2.0 * math.pi


class PowerStage(StrEnum):
    """The power stage between the machine terminals and the DC bus (values: :data:`~regen_suspension.physics.machine.POWER_STAGES`)."""

    INVERTER = "inverter"  # the MPPM's MOSFET bridge (FOC when on, body diodes when off)
    DIODE_BRIDGE = "diode_bridge"  # road-test rectifier into a load resistor
    SHUNT = "shunt"  # a resistor across each phase

    @classmethod
    def parse(cls, name: str | PowerStage) -> PowerStage:
        """The stage named ``name``.

        Raises
        ------
        ValueError
            Unknown name (message names ``power_stage`` and the known stages).
        """
        if isinstance(name, PowerStage):
            return name
        try:
            return cls(name)
        except ValueError:
            raise ValueError(f"power_stage: must be one of {', '.join(POWER_STAGES)}, got {name!r}") from None


_INVERTER = PowerStage.INVERTER
_DIODE_BRIDGE = PowerStage.DIODE_BRIDGE
_SHUNT = PowerStage.SHUNT


# --------------------------------------------------------------------- outputs
@dataclass(slots=True)
class DriveOutput:
    """Result of one :meth:`Drive.step`; averages over the step unless noted.

    Field names equal regen_suspension_msgs/CornerState where the message has the
    quantity; the message's own names are available as read-only aliases
    (``torque_machine``, ``current_d``, ``voltage_q``, ``pump_speed_estimate``, ...).
    Signs: generator convention (``i_q > 0`` brakes), powers + from shaft to battery,
    losses >= 0.
    """

    torque_Nm: float  # T_m = 3/2 K_e i_q, braking, + opposes rotation [N·m]
    dtorque_domega: float  # dT_m/dOmega at the operating point [N·m·s/rad]
    i_d: float  # [A]
    i_q: float  # [A], + braking
    i_d_ref: float  # [A]
    i_q_ref: float  # [A]
    v_d: float  # bridge (SVM) output voltage, d [V]
    v_q: float  # [V]
    v_d_ref: float  # PI output before the voltage limit [V]
    v_q_ref: float  # [V]
    electrical_angle: float  # true θ_e at the end of the step, wrapped to [0, 2π) [rad]
    electrical_angle_estimate: float  # Hall estimate at the end (= true angle in fast mode) [rad]
    speed_estimate: float  # Hall speed after the 50 Hz low-pass, end of step (both modes) [rad/s]
    dc_bus_voltage: float  # [V]
    dc_bus_current: float  # + into the battery (charging) [A]
    charging: bool  # P_dc > 0
    power_electromagnetic: float  # P_em = T_m Omega [W]
    power_terminal: float  # 3/2 v·i at the machine terminals [W]
    power_dc: float  # P_dc = V_dc I_dc, + charging [W]
    power_loss_copper: float  # 3/2 R |i|^2 [W]
    power_loss_inverter_conduction: float  # MOSFET/wiring or diode conduction [W]
    power_loss_inverter_switching: float  # [W]
    power_loss_control_supply: float  # control electronics (from 12 V unless bus-fed) [W]
    power_load: float  # shunt or diode-bridge resistor [W]
    power_magnetic: float  # d/dt of 3/4 L |i|^2 [W]
    magnetic_energy: float  # 3/4 L |i|^2 at the end [J]
    current_amplitude_peak: float  # max |i_dq| seen in the step (overcurrent detection) [A]
    i_d_end: float  # [A]
    i_q_end: float  # [A]
    regenerative: bool  # terminal power >= 0 (Fig. 2.9 regenerative region)
    voltage_limited: bool  # |v_dq| reached V_dc/sqrt(3)
    current_limited: bool  # |i_ref| saturated at the current limit
    diode_conducting: bool  # the (body-)diode bridge conducted
    damping_mode: str  # law in force, or "bridge_off" / "diode_bridge" / "shunt_stage"

    @property
    def torque_machine(self) -> float:
        return self.torque_Nm

    @property
    def current_d(self) -> float:
        return self.i_d

    @property
    def current_q(self) -> float:
        return self.i_q

    @property
    def current_d_ref(self) -> float:
        return self.i_d_ref

    @property
    def current_q_ref(self) -> float:
        return self.i_q_ref

    @property
    def voltage_d(self) -> float:
        return self.v_d

    @property
    def voltage_q(self) -> float:
        return self.v_q

    @property
    def voltage_d_ref(self) -> float:
        return self.v_d_ref

    @property
    def voltage_q_ref(self) -> float:
        return self.v_q_ref

    @property
    def pump_speed_estimate(self) -> float:
        return self.speed_estimate

    # short aliases
    @property
    def omega_estimate(self) -> float:
        return self.speed_estimate

    @property
    def theta_e(self) -> float:
        return self.electrical_angle

    @property
    def v_dc(self) -> float:
        return self.dc_bus_voltage

    @property
    def i_dc(self) -> float:
        return self.dc_bus_current

    def as_dict(self) -> dict[str, Any]:
        """All fields as a dict."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(slots=True)
class DriveEnergy:
    """Energies accumulated since the last reset [J]."""

    electromagnetic: float = 0.0
    dc: float = 0.0
    copper: float = 0.0
    inverter_conduction: float = 0.0
    inverter_switching: float = 0.0
    control_supply: float = 0.0
    control_supply_from_bus: float = 0.0
    load: float = 0.0
    magnetic_change: float = 0.0

    def copy(self) -> DriveEnergy:
        """An independent copy (the corner's step snapshot takes one per step)."""
        return DriveEnergy(
            self.electromagnetic,
            self.dc,
            self.copper,
            self.inverter_conduction,
            self.inverter_switching,
            self.control_supply,
            self.control_supply_from_bus,
            self.load,
            self.magnetic_change,
        )

    @property
    def losses(self) -> float:
        """Every electrical loss including the control supply [J]."""
        return self.copper + self.inverter_conduction + self.inverter_switching + self.control_supply

    def balance_residual(self) -> float:
        """E_em - (E_dc + E_load + E_cu + E_cond + E_sw + E_ctrl,bus + ΔE_L), ≈ 0 [J]."""
        return self.electromagnetic - (
            self.dc
            + self.load
            + self.copper
            + self.inverter_conduction
            + self.inverter_switching
            + self.control_supply_from_bus
            + self.magnetic_change
        )


def _psi(mu_h: complex, exp_mu_h: complex) -> complex:
    """(e^{μh} - 1)/(μh), stable for small μh."""
    if abs(mu_h) < 1e-6:
        return 1.0 + 0.5 * mu_h
    return (exp_mu_h - 1.0) / mu_h


def _expm1c(z: complex) -> complex:
    """e^z - 1 for complex z, without cancellation for small |z|."""
    if abs(z) < 1e-3:
        return z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z * (1.0 / 24.0 + z / 120.0))))
    return cmath.exp(z) - 1.0


def _diode_turn_off(i0: complex, E: float, V_0: float, Z: complex, L: float) -> tuple[float, complex]:
    """When the diode bridge brings the current to zero → (t* [s], unit voltage direction), (inf, 0) if never.

    With the bridge voltage ``V_0 u`` held, L di/dt = jE - Z i - V_0 u gives
    i(t) = i0 (e^{μ(t*-t)} - 1)/(e^{μt*} - 1) (μ = Z/L), zero at t*, iff
    V_0 u = jE + L i0 κ(t*), κ(t) = μ/(e^{μt} - 1); t* is the first root of
    |jE + L i0 κ(t)| = V_0 (it exists below the onset speed, E < V_0). Newton on
    1/|w| (near-linear in t) from the root of the first-order κ ≈ 1/t - μ/2.
    Used only on the turn-off steps, never on the bridge-on path.
    """
    mu = Z / L
    Li0 = L * i0
    A2 = Li0.real * Li0.real + Li0.imag * Li0.imag
    if A2 == 0.0 or not V_0 > 0.0:
        return math.inf, 0j
    # first order: |L i0 s + c| = V_0, s = 1/t, c = jE - Z i0/2
    c = 1j * E - 0.5 * Z * i0
    b = (Li0 * c.conjugate()).real
    cc = c.real * c.real + c.imag * c.imag - V_0 * V_0
    disc = b * b - A2 * cc
    s = (-b + math.sqrt(disc)) / A2 if disc >= 0.0 else 0.0
    t = 1.0 / s if s > 0.0 else math.sqrt(A2) / V_0
    inv_V = 1.0 / V_0
    for _ in range(40):
        kappa = mu / _expm1c(mu * t)
        w = 1j * E + Li0 * kappa
        aw = abs(w)
        # d/dt 1/|w| = -Re(conj(w) w')/|w|^3, w' = L i0 κ' = -L i0 κ (κ + μ)
        slope = (w.conjugate() * Li0 * kappa * (kappa + mu)).real / (aw * aw * aw)
        if not slope > 0.0:
            return math.inf, 0j
        dt = (inv_V - 1.0 / aw) / slope
        t_new = t + dt
        if not t_new > 0.0:
            t_new = 0.5 * t
        elif t_new > 4.0 * t:
            t_new = 4.0 * t
        if abs(t_new - t) <= 1e-13 * t:
            t = t_new
            w = 1j * E + Li0 * mu / _expm1c(mu * t)
            return t, w / abs(w)
        t = t_new
    return math.inf, 0j


# ------------------------------------------------------------ solver results
class _Linear(NamedTuple):
    """Exact response of L di/dt = -Z (i - i_ss) over a step h (:meth:`Drive._linear1`)."""

    i_end: complex  # i(h) [A]
    i_avg: complex  # mean i [A]
    i_mid: complex  # i(h/2) [A]
    mean_i2: float  # mean |i|^2 [A^2]
    mean_exp: complex  # mean of e^{λt} over the step [-]


class _DiodeStep(NamedTuple):
    """The averaged diode bridge over one macro step (:meth:`Drive._diode`)."""

    i_end: complex  # [A]
    i_avg: complex  # [A]
    mean_i2: float  # [A^2]
    di_avg_domega: complex  # d i_avg / dOmega [A·s/rad]
    conducting: bool  # the diodes conducted
    v_avg: complex  # mean terminal voltage [V]
    mean_abs: float  # mean |i| [A]
    i_peak: float  # max |i| [A]


# The diode bridge over one PWM period (:meth:`Drive._diode_period`), a plain tuple on purpose:
# it is built once per PWM period, and a NamedTuple costs 0.3 µs there (+20 % on a bridge-off
# detailed step). Fields, pinned in test/unit/test_drive_output.py: (i_end [A], mean i [A],
# mean |i|^2 [A^2], mean |i| [A], mean terminal voltage [V], terminal power 3/2 mean v·i [W]).
_DiodePeriod = tuple[complex, complex, float, float, complex, float]


# ------------------------------------------------------------------------ Drive
class Drive:
    """Base class of the drives: machine + power stage + FOC, stepped at constant speed per step.

    :func:`make_drive` (or :meth:`create`, or ``Drive(params, fidelity=...)``) builds
    the subclass of a fidelity, :class:`FastDrive` or :class:`DetailedDrive`. The
    public :meth:`step` validates its inputs once and calls ``_step_impl``;
    settings (:meth:`set_law`, :meth:`set_power_stage`, :meth:`set_winding_temperature`)
    precompute what the step needs.

    Parameters
    ----------
    params
        Machine/inverter/controller parameters.
    power_stage
        ``"inverter"`` (default), ``"diode_bridge"`` or ``"shunt"`` (or a :class:`PowerStage`).
    load_resistance_ohm
        Resistor of the passive stages (required for them) [ohm].
    transmission_ratio_m_per_rad
        The corner's tau; overrides ``params.transmission_ratio_m_per_rad`` [m/rad].
    fidelity
        Only with ``Drive(...)``: the subclass to build (``"fast"`` by default); on a
        subclass it must be that class's fidelity.

    Raises
    ------
    ValueError
        Unknown fidelity, unknown stage, missing or invalid resistance.
    """

    #: Name of the fidelity (key in :data:`DRIVES`).
    fidelity: ClassVar[str] = ""
    #: True: ``electrical_angle_estimate`` is the Hall angle, else the true angle.
    _reports_hall_angle: ClassVar[bool] = False

    def __new__(cls, params: MachineParams, *args: Any, fidelity: str | None = None, **kwargs: Any) -> Drive:
        """``Drive(params, fidelity=...)`` builds the subclass of ``fidelity`` (default ``"fast"``)."""
        if cls is Drive:
            cls = _drive_class("fast" if fidelity is None else fidelity)
        return super().__new__(cls)

    def __init__(
        self,
        params: MachineParams,
        power_stage: str | PowerStage = "inverter",
        load_resistance_ohm: float | None = None,
        transmission_ratio_m_per_rad: float | None = None,
        *,
        fidelity: str | None = None,
    ) -> None:
        if fidelity is not None and fidelity != self.fidelity:
            raise ValueError(f"fidelity: {type(self).__name__} is {self.fidelity!r}, got {fidelity!r}")
        if transmission_ratio_m_per_rad is not None:
            params = params.with_changes(transmission_ratio_m_per_rad=transmission_ratio_m_per_rad)
        self.params = params
        self.hall = HallEstimator(params)
        self._precompute()
        self.current_controller = FocCurrentController(self._K_p, self._K_i, self._V_lim, self._V_dc)
        self._stage = _INVERTER
        self.set_law(DampingCommand(mode="open_circuit"))
        self.set_power_stage(power_stage, load_resistance_ohm)
        self.reset()

    @classmethod
    def create(cls, params: MachineParams, fidelity: str = "fast", **kwargs: Any) -> Drive:
        """The drive of ``fidelity`` (:data:`FIDELITIES`); ``kwargs`` as for :class:`Drive`.

        Raises
        ------
        ValueError
            Unknown ``fidelity`` (message names it and the known ones), or a bad keyword value.
        """
        return _drive_class(fidelity)(params, **kwargs)

    # -------------------------------------------------------------- settings
    def _precompute(self) -> None:
        p = self.params
        self._K_e = p.back_emf_constant_Vs_per_rad
        self._R = p.phase_resistance_ohm
        self._winding_C = p.resistance_reference_temperature_C
        self._R_c = p.conduction_resistance_ohm
        self._L = p.inductance_H
        self._pp = p.pole_pairs
        self._V_dc = p.dc_bus_voltage_V
        self._V_lim = p.voltage_limit_V
        self._I_max = p.current_limit_A
        self._K_p, self._K_i = p.current_loop_gains
        # P_sw = 3/pi f_sw t_sw V_dc mean|i|
        self._k_sw = 3.0 / math.pi * p.switching_frequency_Hz * p.switching_time_s * p.dc_bus_voltage_V
        self._P_ctrl = p.control_supply_W
        self._ctrl_bus = p.control_supply_from_dc_bus
        self._V_f = p.diode_forward_voltage_V
        self._tau_f = 1.0 / (2.0 * math.pi * p.speed_filter_cutoff_Hz)
        self._w_min = p.hall_min_speed_rpm / RPM_PER_RADPS
        self._f_s = p.switching_frequency_Hz
        self._n_outer = max(1, round(p.switching_frequency_Hz / p.outer_loop_frequency_Hz))
        _, self._V0_bus = diode_bridge_equivalent(p, load_voltage_V=p.dc_bus_voltage_V)
        self._dt_cache = -1.0
        self._phif = 0.0

    def set_winding_temperature(self, temperature_C: float) -> None:
        """Winding resistance at ``temperature_C`` [°C] (:meth:`MachineParams.phase_resistance_at`).

        The current-loop gains stay those designed on the nominal resistance (firmware
        constants). Call it only when the temperature has changed noticeably (the corner
        does so in steps of ``resistance_update_step_K``), never per step.
        """
        self._R = self.params.phase_resistance_at(temperature_C)
        self._winding_C = float(temperature_C)

    @property
    def winding_temperature(self) -> float:
        """Winding temperature the resistance is evaluated at [°C] (the reference until set)."""
        return self._winding_C

    @property
    def phase_resistance(self) -> float:
        """Winding resistance in use [ohm]."""
        return self._R

    def set_law(self, cmd: DampingCommand) -> None:
        """Activate a damping law (validated by :class:`DampingCommand`); takes effect at the next step.

        Raises
        ------
        ValueError
            ``cmd`` is not a :class:`DampingCommand`.
        """
        if not isinstance(cmd, DampingCommand):
            raise ValueError(f"law: expected a DampingCommand, got {type(cmd).__name__}")
        self._law = cmd
        # laws linear in speed: i_q,ref = k Omega (cached gain, scalar fast path); -1: use reference_current
        self._k_lin = -1.0
        if cmd.mode in ("constant_ceq", "linear", "shunt", "open_circuit"):
            _, self._k_lin, _, _, _ = reference_current(cmd, 1.0, self.params, None)
        self._update_needs_aux()

    @property
    def law(self) -> DampingCommand:
        """The active damping law."""
        return self._law

    def set_power_stage(self, power_stage: str | PowerStage, load_resistance_ohm: float | None = None) -> None:
        """Select the power stage (see the module docstring).

        Parameters
        ----------
        power_stage
            ``"inverter"``, ``"diode_bridge"`` or ``"shunt"`` (or a :class:`PowerStage`).
        load_resistance_ohm
            Resistor of the passive stages, finite and > 0 [ohm]; ignored for the inverter.

        Raises
        ------
        ValueError
            Unknown stage (naming ``power_stage``), missing or invalid resistance
            (naming ``load_resistance_ohm``).
        """
        stage = PowerStage.parse(power_stage)
        if stage is _INVERTER:
            load_R = 0.0
        else:
            if load_resistance_ohm is None or not (math.isfinite(load_resistance_ohm) and load_resistance_ohm > 0.0):
                raise ValueError(
                    f"load_resistance_ohm: power stage {stage.value!r} needs a finite resistance > 0, "
                    f"got {load_resistance_ohm!r}"
                )
            load_R = float(load_resistance_ohm)
        self._stage = stage
        self._load_R = load_R
        self._inverter = stage is _INVERTER
        self._ctrl_from_bus = self._ctrl_bus and self._inverter
        # the passive circuit v = R_eq i + V_0 i/|i| (and the label) with the switches off
        if stage is _SHUNT:
            self._R_eq, self._V_0, self._passive_label = load_R, 0.0, "shunt_stage"
        elif stage is _DIODE_BRIDGE:
            self._R_eq, self._V_0 = diode_bridge_equivalent(self.params, load_resistance_ohm=load_R)
            self._passive_label = "diode_bridge"
        else:
            self._R_eq, self._V_0, self._passive_label = 0.0, self._V0_bus, "bridge_off"
        self._update_needs_aux()

    def _update_needs_aux(self) -> None:
        self._needs_aux = self._law.needs_velocities and self._stage is _INVERTER

    @property
    def power_stage(self) -> PowerStage:
        """Active power stage (``drive.power_stage.value`` is its name)."""
        return self._stage

    @property
    def load_resistance(self) -> float:
        """Resistor of the passive stage, 0 for the inverter [ohm]."""
        return self._load_R

    def reset(self) -> None:
        """Zero currents, integrator, filters, angle and energies."""
        self._i = 0j
        self._theta = 0.0
        self._outer_count = 0
        self._ir = 0j
        self._ir_lim = False
        self.current_controller.reset()
        self.hall.reset(0.0)
        self.energy = DriveEnergy()

    @property
    def current(self) -> complex:
        """Present dq current i_d + j i_q (generator convention) [A]."""
        return self._i

    @property
    def magnetic_energy(self) -> float:
        """Stored magnetic energy 3/4 L |i|^2 [J]."""
        return 0.75 * self._L * (self._i.real**2 + self._i.imag**2)

    # ------------------------------------------------------------------ step
    def step(
        self,
        omega_radps: float,
        dt_s: float,
        bridge_on: bool = True,
        aux: LawInputs | None = None,
    ) -> DriveOutput:
        """Advance the electrical state by ``dt_s`` at rotor speed ``omega_radps``.

        Parameters
        ----------
        omega_radps
            Mechanical rotor speed, constant over the step [rad/s] (negative → 0).
        dt_s
            Step length [s] (the detailed drive uses ``round(dt f_sw)`` PWM periods).
        bridge_on
            True in EXECUTING; False turns the switches off (body diodes only).
        aux
            Body/hub velocities for skyhook/groundhook.

        Returns
        -------
        DriveOutput
            Step averages and end-of-step values.

        Raises
        ------
        ValueError
            Non-finite speed, non-positive step, a law that needs ``aux`` without it.
        """
        w = float(omega_radps)
        if not math.isfinite(w):
            raise ValueError(f"omega_radps: must be finite, got {omega_radps!r}")
        if w < 0.0:
            w = 0.0
        h = float(dt_s)
        if not (h > 0.0 and math.isfinite(h)):
            raise ValueError(f"dt_s: must be finite and > 0, got {dt_s!r}")
        if self._needs_aux and aux is None and bridge_on:
            raise ValueError(
                f"aux: damping law {self._law.mode!r} needs LawInputs(body_velocity_mps, hub_velocity_mps)"
            )
        return self._step_impl(w, h, bridge_on, aux)

    def _step_impl(self, w: float, h: float, bridge_on: bool, aux: LawInputs | None) -> DriveOutput:
        """One step of validated inputs: speed ``w`` >= 0 [rad/s], length ``h`` > 0 [s]."""
        raise NotImplementedError

    def _update_filter(self, h: float) -> None:
        """Step mean of the 50 Hz speed filter's step response for a new step ``h`` [s].

        phi_f = (1 - e^{-h/tau}) tau/h; the callers test ``h != self._dt_cache`` first (hot path).
        """
        self._dt_cache = h
        self._phif = (1.0 - math.exp(-h / self._tau_f)) * self._tau_f / h

    @staticmethod
    def _linear1(i0: complex, i_ss: complex, lam: complex, h: float) -> _Linear:
        """L di/dt = -Z (i - i_ss) exactly over h [s] from i0 [A], λ = -Z/L [1/s]."""
        d = i0 - i_ss
        eh = cmath.exp(0.5 * lam * h)
        e = eh * eh
        ph = _psi(lam * h, e)
        r = 2.0 * lam.real * h
        mean_i2 = abs(i_ss) ** 2 + 2.0 * (i_ss.conjugate() * d * ph).real + abs(d) ** 2 * _psi(r, math.exp(r)).real
        return _Linear(i_ss + d * e, i_ss + d * ph, i_ss + d * eh, mean_i2, ph)

    def _diode_overlap(self, w_e: float, E: float) -> tuple[float, float]:
        """(R_eq [ohm], χ) of the road-test diode bridge at electrical speed w_e and EMF E: the commutation overlap.

        The plain averaged bridge (R_eq = 6/π² R_L, reactance ω_e L) is 0 to +14 % off in
        load power against the switched phase-domain bridge; κ = R_eq/R_L and the reactance
        factor χ fitted to it (:data:`regen_suspension.physics.diode_bridge.OVERLAP_TABLE`,
        over ξ = ω_e L/R_L and ν = V_f/E) give its load and EMF power.
        """
        R_L = self._load_R
        kappa, chi = overlap_lookup(w_e * self._L / R_L, self._V_f / E if E > 0.0 else math.inf)
        return kappa * R_L, chi

    def _diode(
        self, i0: complex, w_e: float, E: float, R_eq: float, V_0: float, h: float, chi: float = 1.0
    ) -> _DiodeStep:
        """Averaged diode bridge v = R_eq i + V_0 i/|i| [ohm, V] over h [s] at electrical speed w_e [rad/s].

        ``chi`` scales the reactance ω_e L of the steady state (the commutation-overlap fit of
        the road-test bridge, :meth:`_diode_overlap`; 1 for the body diodes into the bus).

        Above the onset speed (E > V_0) the conducting
        steady state is reached with the voltage direction held over h. Below it the
        current freewheels to zero and the diodes then block: the decay is stepped at
        the PWM period with the direction re-held each period and the exact turn-off
        in the last (:meth:`_diode_period`, as the detailed mode), so the averages
        stop at the zero crossing. Only turn-off steps take that loop.
        """
        L = self._L
        R_t = self._R + R_eq
        X = chi * w_e * L
        Z = complex(R_t, X)
        if E > V_0:
            jE = 1j * E
            # steady |i|: (R_t |i| + V_0)^2 + (X |i|)^2 = E^2
            a = R_t * R_t + X * X
            b = R_t * V_0
            m = (-b + math.sqrt(b * b - a * (V_0 * V_0 - E * E))) / a
            u_dir = jE / (Z * m + V_0)
            u_dir /= abs(u_dir)
            i_ss = m * u_dir
            i1, i_avg, i_mid, mean_i2, m_avg = self._linear1(i0, i_ss, -Z / L, h)
            # slope of the steady current magnitude, |i| grows with E
            dm = E * self._K_e / (a * m + b) if m > 0.0 else 0.0
            u_avg = (R_eq * abs(i_avg) + V_0) * i_avg / abs(i_avg) if i_avg != 0j else 0j
            a0, am, a1 = abs(i0), abs(i_mid), abs(i1)
            return _DiodeStep(
                i1,
                i_avg,
                mean_i2,
                (1.0 - m_avg) * dm * u_dir,
                True,
                u_avg,
                (a0 + 4.0 * am + a1) / 6.0,
                max(a0, am, a1),
            )
        if i0 == 0j:
            return _DiodeStep(0j, 0j, 0.0, 0j, False, 0j, 0.0, 0.0)
        n = max(1, round(h * self._f_s))
        hp = h / n
        lam = -Z / L
        eps_h = cmath.exp(0.5 * lam * hp)
        eps = eps_h * eps_h
        phi = _psi(lam * hp, eps)
        r = 2.0 * lam.real * hp
        psi2 = _psi(r, math.exp(r)).real
        i = i0
        i_peak = abs(i0)
        sum_i = 0j
        sum_i2 = 0.0
        sum_abs = 0.0
        sum_u = 0j
        for _ in range(n):
            i, i_av, m2, a_abs, u_m, _pt = self._diode_period(i, E, R_eq, V_0, Z, lam, eps, phi, psi2, hp)
            sum_i += i_av
            sum_i2 += m2
            sum_abs += a_abs
            sum_u += u_m
            a = abs(i)
            if a > i_peak:
                i_peak = a
            if i == 0j:
                break  # blocked for the rest of the step (E <= V_0)
        inv_n = 1.0 / n
        return _DiodeStep(i, sum_i * inv_n, sum_i2 * inv_n, 0j, True, sum_u * inv_n, sum_abs * inv_n, i_peak)

    def _diode_period(
        self,
        i: complex,
        E: float,
        R_eq: float,
        V_0: float,
        Z: complex,
        lam: complex,
        eps: complex,
        phi: complex,
        psi2: float,
        h: float,
    ) -> _DiodePeriod:
        """One PWM period h of the (body-)diode bridge, voltage V_0 i/|i| held (i = 0: along the back-EMF).

        ``eps``, ``phi``, ``psi2`` are e^{λh}, (e^{λh} - 1)/(λh) and the |.|^2 one at
        2 Re λ, λ = -Z/L. When the current would cross zero within the period, the
        diodes conduct only until the exact turn-off time (:func:`_diode_turn_off`,
        below the onset) and block after it: the averages cover that part only.

        Returns
        -------
        tuple
            (i_end [A], mean i [A], mean |i|^2 [A^2], mean |i| [A], mean terminal voltage [V],
            terminal power 3/2 mean v·i [W]), see ``_DiodePeriod``.
        """
        jE = 1j * E
        if V_0 > 0.0:
            u_dir = 1j if i == 0j else i / abs(i)
        else:
            u_dir = 0j
        u_off = V_0 * u_dir
        i_ss = (jE - u_off) / Z
        d = i - i_ss
        i_new = i_ss + d * eps
        i_av = i_ss + d * phi
        m2 = abs(i_ss) ** 2 + 2.0 * (i_ss.conjugate() * d * phi).real + abs(d) ** 2 * psi2
        a_abs = 0.5 * (abs(i) + abs(i_new))
        f = 1.0
        if V_0 > 0.0 and (i_new * u_dir.conjugate()).real <= 0.0:
            # the diodes block once the current reaches zero
            t_c, u_c = _diode_turn_off(i, E, V_0, Z, self._L) if E <= V_0 else (math.inf, 0j)
            if t_c <= h:
                f = t_c / h
                u_off = V_0 * u_c
                i_ss = (jE - u_off) / Z
                _i1, i_av, _im, m2, _ = self._linear1(i, i_ss, lam, t_c)
                i_av *= f
                m2 *= f
                a_abs = 0.5 * f * abs(i)
            i_new = 0j
        # terminal power 3/2 Re(v conj(i)), v = R_eq i + V_0 u held while conducting
        p_t = 1.5 * R_eq * m2 + 1.5 * (u_off * i_av.conjugate()).real
        return i_new, i_av, m2, a_abs, R_eq * i_av + f * u_off, p_t

    def _finish(
        self,
        w: float,
        h: float,
        i0: complex,
        i1: complex,
        i_avg: complex,
        mean_i2: float,
        u_avg: complex,
        u_ref: complex,
        ir: complex,
        di_avg: complex,
        p_cond: float,
        p_sw: float,
        p_ctrl: float,
        p_load: float,
        vl: bool,
        cl: bool,
        diode: bool,
        label: str,
        speed_est: float,
        i_peak: float,
        p_term_direct: float | None = None,
    ) -> DriveOutput:
        """Advance the angle, book the powers and energies, build the output (both fidelities)."""
        L = self._L
        K_e = self._K_e
        self._i = i1
        self._theta += self._pp * w * h
        if self._theta > 1e6:
            turns = math.floor(self._theta / _TWO_PI)
            self._theta -= turns * _TWO_PI
            self.hall.rebase(turns)
        # T_m = 3/2 K_e i_q
        T = 1.5 * K_e * i_avg.imag
        p_em = T * w
        p_cu = 1.5 * self._R * mean_i2
        e_l0 = 0.75 * L * (i0.real**2 + i0.imag**2)
        e_l1 = 0.75 * L * (i1.real**2 + i1.imag**2)
        p_mag = (e_l1 - e_l0) / h
        # fast mode: terminal power by the balance of the exact solution; detailed: from v·i
        p_term = p_em - p_cu - p_mag if p_term_direct is None else p_term_direct
        stage = self._stage
        if stage is _SHUNT:
            p_load = p_term  # = 3/2 R_ext mean|i|^2
            p_dc = 0.0
        elif stage is _DIODE_BRIDGE:
            p_load = p_term - p_cond
            p_dc = 0.0
        else:
            p_dc = p_term - p_cond - p_sw - (p_ctrl if self._ctrl_bus else 0.0)
        en = self.energy
        en.electromagnetic += p_em * h
        en.dc += p_dc * h
        en.copper += p_cu * h
        en.inverter_conduction += p_cond * h
        en.inverter_switching += p_sw * h
        en.control_supply += p_ctrl * h
        if self._ctrl_from_bus:
            en.control_supply_from_bus += p_ctrl * h
        en.load += p_load * h
        en.magnetic_change += e_l1 - e_l0
        theta = self._theta % _TWO_PI
        # positional: about 1 µs cheaper than keywords on this hot path (order = field order,
        # pinned field by field in test/unit/test_drive_output.py)
        return DriveOutput(
            T,
            1.5 * K_e * di_avg.imag,
            i_avg.real,
            i_avg.imag,
            ir.real,
            ir.imag,
            u_avg.real,
            u_avg.imag,
            u_ref.real,
            u_ref.imag,
            theta,
            self.hall.angle if self._reports_hall_angle else theta,
            speed_est,
            self._V_dc,
            p_dc / self._V_dc,
            p_dc > 0.0,
            p_em,
            p_term,
            p_dc,
            p_cu,
            p_cond,
            p_sw,
            p_ctrl,
            p_load,
            p_mag,
            e_l1,
            i_peak,
            i1.real,
            i1.imag,
            p_term >= -1e-9 * (abs(p_em) + 1.0),
            vl,
            cl,
            diode,
            label,
        )


class FastDrive(Drive):
    """The exact averaged current loop (``"fast"``, see the module docstring); parameters as :class:`Drive`."""

    fidelity: ClassVar[str] = "fast"
    _reports_hall_angle: ClassVar[bool] = False

    def _step_impl(self, w: float, h: float, bridge_on: bool, aux: LawInputs | None) -> DriveOutput:
        L = self._L
        K_e = self._K_e
        w_e = self._pp * w
        E = K_e * w
        jE = 1j * E
        # the Hall estimator by events over the step's PWM samples (as the detailed mode samples it)
        n_s = round(h * self._f_s)
        if n_s < 1:
            n_s = 1
        hall = self.hall
        wf_avg = hall.advance(self._theta, self._pp * w * h / n_s, n_s)
        wf_end = hall.speed
        if h != self._dt_cache:
            self._update_filter(h)
        # slope of the step-mean estimate: the 50 Hz filter's share of a speed change within the step
        dwf = (1.0 - self._phif) if w >= self._w_min else 0.0
        i0 = self._i
        vl = False
        cl = False
        ir = 0j
        u_avg = 0j
        u_ref = 0j
        p_sw = 0.0
        p_ctrl = 0.0
        p_load = 0.0
        diode = False
        if self._inverter and bridge_on:
            ctrl = self.current_controller
            mode = self._law.mode
            k_lin = self._k_lin
            if k_lin >= 0.0:
                i_qr = k_lin * wf_avg
                if i_qr > self._I_max:
                    ir, cl, dir_dw = complex(0.0, self._I_max), True, 0j
                else:
                    ir, dir_dw = complex(0.0, i_qr), complex(0.0, k_lin * dwf)
            else:
                i_dr, i_qr, cl, dd, dq = reference_current(self._law, wf_avg, self.params, aux)
                ir = complex(i_dr, i_qr)
                dir_dw = complex(dd, dq) * dwf
            R_t = self._R + self._R_c
            Z = complex(R_t, w_e * L)
            u_ss = jE - Z * ir
            K_p, K_i = self._K_p, self._K_i
            x_ss = -u_ss
            if not ctrl.active:
                # bumpless start: the integrator holds the present current
                ctrl.hold(jE - Z * i0, ir - i0)
            x0 = ctrl.integrator
            if abs(u_ss) <= self._V_lim:
                a11 = -(Z + K_p) / L
                a12 = 1.0 / L
                a21 = -K_i
                disc = cmath.sqrt(a11 * a11 - 4.0 * K_i / L)
                l1 = 0.5 * (a11 + disc)
                l2 = 0.5 * (a11 - disc)
                dl = l1 - l2
                d0 = i0 - ir
                d1 = x0 - x_ss
                g0 = a11 * d0 + a12 * d1
                g1 = a21 * d0
                al1 = (g0 - l2 * d0) / dl
                al2 = -(g0 - l1 * d0) / dl
                be1 = (g1 - l2 * d1) / dl
                be2 = -(g1 - l1 * d1) / dl
                e1h = cmath.exp(0.5 * l1 * h)
                e2h = cmath.exp(0.5 * l2 * h)
                e1 = e1h * e1h
                e2 = e2h * e2h
                ph1 = (e1 - 1.0) / (l1 * h)  # |λ h| >> 0: both poles near the loop bandwidth
                ph2 = (e2 - 1.0) / (l2 * h)
                i1 = ir + al1 * e1 + al2 * e2
                x1 = x_ss + be1 * e1 + be2 * e2
                i_mid = ir + al1 * e1h + al2 * e2h
                i_avg = ir + al1 * ph1 + al2 * ph2
                x_avg = x_ss + be1 * ph1 + be2 * ph2
                # exact mean of |i|^2 over the step
                r1 = 2.0 * l1.real * h
                r2 = 2.0 * l2.real * h
                m12 = (l1 + l2.conjugate()) * h
                a1r, a1i, a2r, a2i = al1.real, al1.imag, al2.real, al2.imag
                mean_i2 = (
                    ir.real * ir.real
                    + ir.imag * ir.imag
                    + 2.0 * (ir.conjugate() * (i_avg - ir)).real
                    + (a1r * a1r + a1i * a1i) * (math.exp(r1) - 1.0) / r1
                    + (a2r * a2r + a2i * a2i) * (math.exp(r2) - 1.0) / r2
                    + 2.0 * (al1 * al2.conjugate() * ((e1 * e2.conjugate() - 1.0) / m12)).real
                )
                u_avg = -(K_p * (ir - i_avg) + x_avg)
                u_ref = u_avg
                ctrl.integrator = x1
                # slope: d avg_i / dOmega = (1 - M_avg) d s_ss / dOmega (A held)
                dd0 = dir_dw
                dd1 = Z * dir_dw + 1j * self._pp * L * ir - 1j * K_e
                gg0 = a11 * dd0 + a12 * dd1
                di_avg = dir_dw - ((gg0 - l2 * dd0) / dl * ph1 - (gg0 - l1 * dd0) / dl * ph2)
            else:
                vl = True
                u = u_ss * (self._V_lim / abs(u_ss))
                i_ss = (jE - u) / Z
                i1, i_avg, i_mid, mean_i2, m_avg = self._linear1(i0, i_ss, -Z / L, h)
                u_avg = u
                u_ref = u_ss
                # anti-windup: the integrator held on the limit
                ctrl.hold(u, ir - i1)
                di_avg = (1.0 - m_avg) * (1j * K_e / Z)
            p_cu_cond_i2 = mean_i2
            a0, am, a1 = abs(i0), abs(i_mid), abs(i1)
            mean_abs = (a0 + 4.0 * am + a1) / 6.0
            i_pk = max(a0, am, a1)
            p_cond = 1.5 * self._R_c * mean_i2
            p_sw = self._k_sw * mean_abs
            p_ctrl = self._P_ctrl
            label = mode
        else:
            ctrl = self.current_controller
            ctrl.active = False
            stage = self._stage
            if stage is _SHUNT:
                # Eq. 2.2-2.3: v = R_ext i
                Z = complex(self._R + self._load_R, w_e * L)
                i_ss = jE / Z
                i1, i_avg, i_mid, mean_i2, m_avg = self._linear1(i0, i_ss, -Z / L, h)
                u_avg = self._load_R * i_avg
                p_load = 1.5 * self._load_R * mean_i2
                p_cond = 0.0
                di_avg = (1.0 - m_avg) * (1j * K_e / Z)
                i_pk = max(abs(i0), abs(i_mid), abs(i1))
                label = "shunt_stage"
            else:
                R_eq, V_0, label = self._R_eq, self._V_0, self._passive_label
                chi = 1.0
                if stage is _DIODE_BRIDGE:
                    R_eq, chi = self._diode_overlap(w_e, E)
                i1, i_avg, mean_i2, di_avg, diode, u_avg, mean_abs, i_pk = self._diode(i0, w_e, E, R_eq, V_0, h, chi)
                I_o = 3.0 / math.pi * mean_abs
                p_cond = 2.0 * self._V_f * I_o
                if stage is _DIODE_BRIDGE:
                    p_load = 1.5 * R_eq * mean_i2
                else:
                    p_ctrl = self._P_ctrl
            p_cu_cond_i2 = mean_i2
        return self._finish(
            w,
            h,
            i0,
            i1,
            i_avg,
            p_cu_cond_i2,
            u_avg,
            u_ref,
            ir,
            di_avg,
            p_cond,
            p_sw,
            p_ctrl,
            p_load,
            vl,
            cl,
            diode,
            label,
            wf_end,
            i_pk,
        )


class DetailedDrive(Drive):
    """The 40 kHz PWM/SVM current loop with the 4 kHz outer loop on the Hall estimate (``"detailed"``).

    Parameters as :class:`Drive`; see the module docstring.
    """

    fidelity: ClassVar[str] = "detailed"
    _reports_hall_angle: ClassVar[bool] = True

    def _step_impl(self, w: float, h_macro: float, bridge_on: bool, aux: LawInputs | None) -> DriveOutput:
        n = max(1, round(h_macro * self._f_s))
        h = h_macro / n
        L = self._L
        K_e = self._K_e
        pp = self._pp
        w_e = pp * w
        E = K_e * w
        jE = 1j * E
        stage = self._stage
        foc = self._inverter and bridge_on
        hall = self.hall
        theta = self._theta
        i = self._i
        i0 = i
        sum_i = 0j
        sum_i2 = 0.0
        sum_abs = 0.0
        sum_u = 0j
        sum_uref = 0j
        i_peak = abs(i)
        vl = False
        cl = False
        diode = False
        p_load_sum = 0.0
        sum_pt = 0.0
        R_c = self._R_c
        dtheta = w_e * h
        if foc:
            R_t = self._R + self._R_c
        elif stage is _SHUNT:
            R_t = self._R + self._load_R
        else:
            R_t = self._R
        Z = complex(R_t, w_e * L)
        lam = -Z / L
        eps_h = cmath.exp(0.5 * lam * h)
        eps = eps_h * eps_h
        phi = _psi(lam * h, eps)
        r = 2.0 * lam.real * h
        psi2 = _psi(r, math.exp(r)).real
        ir = self._ir
        law = self._law
        params = self.params
        label = law.mode
        if foc:
            V_dc = self._V_dc
            ctrl = self.current_controller
            ctrl.set_sample_period(h)
            ctrl.voltage_limited = False
            outer_count = self._outer_count
            if not ctrl.active:
                # bumpless start: the integrator holds the present current (in the estimated frame)
                E_est = K_e * hall.speed
                rot = cmath.exp(-1j * hall.angle_cumulative) * cmath.exp(1j * theta)
                i_c = i * rot
                outer_count = 0
                ctrl.hold(1j * E_est - Z * i_c, 0j)
            period = ctrl.period
            sample = hall.sample
            n_outer = self._n_outer
            ir_lim = self._ir_lim
            rot_true = cmath.exp(1j * (theta + 0.5 * dtheta))
            step_rot = cmath.exp(1j * dtheta)
            c3 = 0.5 * _SQRT3
            for _ in range(n):
                sample(theta)
                if outer_count == 0:
                    # outer loop (Algorithm 2) at f_sw / n_outer on the filtered Hall speed
                    i_dr, i_qr, ir_lim, _dd, _dq = reference_current(law, hall.speed, params, aux)
                    ir = complex(i_dr, i_qr)
                outer_count += 1
                if outer_count == n_outer:
                    outer_count = 0
                cl = cl or ir_lim
                # phase currents from the machine state: inverse Park (θ) + inverse Clarke
                ct, st = math.cos(theta), math.sin(theta)
                i_al = ct * i.real - st * i.imag
                i_be = st * i.real + ct * i.imag
                # Algorithm 1 on the Hall angle; output at the mid-period estimated angle
                th_hat = hall.angle_cumulative
                d_a, d_b, d_c, u_c = period(
                    i_al, -0.5 * i_al + c3 * i_be, th_hat, th_hat + 0.5 * pp * hall.speed_raw * h, ir
                )
                sum_uref += u_c
                # averaged bridge: leg voltages about the neutral
                dm = (d_a + d_b + d_c) / 3.0
                pa = (d_a - dm) * V_dc
                pb = (d_b - dm) * V_dc
                # Clarke + Park (true mid-period angle) → machine dq voltage
                u = complex(pa, (pa + 2.0 * pb) / _SQRT3) * rot_true.conjugate()
                # exact machine response over the PWM period
                i_ss = (jE - u) / Z
                d = i - i_ss
                i_new = i_ss + d * eps
                i_av = i_ss + d * phi
                m2 = abs(i_ss) ** 2 + 2.0 * (i_ss.conjugate() * d * phi).real + abs(d) ** 2 * psi2
                sum_i += i_av
                sum_i2 += m2
                # terminal power 3/2 Re((u + R_cond i) conj(i)), exact for u held over the period
                sum_pt += 1.5 * (u * i_av.conjugate()).real + 1.5 * R_c * m2
                a_new = abs(i_new)
                sum_abs += 0.5 * (abs(i) + a_new)
                sum_u += u
                if a_new > i_peak:
                    i_peak = a_new
                i = i_new
                theta += dtheta
                rot_true *= step_rot
            vl = ctrl.voltage_limited
            self._outer_count = outer_count
            self._ir_lim = ir_lim
            self._ir = ir
            u_avg = sum_u / n
            u_ref = sum_uref / n
            mean_i2 = sum_i2 / n
            p_cond = 1.5 * self._R_c * mean_i2
            p_sw = self._k_sw * sum_abs / n
            p_ctrl = self._P_ctrl
            # slope: the law's quasi-static slope through the 50 Hz filter
            _a, _b, _c, dd, dq = reference_current(law, hall.speed, params, aux)
            if h_macro != self._dt_cache:
                self._update_filter(h_macro)
            di_avg = complex(dd, dq) * (1.0 - self._phif) if w >= self._w_min else 0j
        else:
            self.current_controller.active = False
            self._outer_count = 0
            ir = 0j
            u_ref = 0j
            p_sw = 0.0
            p_ctrl = self._P_ctrl if self._inverter else 0.0
            R_eq, V_0, label = self._R_eq, self._V_0, self._passive_label
            chi = 1.0
            if self._stage is _DIODE_BRIDGE:
                R_eq, chi = self._diode_overlap(w_e, E)
            Zd = complex(self._R + R_eq, chi * w_e * L)
            lam_d = -Zd / L
            eps_h = cmath.exp(0.5 * lam_d * h)
            eps = eps_h * eps_h
            phi = _psi(lam_d * h, eps)
            r = 2.0 * lam_d.real * h
            psi2 = _psi(r, math.exp(r)).real
            p_cond_sum = 0.0
            # diode conduction 2 V_f I_o, I_o = 3/pi mean|i|
            k_cond = 2.0 * self._V_f * 3.0 / math.pi
            for _ in range(n):
                hall.sample(theta)
                theta += dtheta
                if i == 0j and E <= V_0:
                    continue
                if V_0 > 0.0:
                    diode = True
                i, i_av, m2, a_abs, u_m, p_t = self._diode_period(i, E, R_eq, V_0, Zd, lam_d, eps, phi, psi2, h)
                sum_i += i_av
                sum_i2 += m2
                sum_abs += a_abs
                sum_u += u_m
                sum_pt += p_t
                p_cond_sum += k_cond * a_abs
                p_load_sum += 1.5 * R_eq * m2
                a = abs(i)
                if a > i_peak:
                    i_peak = a
            u_avg = sum_u / n
            mean_i2 = sum_i2 / n
            p_cond = p_cond_sum / n if V_0 > 0.0 else 0.0
            di_avg = 1j * K_e / Zd if (stage is _SHUNT or E > V_0) else 0j
        i_avg = sum_i / n
        # _finish advances θ itself; keep the sub-step sum consistent
        self._theta = theta - w_e * h_macro
        return self._finish(
            w,
            h_macro,
            i0,
            i,
            i_avg,
            mean_i2,
            u_avg,
            u_ref,
            ir,
            di_avg,
            p_cond,
            p_sw,
            p_ctrl,
            p_load_sum / n,
            vl,
            cl,
            diode,
            label,
            hall.speed,
            i_peak,
            sum_pt / n,
        )


# ------------------------------------------------------------------ registry
#: The drive class of each fidelity.
DRIVES: dict[str, type[Drive]] = {"fast": FastDrive, "detailed": DetailedDrive}
FIDELITIES: tuple[str, ...] = tuple(DRIVES)


def _drive_class(fidelity: str) -> type[Drive]:
    """The class of ``fidelity``; ValueError naming ``fidelity`` for an unknown one."""
    try:
        return DRIVES[fidelity]
    except (KeyError, TypeError):
        raise ValueError(f"fidelity: must be one of {', '.join(FIDELITIES)}, got {fidelity!r}") from None


def make_drive(params: MachineParams, fidelity: str = "fast", **kwargs: Any) -> Drive:
    """The drive of ``fidelity`` (``"fast"`` or ``"detailed"``), as :meth:`Drive.create`.

    Parameters
    ----------
    params
        Machine/inverter/controller parameters.
    fidelity
        Key of :data:`DRIVES`.
    **kwargs
        ``power_stage``, ``load_resistance_ohm``, ``transmission_ratio_m_per_rad`` (:class:`Drive`).

    Raises
    ------
    ValueError
        Unknown ``fidelity`` (naming it), bad power stage or resistance.
    """
    return Drive.create(params, fidelity, **kwargs)
