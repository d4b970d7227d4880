"""The corner control state machine of thesis Table 5.1 with fault detection and injection.

States: S1 ``READY`` (bridge off), S2 ``EXECUTING`` (FOC on, damping law applied),
S3 ``FAULT`` (bridge off, latched). Transitions:

==  =============================================  ==================
a   ``enable()``: READY → EXECUTING                 Control_enable = 1
b   ``force_idle()``: EXECUTING → READY             Force_idle = 1
c   any active fault: READY/EXECUTING → FAULT       Overcurrent OR Overtemperature
d   ``fault_reset()``: FAULT → READY if no fault    Fault_reset AND no fault
==  =============================================  ==================

Condition c is extended from Table 5.1's overcurrent/overtemperature to DC
overvoltage and sensor faults (both trip the bridge in the same way); d needs
every fault clear. Any other request is rejected with a reason and leaves the
state unchanged. The corner owns one machine per corner and passes
``bridge_on = machine.bridge_on`` to :meth:`regen_suspension.plant.drive.Drive.step`.

Faults are evaluated by :meth:`CornerStateMachine.update` from measured values
(phase current amplitude, winding/magnet temperature, DC-bus voltage, Hall
plausibility) plus injected conditions (:meth:`inject_fault`) that persist for a
given simulated time, as the ROS ``inject_fault`` service needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import TYPE_CHECKING

from regen_suspension.faults import FaultCode

if TYPE_CHECKING:
    from regen_suspension.physics.machine import MachineParams

__all__ = [
    "INJECTABLE_FAULTS",
    "ControlState",
    "CornerStateMachine",
    "FaultKind",
    "Transition",
    "TransitionResult",
]


class ControlState(IntEnum):
    """Table 5.1 states; values equal regen_suspension_msgs/ControlState constants."""

    READY = 1
    EXECUTING = 2
    FAULT = 3


class FaultKind(IntEnum):
    """Faults the state machine detects; values are the codes of the fault table (:mod:`regen_suspension.faults`)."""

    OVERCURRENT = FaultCode.OVERCURRENT
    OVERTEMPERATURE = FaultCode.OVERTEMPERATURE
    DC_OVERVOLTAGE = FaultCode.DC_OVERVOLTAGE
    SENSOR_FAULT = FaultCode.SENSOR_FAULT


INJECTABLE_FAULTS: tuple[FaultKind, ...] = tuple(FaultKind)


class Transition(IntEnum):
    """Commands; values equal regen_suspension_msgs/CornerCommand constants (a, b, d)."""

    ENABLE = 1
    FORCE_IDLE = 2
    FAULT_RESET = 3


@dataclass(frozen=True)
class TransitionResult:
    """Outcome of a command or of fault detection.

    Attributes
    ----------
    accepted
        False if the transition is not allowed from the previous state.
    state
        State after handling.
    message
        Reason when rejected, else a short confirmation.
    transition
        Table 5.1 letter that fired (``"a"``, ``"b"``, ``"c"``, ``"d"``) or ``""``.
    """

    accepted: bool
    state: ControlState
    message: str
    transition: str = ""

    def __bool__(self) -> bool:
        return self.accepted


@dataclass
class _Injected:
    remaining_s: float
    value: float
    one_step: bool


class CornerStateMachine:
    """Table 5.1 state machine with overcurrent, overtemperature, DC-overvoltage and sensor faults.

    Parameters
    ----------
    params
        Thresholds from :class:`~regen_suspension.physics.machine.MachineParams`
        (``overcurrent_A``, ``winding_limit_C``, ``magnet_limit_C``, ``dc_overvoltage_V``);
        the keywords override them.
    overcurrent_A
        Trip threshold on the dq current amplitude |i| [A].
    winding_limit_C, magnet_limit_C
        Overtemperature thresholds (Table 4.2: 180 °C, 150 °C).
    dc_overvoltage_V
        DC-bus trip [V].
    """

    def __init__(
        self,
        params: MachineParams | None = None,
        *,
        overcurrent_A: float | None = None,
        winding_limit_C: float | None = None,
        magnet_limit_C: float | None = None,
        dc_overvoltage_V: float | None = None,
    ) -> None:
        # thresholds: explicit keyword > params > Table 4.2 / assumed defaults
        defaults = (60.0, 180.0, 150.0, 60.0)
        if params is not None:
            defaults = (params.overcurrent_A, params.winding_limit_C, params.magnet_limit_C, params.dc_overvoltage_V)
        overcurrent_A = defaults[0] if overcurrent_A is None else overcurrent_A
        winding_limit_C = defaults[1] if winding_limit_C is None else winding_limit_C
        magnet_limit_C = defaults[2] if magnet_limit_C is None else magnet_limit_C
        dc_overvoltage_V = defaults[3] if dc_overvoltage_V is None else dc_overvoltage_V
        for name, v in (
            ("overcurrent_A", overcurrent_A),
            ("winding_limit_C", winding_limit_C),
            ("magnet_limit_C", magnet_limit_C),
            ("dc_overvoltage_V", dc_overvoltage_V),
        ):
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name}: must be finite and > 0, got {v!r}")
        self.overcurrent_A = overcurrent_A
        self.winding_limit_C = winding_limit_C
        self.magnet_limit_C = magnet_limit_C
        self.dc_overvoltage_V = dc_overvoltage_V
        self._state = ControlState.READY
        self._measured: dict[FaultKind, float] = {}
        self._injected: dict[FaultKind, _Injected] = {}
        self._values: dict[FaultKind, float] = {}
        self.history: list[TransitionResult] = []

    @classmethod
    def from_params(cls, params: MachineParams) -> CornerStateMachine:
        """Thresholds from :class:`~regen_suspension.physics.machine.MachineParams`."""
        return cls(params)

    # ---------------------------------------------------------------- queries
    @property
    def state(self) -> ControlState:
        """Current state."""
        return self._state

    @property
    def bridge_on(self) -> bool:
        """True only in EXECUTING: outside it the bridge is off (fail-safe loss damping)."""
        return self._state is ControlState.EXECUTING

    @property
    def active_faults(self) -> frozenset[FaultKind]:
        """Faults whose condition (measured or injected) is present now."""
        return frozenset(self._measured) | frozenset(self._injected)

    @property
    def fault_flags(self) -> int:
        """Bit ``1 << code`` set for every active fault (CornerState.fault_flags)."""
        flags = 0
        for k in self.active_faults:
            flags |= 1 << int(k)
        return flags

    def fault_value(self, kind: FaultKind) -> float:
        """Last value that tripped ``kind`` (A, °C, V; NaN if never)."""
        return self._values.get(kind, math.nan)

    def threshold(self, kind: FaultKind) -> float:
        """Limit ``kind`` is compared with (A, °C, V; NaN for sensor faults)."""
        return {
            FaultKind.OVERCURRENT: self.overcurrent_A,
            FaultKind.OVERTEMPERATURE: min(self.winding_limit_C, self.magnet_limit_C),
            FaultKind.DC_OVERVOLTAGE: self.dc_overvoltage_V,
        }.get(kind, math.nan)

    # --------------------------------------------------------------- commands
    def _result(self, accepted: bool, message: str, transition: str = "") -> TransitionResult:
        r = TransitionResult(accepted, self._state, message, transition)
        if accepted and transition:
            self.history.append(r)
        return r

    def enable(self) -> TransitionResult:
        """Transition a: READY → EXECUTING."""
        if self._state is ControlState.READY:
            if self.active_faults:
                return self._result(False, f"enable rejected: fault present ({self._fault_names()})")
            self._state = ControlState.EXECUTING
            return self._result(True, "control enabled (a): READY -> EXECUTING", "a")
        if self._state is ControlState.EXECUTING:
            return self._result(False, "enable rejected: already EXECUTING")
        return self._result(False, "enable rejected: in FAULT, send FAULT_RESET first")

    def force_idle(self) -> TransitionResult:
        """Transition b: EXECUTING → READY."""
        if self._state is ControlState.EXECUTING:
            self._state = ControlState.READY
            return self._result(True, "forced idle (b): EXECUTING -> READY", "b")
        if self._state is ControlState.READY:
            return self._result(False, "force idle rejected: already READY")
        return self._result(False, "force idle rejected: in FAULT, send FAULT_RESET first")

    def fault_reset(self) -> TransitionResult:
        """Transition d: FAULT → READY when no fault is left."""
        if self._state is not ControlState.FAULT:
            return self._result(False, f"fault reset rejected: not in FAULT (state {self._state.name})")
        if self.active_faults:
            return self._result(False, f"fault reset rejected: fault still present ({self._fault_names()})")
        self._state = ControlState.READY
        return self._result(True, "fault reset (d): FAULT -> READY", "d")

    def command(self, code: int | str) -> TransitionResult:
        """Dispatch a CornerCommand code (1 ENABLE, 2 FORCE_IDLE, 3 FAULT_RESET) or its name
        (``"enable"``, ``"force_idle"``, ``"fault_reset"``, any case); unknown ones are rejected."""
        if isinstance(code, str):
            names = {t.name: t for t in Transition}
            t = names.get(code.strip().upper())
            code = int(t) if t is not None else -1
        if code == Transition.ENABLE:
            return self.enable()
        if code == Transition.FORCE_IDLE:
            return self.force_idle()
        if code == Transition.FAULT_RESET:
            return self.fault_reset()
        return self._result(False, f"unknown command {code!r} (1 ENABLE, 2 FORCE_IDLE, 3 FAULT_RESET)")

    # ----------------------------------------------------------------- faults
    def inject_fault(self, kind: FaultKind | int, duration_s: float = 0.0, value: float | None = None) -> str:
        """Inject a fault condition that persists ``duration_s`` of simulated time (0 = the next update only).

        Returns a confirmation message. ``value`` is the reported value (default:
        just over the threshold). Raises ``ValueError`` for an unknown kind or a
        bad duration.
        """
        try:
            k = FaultKind(int(kind))
        except ValueError:
            raise ValueError(
                f"kind: cannot inject fault code {kind!r} (injectable: "
                + ", ".join(f"{f.name}={int(f)}" for f in INJECTABLE_FAULTS)
                + ")"
            ) from None
        if not (math.isfinite(duration_s) and duration_s >= 0.0):
            raise ValueError(f"duration_s: must be finite and >= 0, got {duration_s!r}")
        if value is None or value == 0.0 or not math.isfinite(value):
            th = self.threshold(k)
            value = th * 1.05 if math.isfinite(th) else 1.0
        self._injected[k] = _Injected(duration_s, float(value), duration_s == 0.0)
        self._values[k] = float(value)
        return f"injected {k.name} for {duration_s:g} s"

    def clear_injected(self) -> None:
        """Drop every injected condition (measured faults stay)."""
        self._injected.clear()

    def update(
        self,
        dt_s: float = 0.0,
        current_A: float = 0.0,
        winding_C: float = -math.inf,
        magnet_C: float = -math.inf,
        dc_bus_V: float = 0.0,
        sensor_ok: bool = True,
    ) -> TransitionResult | None:
        """Evaluate the fault conditions for one step; fires transition c if any is present.

        Parameters
        ----------
        dt_s
            Step length; injected conditions age by it after this evaluation [s].
        current_A
            Phase current amplitude |i_dq| [A].
        winding_C, magnet_C
            Temperatures [°C].
        dc_bus_V
            DC-bus voltage [V].
        sensor_ok
            False when a sensor is implausible.

        Returns
        -------
        TransitionResult or None
            The c transition if it fired this step, else None.
        """
        m: dict[FaultKind, float] = {}
        if abs(current_A) > self.overcurrent_A:
            m[FaultKind.OVERCURRENT] = abs(current_A)
        if winding_C > self.winding_limit_C or magnet_C > self.magnet_limit_C:
            m[FaultKind.OVERTEMPERATURE] = max(winding_C, magnet_C)
        if dc_bus_V > self.dc_overvoltage_V:
            m[FaultKind.DC_OVERVOLTAGE] = dc_bus_V
        if not sensor_ok:
            m[FaultKind.SENSOR_FAULT] = 1.0
        self._measured = m
        self._values.update(m)
        result: TransitionResult | None = None
        if self.active_faults and self._state is not ControlState.FAULT:
            prev = self._state.name
            self._state = ControlState.FAULT
            result = self._result(True, f"fault (c): {prev} -> FAULT ({self._fault_names()})", "c")
        # age the injected conditions
        for k in list(self._injected):
            inj = self._injected[k]
            if inj.one_step:
                del self._injected[k]
                continue
            inj.remaining_s -= dt_s
            if inj.remaining_s <= 0.0:
                del self._injected[k]
        return result

    def _fault_names(self) -> str:
        return ", ".join(sorted(k.name for k in self.active_faults))
