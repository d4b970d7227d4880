"""Field-oriented control of the corner machine and its time stepper, :class:`Drive` (thesis §5.1-5.2).

Contract used by the corner (``regen_suspension.plant.corner``)
------------------------------------------------------------------
::

    from regen_suspension.plant.drive import Drive, DriveOutput
    from regen_suspension.physics.machine import MachineParams, load_machine_params
    from regen_suspension.control.laws import DampingCommand, LawInputs
    from regen_suspension.control.state_machine import CornerStateMachine, ControlState

    drive = Drive(load_machine_params("prototype"), fidelity="fast")      # or "detailed"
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
``"detailed"``
    Algorithm 1 at 40 kHz: phase currents → Clarke → Park (estimated angle) →
    PI on i_d, i_q with anti-windup (the integrator is held so the output stays
    on the |v| <= V_dc/sqrt(3) limit) → inverse Park → inverse Clarke → SVM
    (min-max zero-sequence injection, duty cycles) → averaged bridge. The outer
    loop (Algorithm 2) runs at 4 kHz on the Hall speed estimate after its 50 Hz
    low-pass (:class:`HallEstimator`, §5.2.1). The machine is integrated exactly
    over each 25 µs PWM period with the voltage held.
``"fast"``
    An exact averaged current loop: with Omega constant over the step the
    machine + continuous PI loop is a 2-state complex-linear system
    (``i = i_d + j i_q`` and the integrator), solved in closed form (matrix
    exponential by its two eigenvalues, with exact step averages of i and |i|^2).
    The speed estimate that sets the reference is the same Hall estimator as in
    the detailed mode, run by events over the step's PWM samples
    (:meth:`HallEstimator.advance`): edge-period capture, the 1/elapsed decay
    when an edge is late, timeout, minimum speed and the 50 Hz low-pass. Its
    lag (above all after the rectified pump stops, when current keeps flowing
    on a stale estimate at no shaft power) costs several % of the battery-side
    energy at road currents, so the true speed must not be used. The angle is
    the true one (the Hall-angle ripple adds ≈ 0.5 % to mean |i| in the
    detailed mode; not modelled). Steady voltage saturation switches to the
    voltage-limited plant; transient saturation within a step is not resolved.

Power stages (``power_stage``): ``"inverter"`` (the MPPM, default),
``"diode_bridge"`` (road-test rectifier into ``load_resistance_ohm``) and
``"shunt"`` (resistor ``load_resistance_ohm`` across each phase, Eq. 2.2-2.3).
The passive stages ignore the law and ``bridge_on``.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import numpy.typing as npt

from regen_suspension.control.laws import DampingCommand, LawInputs, reference_current
from regen_suspension.physics.machine import POWER_STAGES, RPM_PER_RADPS, MachineParams, diode_bridge_equivalent

__all__ = [
    "FIDELITIES",
    "Drive",
    "DriveEnergy",
    "DriveOutput",
    "HallEstimator",
    "clarke",
    "inverse_clarke",
    "inverse_park",
    "park",
    "svm_duty_cycles",
]

FIDELITIES: tuple[str, ...] = ("fast", "detailed")
_SQRT3 = math.sqrt(3.0)
_SECTOR = math.pi / 3.0
_TWO_PI = 2.0 * math.pi

FloatLike = float | npt.NDArray[np.float64]


# ------------------------------------------------------------------ transforms
def clarke(i_a: FloatLike, i_b: FloatLike) -> tuple[Any, Any]:
    """Amplitude-invariant Clarke transform from two phase currents (i_a + i_b + i_c = 0) → (α, β)."""
    return i_a, (i_a + 2.0 * i_b) / _SQRT3


def inverse_clarke(x_alpha: FloatLike, x_beta: FloatLike) -> tuple[Any, Any, Any]:
    """Amplitude-invariant inverse Clarke (α, β) → (a, b, c)."""
    a = x_alpha
    b = -0.5 * x_alpha + 0.5 * _SQRT3 * x_beta
    return a, b, -a - b


def park(x_alpha: FloatLike, x_beta: FloatLike, theta_e: FloatLike) -> tuple[Any, Any]:
    """Park transform (α, β) → (d, q) at electrical angle θ_e [rad]."""
    c, s = np.cos(theta_e), np.sin(theta_e)
    return c * x_alpha + s * x_beta, -s * x_alpha + c * x_beta


def inverse_park(x_d: FloatLike, x_q: FloatLike, theta_e: FloatLike) -> tuple[Any, Any]:
    """Inverse Park (d, q) → (α, β) at electrical angle θ_e [rad]."""
    c, s = np.cos(theta_e), np.sin(theta_e)
    return c * x_d - s * x_q, s * x_d + c * x_q


def svm_duty_cycles(v_a: FloatLike, v_b: FloatLike, v_c: FloatLike, dc_bus_voltage_V: float) -> tuple[Any, Any, Any]:
    """Space-vector modulation by min-max zero-sequence injection → leg duty cycles in [0, 1].

    Linear for |v_dq| <= V_dc/sqrt(3); beyond it the duties clip (overmodulation).
    """
    v0 = -0.5 * (np.maximum(np.maximum(v_a, v_b), v_c) + np.minimum(np.minimum(v_a, v_b), v_c))
    inv = 1.0 / dc_bus_voltage_V
    return (
        np.clip(0.5 + (v_a + v0) * inv, 0.0, 1.0),
        np.clip(0.5 + (v_b + v0) * inv, 0.0, 1.0),
        np.clip(0.5 + (v_c + v0) * inv, 0.0, 1.0),
    )


# ----------------------------------------------------------------- Hall sensor
class HallEstimator:
    """Rotor angle and speed from three Hall latches (§5.2.1, Eq. 5.22-5.23).

    The latches give the electrical 60° sector; they are sampled at the PWM rate
    f_sw. Speed is captured between consecutive edges of any sensor (12°
    mechanical with p = 5): ``Omega = (60°/p) f_sw / count``. The angle is the
    edge angle, interpolated with the last captured speed and never beyond the
    next edge, corrected at every edge. Without an edge for longer than the last
    period the speed estimate decays as (60°/p)/elapsed; estimates below the
    minimum speed (60 rpm) or after the 200 ms timeout are zero. The speed is
    then low-pass filtered at 50 Hz (first order, discretised exactly).

    Parameters
    ----------
    params
        Uses ``pole_pairs``, ``switching_frequency_Hz``, ``hall_timeout_s``,
        ``hall_min_speed_rpm``, ``speed_filter_cutoff_Hz``.
    """

    def __init__(self, params: MachineParams) -> None:
        self.pole_pairs = params.pole_pairs
        self.sample_period_s = 1.0 / params.switching_frequency_Hz
        self.edge_angle_mech = _SECTOR / params.pole_pairs
        self.timeout_samples = round(params.hall_timeout_s * params.switching_frequency_Hz)
        self.min_speed = params.hall_min_speed_rpm / RPM_PER_RADPS
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * params.speed_filter_cutoff_Hz * self.sample_period_s)
        # for advance(): ln(1 - α), the hold count E/(Ω T) and the decay count below the minimum speed
        self._ln_beta = math.log1p(-self.alpha)
        self._e_per_t = self.edge_angle_mech / self.sample_period_s
        self._c_min = self._e_per_t / self.min_speed if self.min_speed > 0.0 else math.inf
        self.reset()

    def reset(self, theta_e: float = 0.0, speed_filtered: float = 0.0) -> None:
        """Forget all edges; the angle starts mid-sector of ``theta_e``."""
        self._k = math.floor(theta_e / _SECTOR)
        self._count = 0
        self._edges_seen = 0
        self._period_speed = 0.0
        self.speed_raw = 0.0
        self.speed = speed_filtered
        self.angle_cumulative = (self._k + 0.5) * _SECTOR

    def rebase(self, turns: int) -> None:
        """Follow the true angle being rewound by ``turns`` electrical turns (no spurious edges)."""
        self._k -= 6 * turns
        self.angle_cumulative -= turns * _TWO_PI

    @property
    def angle(self) -> float:
        """Estimated electrical angle wrapped to [0, 2π) [rad]."""
        return self.angle_cumulative % _TWO_PI

    def sample(self, theta_e: float) -> None:
        """One sample at f_sw given the true cumulative electrical angle θ_e [rad]."""
        k = math.floor(theta_e / _SECTOR)
        self._count += 1
        if k != self._k:
            edges = k - self._k
            if self._edges_seen > 0:
                # Eq. 5.22: Omega = theta f_sw / count
                self._period_speed = edges * self.edge_angle_mech / (self._count * self.sample_period_s)
            self._edges_seen += 1
            self._k = k
            self._count = 0
            self.angle_cumulative = k * _SECTOR
            w = self._period_speed
        else:
            w = self._period_speed
            if self._edges_seen > 1 and w > 0.0:
                elapsed = self._count * self.sample_period_s
                if self._count > self.timeout_samples:
                    w = self._period_speed = 0.0
                elif elapsed * w > self.edge_angle_mech:
                    w = self.edge_angle_mech / elapsed
            # interpolate, never past the next edge
            a = self.angle_cumulative + self.pole_pairs * w * self.sample_period_s
            lim = (k + 1) * _SECTOR
            self.angle_cumulative = a if a < lim else lim
        if w < self.min_speed:
            w = 0.0
        self.speed_raw = w
        self.speed += self.alpha * (w - self.speed)

    def advance(self, theta0: float, dtheta: float, n: int) -> float:
        """``n`` samples at θ_e = θ0 + m·dθ (m = 0 … n−1) by events, as ``n`` calls of :meth:`sample`.

        The fast mode's estimator: instead of looping over the samples it jumps from Hall
        edge to Hall edge (edge sample index from the linear angle), and runs the 50 Hz
        filter in closed form over each stretch of constant raw speed,
        s_L = w + (s_0 − w)·β^L and Σ s_j = L·w + (s_0 − w)·β(1 − β^L)/α with β = 1 − α.
        The 1/elapsed decay after a late edge is taken in chunks of ≤ 1/4 of the count at
        its midpoint value (< 0.5 % of the decaying estimate). Edge times, captured periods,
        timeout and minimum speed are those of :meth:`sample`.

        Parameters
        ----------
        theta0
            True cumulative electrical angle at the first sample [rad].
        dtheta
            Electrical angle advance per sample, >= 0 [rad].
        n
            Number of samples, >= 1.

        Returns
        -------
        float
            Mean of the filtered speed over the ``n`` samples [rad/s]; ``self.speed`` is the last.
        """
        S = _SECTOR
        k = self._k
        s = self.speed
        P = self._period_speed
        c1 = self._count + n
        if (
            (dtheta <= 0.0 or theta0 + (n - 1) * dtheta < (k + 1) * S)
            and self._edges_seen > 1
            and P >= self.min_speed
            and c1 * P <= self._e_per_t
            and c1 <= self.timeout_samples
        ):
            # the common step: no edge, the captured speed held throughout (inlined _no_edge/_hold)
            self._count = c1
            bL = math.exp(n * self._ln_beta)
            d = s - P
            self.speed = P + d * bL
            self.speed_raw = P
            a = self.angle_cumulative + self.pole_pairs * P * self.sample_period_s * n
            lim = (k + 1) * S
            self.angle_cumulative = a if a < lim else lim
            return P + d * (1.0 - bL) * (1.0 - self.alpha) / (self.alpha * n)
        total = 0.0
        alpha = self.alpha
        m = 0
        while m < n:
            # first sample at or past the next sector boundary
            if dtheta > 0.0:
                me = math.ceil(((k + 1) * S - theta0) / dtheta)
                if me < m:
                    me = m
                if me < n and math.floor((theta0 + me * dtheta) / S) <= k:
                    me += 1
            else:
                me = n
            last = me if me < n else n
            if last > m:
                s, tot = self._no_edge(s, last - m)
                total += tot
            if me >= n:
                break
            kk = math.floor((theta0 + me * dtheta) / S)
            count = self._count + 1
            if self._edges_seen > 0:
                # Eq. 5.22: Omega = theta f_sw / count
                self._period_speed = (kk - k) * self._e_per_t / count
            self._edges_seen += 1
            self._k = k = kk
            self._count = 0
            self.angle_cumulative = k * S
            w = self._period_speed
            if w < self.min_speed:
                w = 0.0
            self.speed_raw = w
            s += alpha * (w - s)
            total += s
            m = me + 1
        self.speed = s
        return total / n

    def _no_edge(self, s: float, L: int) -> tuple[float, float]:
        """``L`` samples without an edge from filter state ``s`` → (end state, Σ of the states)."""
        c0 = self._count
        c1 = c0 + L
        self._count = c1
        P = self._period_speed
        w_min = self.min_speed
        if not (self._edges_seen > 1 and P > 0.0):
            w = P if P >= w_min else 0.0
            self.speed_raw = w
            return self._hold(s, w, L)
        total = 0.0
        t_out = self.timeout_samples
        # hold while count·T·P <= E (and not timed out)
        c_h = min(math.floor(self._e_per_t / P), t_out)
        if c0 < c_h:
            nh = (c1 if c1 < c_h else c_h) - c0
            w = P if P >= w_min else 0.0
            s, tot = self._hold(s, w, nh)
            total += tot
            a = self.angle_cumulative + self.pole_pairs * P * self.sample_period_s * nh
            lim = (self._k + 1) * _SECTOR
            self.angle_cumulative = a if a < lim else lim
            self.speed_raw = w
            c0 += nh
        if c0 < c1:
            # past the expected edge the angle waits at the next edge
            self.angle_cumulative = (self._k + 1) * _SECTOR
        # decay E/(count T) while above the minimum speed and before the timeout
        c_d = min(c1, t_out, math.floor(self._c_min) if self._c_min < 1e18 else c1)
        while c0 < c_d:
            width = c0 >> 3
            if width < 4:
                width = 4
            if c0 + width > c_d:
                width = c_d - c0
            w = self._e_per_t / (c0 + 0.5 * (width + 1))
            s, tot = self._hold(s, w, width)
            total += tot
            self.speed_raw = w
            c0 += width
        if c0 < c1:
            if c1 > t_out:
                self._period_speed = 0.0
            s, tot = self._hold(s, 0.0, c1 - c0)
            total += tot
            self.speed_raw = 0.0
        return s, total

    def _hold(self, s: float, w: float, L: int) -> tuple[float, float]:
        """Filter over ``L`` samples of constant raw speed ``w`` → (end state, Σ of the states)."""
        bL = math.exp(L * self._ln_beta)
        d = s - w
        return w + d * bL, L * w + d * (1.0 - bL) * (1.0 - self.alpha) / self.alpha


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


# ------------------------------------------------------------------------ Drive
class Drive:
    """The corner's machine + power stage + FOC, stepped at constant speed per step.

    Parameters
    ----------
    params
        Machine/inverter/controller parameters.
    fidelity
        ``"fast"`` (exact averaged current loop) or ``"detailed"`` (40 kHz loops).
    power_stage
        ``"inverter"`` (default), ``"diode_bridge"`` or ``"shunt"``.
    load_resistance_ohm
        Resistor of the passive stages (required for them).
    transmission_ratio_m_per_rad
        The corner's tau; overrides ``params.transmission_ratio_m_per_rad``.

    Raises
    ------
    ValueError
        Unknown fidelity or stage, missing or invalid resistance.
    """

    def __init__(
        self,
        params: MachineParams,
        fidelity: str = "fast",
        power_stage: str = "inverter",
        load_resistance_ohm: float | None = None,
        transmission_ratio_m_per_rad: float | None = None,
    ) -> None:
        if fidelity not in FIDELITIES:
            raise ValueError(f"fidelity: must be one of {', '.join(FIDELITIES)}, got {fidelity!r}")
        if transmission_ratio_m_per_rad is not None:
            params = params.with_changes(transmission_ratio_m_per_rad=transmission_ratio_m_per_rad)
        self.params = params
        self.fidelity = fidelity
        self._law = DampingCommand(mode="open_circuit")
        self._k_lin = 0.0
        self._stage = "inverter"
        self._load_R = 0.0
        self.hall = HallEstimator(params)
        self._precompute()
        self.set_power_stage(power_stage, load_resistance_ohm)
        self.reset()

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
        self._ef = 0.0
        self._phif = 0.0

    def set_winding_temperature(self, temperature_C: float) -> None:
        """Winding resistance at ``temperature_C`` (:meth:`MachineParams.phase_resistance_at`).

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
        """Activate a damping law (validated by :class:`DampingCommand`); takes effect at the next step."""
        if not isinstance(cmd, DampingCommand):
            raise ValueError(f"law: expected a DampingCommand, got {type(cmd).__name__}")
        self._law = cmd
        # laws linear in speed: i_q,ref = k Omega (cached gain, scalar fast path)
        self._k_lin = -1.0
        if cmd.mode in ("constant_ceq", "linear", "shunt", "open_circuit"):
            _, self._k_lin, _, _, _ = reference_current(cmd, 1.0, self.params, None)

    @property
    def law(self) -> DampingCommand:
        """The active damping law."""
        return self._law

    def set_power_stage(self, power_stage: str, load_resistance_ohm: float | None = None) -> None:
        """Select the power stage (see the module docstring)."""
        if power_stage not in POWER_STAGES:
            raise ValueError(f"power_stage: must be one of {', '.join(POWER_STAGES)}, got {power_stage!r}")
        if power_stage == "inverter":
            self._load_R = 0.0
        else:
            if load_resistance_ohm is None or not (math.isfinite(load_resistance_ohm) and load_resistance_ohm > 0.0):
                raise ValueError(
                    f"load_resistance_ohm: power stage {power_stage!r} needs a finite resistance > 0, "
                    f"got {load_resistance_ohm!r}"
                )
            self._load_R = float(load_resistance_ohm)
        self._stage = power_stage

    @property
    def power_stage(self) -> str:
        """Active power stage."""
        return self._stage

    def reset(self) -> None:
        """Zero currents, integrator, filters, angle and energies."""
        self._i = 0j
        self._x = 0j
        self._x_valid = False
        self._wf = 0.0
        self._theta = 0.0
        self._outer_count = 0
        self._ir = 0j
        self._ir_lim = False
        self._dir = 0j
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
            Step length [s] (the detailed mode uses ``round(dt f_sw)`` PWM periods).
        bridge_on
            True in EXECUTING; False turns the switches off (body diodes only).
        aux
            Body/hub velocities for skyhook/groundhook.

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
        if self._law.needs_velocities and aux is None and bridge_on and self._stage == "inverter":
            raise ValueError(
                f"aux: damping law {self._law.mode!r} needs LawInputs(body_velocity_mps, hub_velocity_mps)"
            )
        if self.fidelity == "fast":
            return self._step_fast(w, h, bridge_on, aux)
        return self._step_detailed(w, h, bridge_on, aux)

    # ------------------------------------------------------------ fast mode
    def _filter(self, w: float, h: float) -> tuple[float, float, float]:
        """Exact 50 Hz low-pass of the (min-speed-gated) speed over the step → (avg, end, d avg/dw)."""
        if h != self._dt_cache:
            self._dt_cache = h
            self._ef = math.exp(-h / self._tau_f)
            self._phif = (1.0 - self._ef) * self._tau_f / h
        w_raw = w if w >= self._w_min else 0.0
        wf0 = self._wf
        avg = w_raw + (wf0 - w_raw) * self._phif
        end = w_raw + (wf0 - w_raw) * self._ef
        return avg, end, (1.0 - self._phif) if w_raw > 0.0 else 0.0

    def _step_fast(self, w: float, h: float, bridge_on: bool, aux: LawInputs | None) -> DriveOutput:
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
            self._dt_cache = h
            self._ef = math.exp(-h / self._tau_f)
            self._phif = (1.0 - self._ef) * self._tau_f / h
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
        stage = self._stage
        foc = stage == "inverter" and bridge_on
        if foc:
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
            if not self._x_valid:
                # bumpless start: the integrator holds the present current
                self._x = -(jE - Z * i0) - K_p * (ir - i0)
                self._x_valid = True
            x0 = self._x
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
                self._x = x1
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
                self._x = -u - K_p * (ir - i1)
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
            self._x_valid = False
            if stage == "shunt":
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
                if stage == "diode_bridge":
                    R_eq, V_0 = diode_bridge_equivalent(self.params, load_resistance_ohm=self._load_R)
                    label = "diode_bridge"
                else:
                    R_eq, V_0 = 0.0, self._V0_bus
                    label = "bridge_off"
                i1, i_avg, mean_i2, di_avg, diode, u_avg, mean_abs, i_pk = self._diode(i0, w_e, E, R_eq, V_0, h)
                I_o = 3.0 / math.pi * mean_abs
                p_cond = 2.0 * self._V_f * I_o
                if stage == "diode_bridge":
                    p_load = 1.5 * R_eq * mean_i2
                if stage == "inverter":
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
            foc,
        )

    def _linear1(
        self, i0: complex, i_ss: complex, lam: complex, h: float
    ) -> tuple[complex, complex, complex, float, complex]:
        """L di/dt = -Z (i - i_ss) exactly over h → (i_end, i_avg, i_mid, mean|i|^2, mean of e^{λt})."""
        d = i0 - i_ss
        eh = cmath.exp(0.5 * lam * h)
        e = eh * eh
        ph = _psi(lam * h, e)
        r = 2.0 * lam.real * h
        mean_i2 = abs(i_ss) ** 2 + 2.0 * (i_ss.conjugate() * d * ph).real + abs(d) ** 2 * _psi(r, math.exp(r)).real
        return i_ss + d * e, i_ss + d * ph, i_ss + d * eh, mean_i2, ph

    def _diode(
        self, i0: complex, w_e: float, E: float, R_eq: float, V_0: float, h: float
    ) -> tuple[complex, complex, float, complex, bool, complex, float, float]:
        """Averaged diode bridge v = R_eq i + V_0 i/|i| over h.

        Returns (i_end, i_avg, mean|i|^2, d i_avg/dOmega, conducting, mean terminal
        voltage, mean|i|, max|i|). Above the onset speed (E > V_0) the conducting
        steady state is reached with the voltage direction held over h. Below it the
        current freewheels to zero and the diodes then block: the decay is stepped at
        the PWM period with the direction re-held each period and the exact turn-off
        in the last (:meth:`_diode_period`, as the detailed mode), so the averages
        stop at the zero crossing. Only turn-off steps take that loop.
        """
        L = self._L
        R_t = self._R + R_eq
        X = w_e * L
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
            return (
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
            return 0j, 0j, 0.0, 0j, False, 0j, 0.0, 0.0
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
        return i, sum_i * inv_n, sum_i2 * inv_n, 0j, True, sum_u * inv_n, sum_abs * inv_n, i_peak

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
    ) -> tuple[complex, complex, float, float, complex, float]:
        """One PWM period h of the (body-)diode bridge, voltage V_0 i/|i| held (i = 0: along the back-EMF).

        ``eps``, ``phi``, ``psi2`` are e^{λh}, (e^{λh} - 1)/(λh) and the |.|^2 one at
        2 Re λ, λ = -Z/L. When the current would cross zero within the period, the
        diodes conduct only until the exact turn-off time (:func:`_diode_turn_off`,
        below the onset) and block after it: the averages cover that part only.

        Returns
        -------
        tuple
            (i_end, mean i, mean |i|^2, mean |i|, mean terminal voltage, terminal power 3/2 mean v·i [W]).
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
        foc: bool,
        p_term_direct: float | None = None,
    ) -> DriveOutput:
        L = self._L
        K_e = self._K_e
        self._i = i1
        self._wf = speed_est
        self._theta += self._pp * w * h
        if self._theta > 1e6:
            turns = math.floor(self._theta / _TWO_PI)
            self._theta -= turns * _TWO_PI
            self.hall.rebase(turns)
        T = 1.5 * K_e * i_avg.imag
        p_em = T * w
        p_cu = 1.5 * self._R * mean_i2
        e_l0 = 0.75 * L * (i0.real**2 + i0.imag**2)
        e_l1 = 0.75 * L * (i1.real**2 + i1.imag**2)
        p_mag = (e_l1 - e_l0) / h
        # fast mode: terminal power by the balance of the exact solution; detailed: from v·i
        p_term = p_em - p_cu - p_mag if p_term_direct is None else p_term_direct
        if self._stage == "shunt":
            p_load = p_term  # = 3/2 R_ext mean|i|^2
            p_dc = 0.0
        elif self._stage == "diode_bridge":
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
        if self._ctrl_bus and self._stage == "inverter":
            en.control_supply_from_bus += p_ctrl * h
        en.load += p_load * h
        en.magnetic_change += e_l1 - e_l0
        theta = self._theta % _TWO_PI
        # positional: about 1 µs cheaper than keywords on this hot path (order = field order)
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
            theta if self.fidelity == "fast" else self.hall.angle,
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

    # -------------------------------------------------------- detailed mode
    def _step_detailed(self, w: float, h_macro: float, bridge_on: bool, aux: LawInputs | None) -> DriveOutput:
        n = max(1, round(h_macro * self._f_s))
        h = h_macro / n
        L = self._L
        K_e = self._K_e
        pp = self._pp
        w_e = pp * w
        E = K_e * w
        jE = 1j * E
        stage = self._stage
        foc = stage == "inverter" and bridge_on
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
        elif stage == "shunt":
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
            K_p, K_i = self._K_p, self._K_i
            V_lim = self._V_lim
            V_dc = self._V_dc
            inv_V = 1.0 / V_dc
            if not self._x_valid:
                E_est = K_e * hall.speed
                rot = cmath.exp(-1j * hall.angle_cumulative) * cmath.exp(1j * theta)
                i_c = i * rot
                self._outer_count = 0
                self._x = -(1j * E_est - Z * i_c)
                self._x_valid = True
            x = self._x
            rot_true = cmath.exp(1j * (theta + 0.5 * dtheta))
            step_rot = cmath.exp(1j * dtheta)
            c3 = 0.5 * _SQRT3
            for _ in range(n):
                hall.sample(theta)
                if self._outer_count == 0:
                    i_dr, i_qr, lim, _dd, _dq = reference_current(law, hall.speed, params, aux)
                    ir = complex(i_dr, i_qr)
                    self._ir_lim = lim
                self._outer_count = (self._outer_count + 1) % self._n_outer
                cl = cl or self._ir_lim
                # phase currents from the machine state: inverse Park (θ) + inverse Clarke
                ct, st = math.cos(theta), math.sin(theta)
                i_al = ct * i.real - st * i.imag
                i_be = st * i.real + ct * i.imag
                i_a = i_al
                i_b = -0.5 * i_al + c3 * i_be
                # Clarke + Park with the estimated angle
                th_hat = hall.angle_cumulative
                ch, sh = math.cos(th_hat), math.sin(th_hat)
                m_al = i_a
                m_be = (i_a + 2.0 * i_b) / _SQRT3
                e = ir - complex(ch * m_al + sh * m_be, -sh * m_al + ch * m_be)
                # PI with anti-windup (integrator held on the voltage limit)
                u_c = -(K_p * e + x)
                sum_uref += u_c
                mag = abs(u_c)
                if mag > V_lim:
                    u_c *= V_lim / mag
                    x = -u_c - K_p * e
                    vl = True
                else:
                    x += K_i * h * e
                # inverse Park at the mid-period estimated angle, inverse Clarke
                th_c = th_hat + 0.5 * pp * hall.speed_raw * h
                cc, sc = math.cos(th_c), math.sin(th_c)
                v_al = cc * u_c.real - sc * u_c.imag
                v_be = sc * u_c.real + cc * u_c.imag
                v_a = v_al
                v_b = -0.5 * v_al + c3 * v_be
                v_c = -v_a - v_b
                # SVM: min-max injection → duties → averaged leg voltages
                v0 = -0.5 * (max(v_a, v_b, v_c) + min(v_a, v_b, v_c))
                d_a = min(1.0, max(0.0, 0.5 + (v_a + v0) * inv_V))
                d_b = min(1.0, max(0.0, 0.5 + (v_b + v0) * inv_V))
                d_c = min(1.0, max(0.0, 0.5 + (v_c + v0) * inv_V))
                dm = (d_a + d_b + d_c) / 3.0
                pa = (d_a - dm) * V_dc
                pb = (d_b - dm) * V_dc
                # Clarke + Park (true mid-period angle) → machine dq voltage
                p_al = pa
                p_be = (pa + 2.0 * pb) / _SQRT3
                u = complex(p_al, p_be) * rot_true.conjugate()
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
            self._x = x
            self._ir = ir
            u_avg = sum_u / n
            u_ref = sum_uref / n
            mean_i2 = sum_i2 / n
            p_cond = 1.5 * self._R_c * mean_i2
            p_sw = self._k_sw * sum_abs / n
            p_ctrl = self._P_ctrl
            # slope: the law's quasi-static slope through the 50 Hz filter
            _a, _b, _c, dd, dq = reference_current(law, hall.speed, params, aux)
            self._filter(w, h_macro)
            di_avg = complex(dd, dq) * (1.0 - self._phif) if w >= self._w_min else 0j
        else:
            self._x_valid = False
            self._outer_count = 0
            ir = 0j
            u_ref = 0j
            p_sw = 0.0
            p_ctrl = self._P_ctrl if stage == "inverter" else 0.0
            if stage == "shunt":
                R_eq, V_0 = self._load_R, 0.0
                label = "shunt_stage"
            elif stage == "diode_bridge":
                R_eq, V_0 = diode_bridge_equivalent(params, load_resistance_ohm=self._load_R)
                label = "diode_bridge"
            else:
                R_eq, V_0 = 0.0, self._V0_bus
                label = "bridge_off"
            Zd = complex(self._R + R_eq, w_e * L)
            lam_d = -Zd / L
            eps_h = cmath.exp(0.5 * lam_d * h)
            eps = eps_h * eps_h
            phi = _psi(lam_d * h, eps)
            r = 2.0 * lam_d.real * h
            psi2 = _psi(r, math.exp(r)).real
            p_cond_sum = 0.0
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
                p_cond_sum += 2.0 * self._V_f * 3.0 / math.pi * a_abs
                p_load_sum += 1.5 * R_eq * m2
                a = abs(i)
                if a > i_peak:
                    i_peak = a
            u_avg = sum_u / n
            mean_i2 = sum_i2 / n
            p_cond = p_cond_sum / n if V_0 > 0.0 else 0.0
            di_avg = 0j
            if stage == "shunt":
                di_avg = 1j * K_e / Zd
            elif E > V_0:
                di_avg = 1j * K_e / Zd
        i_avg = sum_i / n
        # _finish advances θ itself; keep the sub-step sum consistent
        self._theta = theta - w_e * h_macro
        self._wf = hall.speed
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
            foc,
            sum_pt / n,
        )
