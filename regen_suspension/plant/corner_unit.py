"""A corner as its controller runs it: the corner model plus what the controller adds around it.

:class:`CornerUnit` is the one implementation of a corner's per-step behaviour,
used by the ``corner_controller`` node (which only moves messages), by the
batch run loop (:func:`regen_suspension.plant.run.run_batch`, ``up --batch``)
and by studies. Around :class:`~regen_suspension.plant.corner.Corner` (for the fast
fidelity its kernel-backed drop-in :class:`~regen_suspension.plant.kernel_corner.KernelCorner`,
≈ 14 µs a coupled step instead of ≈ 95 µs) it adds

* the damping parameters as on the ROS graph (``damping.mode``, ``damping.ceq``,
  ...), validated by :class:`~regen_suspension.control.laws.DampingCommand`; a
  change requested between steps acts from the next step;
* the body/hub velocity observer of the semi-active laws (skyhook, groundhook):
  the excitation carries accelerations only, so the absolute velocities are a
  leaky trapezoidal integral of them (:class:`VelocityObserver`);
* the stroke acceleration of the step (body minus hub acceleration) that the
  corner's second-order coupling uses;
* a sim-time fault schedule (:class:`ScheduledFault`, ``up --inject``): a fault is
  injected at the first step whose time reaches its start, so a distributed and a
  batch run inject it at the same step;
* the dissipative-load routing of the DC power it reports (§2.1.2,
  :func:`route_dc_power`), the relay the axle ECU switches when the battery is full.

No rclpy here.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

from regen_suspension.control.laws import DAMPING_MODES, DampingCommand
from regen_suspension.control.state_machine import ControlState
from regen_suspension.faults import FAULT_CODES, FAULT_NAMES, STATE_MACHINE_FAULTS
from regen_suspension.plant.corner import Corner, CornerOutput, CouplingCorrector
from regen_suspension.plant.lockstep import CornerReply

if TYPE_CHECKING:  # the kernel (numba, ≈ 0.35 s to import) only where a fast corner is built
    from regen_suspension.plant.kernel_corner import KernelCorner

__all__ = [
    "DAMPING_DEFAULTS",
    "DAMPING_PARAMETERS",
    "INJECTABLE_FAULTS",
    "LAW_VALUE_PARAMETER",
    "VELOCITY_LEAK_S",
    "CornerUnit",
    "ScheduledFault",
    "VelocityObserver",
    "check_damping",
    "damping_command_kwargs",
    "default_law",
    "parse_fault_schedule",
    "parse_law",
    "route_dc_power",
]

# ROS parameter name (on each corner) -> DampingCommand field, with its unit.
DAMPING_PARAMETERS: dict[str, tuple[str, str]] = {
    "damping.ceq": ("ceq_mA_per_rpm", "mA/rpm"),
    "damping.coefficient": ("coefficient_Nspm", "N·s/m"),
    "damping.shunt_resistance": ("resistance_ohm", "Ω"),
    "damping.skyhook_gain": ("skyhook_gain_Nspm", "N·s/m"),
    "damping.groundhook_gain": ("groundhook_gain_Nspm", "N·s/m"),
}
# the parameter that carries the value of each law in ``--law MODE[:VALUE]`` (None: no value)
LAW_VALUE_PARAMETER: dict[str, str | None] = {
    "constant_ceq": "damping.ceq",
    "linear": "damping.coefficient",
    "shunt": "damping.shunt_resistance",
    "skyhook": "damping.skyhook_gain",
    "groundhook": "damping.groundhook_gain",
    "open_circuit": None,
    "short_circuit": None,
}
# the damping parameter defaults of every corner (the corner_controller declares these).
# c_eq 6 mA/rpm: the prototype's best harvest/comfort compromise of the c_eq sweep on the full car
# (config/sweeps/ceq_full_car.yaml, docs/sweeps.md): on ISO C at 50 km/h 57 W of 288 W damper power
# (η_g 0.20) at a_w 1.52 m/s², against 24 W (η_g 0.08) at a_w 1.93 m/s² with the former 20 mA/rpm.
DAMPING_DEFAULTS: dict[str, Any] = {
    "damping.mode": "constant_ceq",
    "damping.ceq": 6.0,
    "damping.coefficient": 1500.0,
    "damping.shunt_resistance": 0.14,
    "damping.skyhook_gain": 2000.0,
    "damping.groundhook_gain": 2000.0,
}
VELOCITY_LEAK_S = 2.0  # assumed: integrator time constant of the skyhook/groundhook velocity estimate
# faults that can be injected into a corner (the state machine's trip conditions)
INJECTABLE_FAULTS: tuple[str, ...] = tuple(c.name for c in STATE_MACHINE_FAULTS)


def default_law() -> str:
    """The corners' default damping law as ``MODE[:VALUE]`` (``constant_ceq:6``), from :data:`DAMPING_DEFAULTS`."""
    mode = str(DAMPING_DEFAULTS["damping.mode"])
    pname = LAW_VALUE_PARAMETER[mode]
    return mode if pname is None else f"{mode}:{DAMPING_DEFAULTS[pname]:g}"


def damping_command_kwargs(values: Mapping[str, Any]) -> dict[str, Any]:
    """Translate ``{"damping.mode": ..., "damping.ceq": ...}`` into ``DampingCommand`` keywords."""
    kw: dict[str, Any] = {"mode": values["damping.mode"]}
    for pname, (field_name, _unit) in DAMPING_PARAMETERS.items():
        if pname in values:
            kw[field_name] = values[pname]
    return kw


def check_damping(values: Mapping[str, Any]) -> str | None:
    """``None`` if the damping parameters make a valid law, else the reason (one line)."""
    mode = values.get("damping.mode")
    if mode not in DAMPING_MODES:
        return f"damping.mode: unknown law {mode!r} (known: {', '.join(DAMPING_MODES)})"
    try:
        DampingCommand(**damping_command_kwargs(values))
    except (TypeError, ValueError) as exc:
        return f"damping: {exc}"
    return None


def parse_law(text: str) -> dict[str, Any]:
    """``"skyhook:2000"`` -> ``{"damping.mode": "skyhook", "damping.skyhook_gain": 2000.0}``.

    Raises
    ------
    ValueError
        One line: unknown law, missing/extra/non-numeric value, or a value the law rejects.
    """
    mode, sep, value = str(text).strip().partition(":")
    mode = mode.strip().lower()
    if mode not in LAW_VALUE_PARAMETER:
        raise ValueError(f"unknown damping law {mode!r} (known: {', '.join(LAW_VALUE_PARAMETER)})")
    pname = LAW_VALUE_PARAMETER[mode]
    values: dict[str, Any] = {"damping.mode": mode}
    if pname is None:
        if sep:
            raise ValueError(f"{mode} takes no value, got {text!r}")
    elif sep:
        try:
            values[pname] = float(value)
        except ValueError:
            unit = DAMPING_PARAMETERS[pname][1]
            raise ValueError(f"{mode}: value must be a number [{unit}], got {value!r}") from None
        if not math.isfinite(values[pname]):
            raise ValueError(f"{mode}: value must be finite, got {value!r}")
    reason = check_damping({**DAMPING_DEFAULTS, **values})
    if reason:
        raise ValueError(reason)
    return values


def route_dc_power(power_dc_W: float, to_load: bool) -> tuple[float, float]:
    """Split a corner's DC power into (to the 48 V bus, to the dissipative load) [W] (§2.1.2).

    With the relay on the load only the generated (positive) power goes there; what
    the inverter draws from the bus (negative) still comes from the bus.
    """
    if to_load and power_dc_W > 0.0:
        return 0.0, power_dc_W
    return power_dc_W, 0.0


class ScheduledFault(NamedTuple):
    """A fault injected into one corner at a sim time (``up --inject CORNER:FAULT@T[+D]``)."""

    corner: str
    """Corner name (``fl``, ``fr``, ``rl``, ``rr``)."""
    code: int
    """Fault code of ``Fault.msg``."""
    at_s: float
    """Sim time of the injection [s]."""
    duration_s: float
    """How long the fault condition lasts [s] (the state stays FAULT until a reset)."""

    def first_step(self, dt_s: float) -> int:
        """The first step whose time k·dt reaches :attr:`at_s`."""
        return max(0, math.ceil(self.at_s / dt_s - 1e-9))

    def text(self) -> str:
        """Back to the ``CORNER:FAULT@T+D`` form."""
        name = FAULT_NAMES[self.code].lower()
        return f"{self.corner}:{name}@{self.at_s:g}+{self.duration_s:g}"


def parse_fault_schedule(
    text: str | Iterable[str], corners: Sequence[str] = ("fl", "fr", "rl", "rr")
) -> tuple[ScheduledFault, ...]:
    """Parse ``"rr:overcurrent@2.0+0.5, fl:sensor_fault@1"`` (duration default 0.5 s).

    Raises
    ------
    ValueError
        One line naming the bad entry and what is expected.
    """
    items = [t.strip() for t in text.split(",")] if isinstance(text, str) else [str(t).strip() for t in text]
    out: list[ScheduledFault] = []
    form = "CORNER:FAULT@T_S[+DURATION_S], e.g. rr:overcurrent@2.0+0.5"
    for item in items:
        if not item:
            continue
        corner, sep, rest = item.partition(":")
        fault, sep2, times = rest.partition("@")
        if not sep or not sep2:
            raise ValueError(f"fault schedule {item!r}: expected {form}")
        corner = corner.strip().lower()
        if corner not in corners:
            raise ValueError(f"fault schedule {item!r}: unknown corner {corner!r} (known: {', '.join(corners)})")
        name = fault.strip().upper()
        if name not in INJECTABLE_FAULTS:
            known = ", ".join(n.lower() for n in INJECTABLE_FAULTS)
            raise ValueError(f"fault schedule {item!r}: {fault.strip()!r} cannot be injected (known: {known})")
        at_text, _, dur_text = times.partition("+")
        try:
            at_s = float(at_text)
            duration_s = float(dur_text) if dur_text.strip() else 0.5
        except ValueError:
            raise ValueError(f"fault schedule {item!r}: times must be numbers, expected {form}") from None
        if not (math.isfinite(at_s) and at_s >= 0.0 and math.isfinite(duration_s) and duration_s > 0.0):
            raise ValueError(f"fault schedule {item!r}: need T_S >= 0 and DURATION_S > 0, finite")
        out.append(ScheduledFault(corner, FAULT_CODES[name], at_s, duration_s))
    return tuple(out)


class VelocityObserver:
    """Absolute body and hub velocities from the corner's accelerometers.

    Trapezoidal integration, leaky with time constant :data:`VELOCITY_LEAK_S`
    (a 0.08 Hz high-pass, below the 1 Hz body mode) so that it cannot drift.
    """

    __slots__ = ("_dt", "_leak", "_prev", "body_velocity_mps", "hub_velocity_mps")

    def __init__(self) -> None:
        self.body_velocity_mps = 0.0
        self.hub_velocity_mps = 0.0
        self._prev: tuple[float, float] | None = None
        self._dt = -1.0
        self._leak = 1.0

    def update(self, body_accel_mps2: float, hub_accel_mps2: float, dt_s: float) -> tuple[float, float]:
        """Take the accelerations of this step; returns (body, hub) velocity [m/s]."""
        prev = self._prev
        if prev is not None:
            if dt_s != self._dt:
                self._dt, self._leak = dt_s, math.exp(-dt_s / VELOCITY_LEAK_S)
            # v_{k} = (v_{k-1} + (a_{k-1} + a_k)/2 · dt) · exp(-dt/τ)
            self.body_velocity_mps = (self.body_velocity_mps + 0.5 * (prev[0] + body_accel_mps2) * dt_s) * self._leak
            self.hub_velocity_mps = (self.hub_velocity_mps + 0.5 * (prev[1] + hub_accel_mps2) * dt_s) * self._leak
        self._prev = (body_accel_mps2, hub_accel_mps2)
        return self.body_velocity_mps, self.hub_velocity_mps


class CornerUnit:
    """One corner with its damping parameters, velocity observer, fault schedule and load relay.

    Parameters
    ----------
    corner
        The corner model: for the fast fidelity the kernel-backed
        :class:`~regen_suspension.plant.kernel_corner.KernelCorner` (what :meth:`from_settings`
        builds), else the scalar :class:`~regen_suspension.plant.corner.Corner`.
    damping
        Damping parameters as on the ROS graph (``damping.mode`` plus values).
    schedule
        Faults to inject at given sim times (this corner's entries only are used).
    name
        Corner name (``fl`` ...), to pick its schedule entries.
    """

    def __init__(
        self,
        corner: Corner | KernelCorner,
        damping: Mapping[str, Any],
        schedule: Sequence[ScheduledFault] = (),
        name: str = "",
    ) -> None:
        self.corner = corner
        self.coupler = CouplingCorrector(corner)
        self.name = name
        self.damping: dict[str, Any] = {}
        self._pending: dict[str, Any] | None = None
        self.apply_damping(damping)
        self.schedule = tuple(f for f in schedule if not name or f.corner == name)
        self._schedule_done = [False] * len(self.schedule)
        self.observer = VelocityObserver()
        self.dissipative = False
        self.energy_diverted_J = 0.0
        self.out: CornerOutput | None = None
        self.last_step = -1
        self.replies = 0

    @classmethod
    def from_settings(
        cls,
        calibration: str = "prototype",
        fidelity: str = "fast",
        damping: Mapping[str, Any] | None = None,
        enable: bool = True,
        schedule: Sequence[ScheduledFault] = (),
        name: str = "",
    ) -> CornerUnit:
        """A unit set up as a ``corner_controller`` sets itself up at start.

        The fast fidelity steps a :class:`~regen_suspension.plant.kernel_corner.KernelCorner`
        (the compiled kernel, equal to the scalar fast corner to 1e-12), the detailed one the
        scalar :class:`~regen_suspension.plant.corner.Corner`.
        """
        scalar = Corner.from_config(calibration=calibration, fidelity=fidelity)
        corner: Corner | KernelCorner = scalar
        if fidelity == "fast":
            from regen_suspension.plant.kernel_corner import KernelCorner

            corner = KernelCorner(scalar)
        unit = cls(corner, {**DAMPING_DEFAULTS, **(damping or {})}, schedule, name)
        if enable:
            corner.command("enable")
        return unit

    # -- settings ----------------------------------------------------------------------------
    def apply_damping(self, values: Mapping[str, Any]) -> None:
        """Set the damping law now (``ValueError`` with the reason if invalid)."""
        merged = {**self.damping, **values}
        reason = check_damping(merged)
        if reason:
            raise ValueError(reason)
        self.corner.set_damping(**damping_command_kwargs(merged))
        self.damping = merged
        self._semi_active = merged["damping.mode"] in ("skyhook", "groundhook")

    def request_damping(self, values: Mapping[str, Any]) -> None:
        """Set the damping law from the next step (values already validated with :func:`check_damping`)."""
        self._pending = {**(self._pending or self.damping), **values}

    @property
    def mode(self) -> str:
        """Active damping law."""
        return str(self.damping["damping.mode"])

    # -- stepping ----------------------------------------------------------------------------
    def step(
        self,
        step: int,
        dt_s: float,
        stroke_m: float,
        stroke_velocity_mps: float,
        hub_accel_mps2: float,
        body_accel_mps2: float,
    ) -> CornerReply:
        """Lockstep step ``step`` of length ``dt_s`` with the excitation's values; the reply for the vehicle.

        ``power_dc`` of the reply is the DC power the corner delivers, before any routing to
        the dissipative load (the vehicle plant routes it); ``failsafe`` is true when the FOC
        is not executing (passive loss damping only).
        """
        # first correct the previous step with the stroke the vehicle reached (plant.corner, "Coupling"),
        # then apply what changes the corner from this step on
        continues = step == self.last_step + 1
        self.coupler.close(stroke_m, continues)
        if self._pending is not None:
            self.apply_damping(self._pending)
            self._pending = None
        if self.schedule:
            for j, f in enumerate(self.schedule):
                if not self._schedule_done[j] and step >= f.first_step(dt_s):
                    self._schedule_done[j] = True
                    self.corner.inject_fault(f.code, f.duration_s)
        v_body, v_hub = self.observer.update(body_accel_mps2, hub_accel_mps2, dt_s)
        semi_active = self._semi_active
        # stroke = z_body - z_hub, so the stroke acceleration is body minus hub acceleration; the
        # corner integrates the step with v(t) = v_k + a_k·(t - t_k) (second-order coupling)
        r = self.coupler.step(
            stroke_m,
            stroke_velocity_mps,
            dt_s,
            v_body if semi_active else None,
            v_hub if semi_active else None,
            body_accel_mps2 - hub_accel_mps2,
            continues,
        )
        out = r.output
        self.out = out
        self.last_step = step
        self.replies += 1
        if self.dissipative and r.power_dc > 0.0:
            self.energy_diverted_J += r.power_dc * dt_s
        cs = int(out.control_state)
        return CornerReply(step, r.force, r.slope, r.power_damper, r.power_dc, cs, cs != ControlState.EXECUTING)

    def fault_detail(self, code: int) -> tuple[float, float]:
        """(value that tripped fault ``code``, its threshold) in the quantity's unit; NaN if unknown."""
        sm = self.corner.state_machine
        if sm is None:
            return math.nan, math.nan
        return float(sm.fault_value(code)), float(sm.threshold(code))

    def reported(self) -> CornerOutput | None:
        """The last output as the corner reports it: DC power routed by the load relay."""
        out = self.out
        if out is None or (not self.dissipative and self.energy_diverted_J == 0.0):
            return out
        to_bus, to_load = route_dc_power(out.power_dc, self.dissipative)
        return dataclasses.replace(
            out,
            power_dc=to_bus,
            power_load=out.power_load + to_load,
            energy_dc=out.energy_dc - self.energy_diverted_J,
            energy_load=out.energy_load + self.energy_diverted_J,
        )
