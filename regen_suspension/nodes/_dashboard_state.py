"""What the road-test console shows (thesis Fig. 6.19), without ROS: the state snapshot and its JSON.

:class:`DashboardState` takes the messages the ``dashboard`` node receives
(CornerState as raw CDR, AxlePower, VehicleState, BatteryState, Fault,
DiagnosticArray, Clock, parameter values) and turns them into one JSON-ready
snapshot for the browser: a view per corner, the axles, the battery, the
vehicle, the fault log and a strip-chart sample. It also parses what the page
sends (:func:`parse_damping_request`, :func:`parse_command`) and books the
answers of the corners' parameter and command services
(:meth:`DashboardState.param_result`, :meth:`DashboardState.command_result`),
so the node itself is a thin adapter. Messages are duck-typed: the unit tests
pass real message objects, no rclpy needed.

Units on the wire: rpm, A, N, m/s, W, J, °C, V, %, s. Non-finite numbers become
``null`` (JSON has no NaN).
"""

from __future__ import annotations

import math
import struct
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from regen_suspension import topics

__all__ = [
    "CHART_SIGNALS",
    "COMMANDS",
    "CONTROL_STATE_NAMES",
    "DAMPING_FIELDS",
    "DAMPING_MODE",
    "FAULT_NAMES",
    "DashboardState",
    "ParamChange",
    "decode_clock",
    "fault_names",
    "finite",
    "parse_command",
    "parse_damping_request",
]

RPM_PER_RADPS = 60.0 / (2.0 * math.pi)

# ControlState values (Table 5.1) and the words the page shows.
CONTROL_STATE_NAMES: dict[int, str] = {1: "READY", 2: "EXECUTING", 3: "FAULT"}

# Fault codes of regen_suspension_msgs/Fault, by value.
FAULT_NAMES: dict[int, str] = {
    0: "OVERCURRENT",
    1: "OVERTEMPERATURE",
    2: "DC_OVERVOLTAGE",
    3: "DC_UNDERVOLTAGE",
    4: "EXCITATION_TIMEOUT",
    5: "SENSOR_FAULT",
    6: "OVERPRESSURE",
    7: "CAVITATION",
    8: "NODE_LOST",
    9: "BATTERY_FULL",
}
_CORNER_LABELS = {i: c.upper() for i, c in enumerate(topics.CORNERS)}

# Damping law parameters the page edits: parameter name -> the mode it belongs to.
DAMPING_FIELDS: dict[str, str] = {
    "damping.ceq": "constant_ceq",
    "damping.coefficient": "linear",
    "damping.shunt_resistance": "shunt",
    "damping.skyhook_gain": "skyhook",
    "damping.groundhook_gain": "groundhook",
}
DAMPING_MODE = "damping.mode"

# Page button -> CornerCommand.Request constant (ENABLE=1, FORCE_IDLE=2, FAULT_RESET=3).
COMMANDS: dict[str, int] = {"enable": 1, "idle": 2, "reset": 3}

# Per-corner signals a strip chart can show: key -> (label, unit).
CHART_SIGNALS: dict[str, tuple[str, str]] = {
    "pump_speed_rpm": ("pump speed", "rpm"),
    "iq_ref_A": ("i_q ref", "A"),
    "iq_A": ("i_q", "A"),
    "power_W": ("DC power", "W"),
    "force_N": ("damper force", "N"),
    "stroke_velocity_mps": ("stroke velocity", "m/s"),
    "temperature_winding_C": ("winding temperature", "°C"),
}

# CornerState field -> corner view key (and the scale to its unit)
_CORNER_FIELDS: dict[str, tuple[str, float]] = {
    "pump_speed": ("pump_speed_rpm", RPM_PER_RADPS),
    "current_q_ref": ("iq_ref_A", 1.0),
    "current_q": ("iq_A", 1.0),
    "force": ("force_N", 1.0),
    "stroke_velocity": ("stroke_velocity_mps", 1.0),
    "power_dc": ("power_W", 1.0),
    "power_damper": ("power_damper_W", 1.0),
    "temperature_winding": ("temperature_winding_C", 1.0),
    "temperature_magnet": ("temperature_magnet_C", 1.0),
    "dc_bus_voltage": ("dc_bus_voltage_V", 1.0),
    "energy_dc": ("energy_dc_J", 1.0),
}


def finite(x: Any) -> float | None:
    """``float(x)`` if finite, else None (JSON has no NaN)."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def fault_names(flags: int) -> list[str]:
    """Names of the faults whose bit (1 << code) is set in ``flags``."""
    return [FAULT_NAMES.get(code, f"FAULT_{code}") for code in range(32) if flags & (1 << code)]


def decode_clock(raw: bytes) -> float:
    """Sim time [s] of a serialized ``rosgraph_msgs/Clock`` (CDR: encapsulation, int32 sec, uint32 nanosec)."""
    sec, nsec = struct.unpack_from("<iI", raw, 4)
    return sec + 1e-9 * nsec


@dataclass
class ParamChange:
    """A damping change asked for from the page: parameter values to set, or the reasons it cannot be sent."""

    corner: str
    values: dict[str, Any] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)


def _corner(name: Any) -> str:
    c = str(name).lower()
    if c not in topics.CORNERS:
        raise ValueError(f"unknown corner {name!r} (known: {', '.join(topics.CORNERS)})")
    return c


def parse_damping_request(request: Mapping[str, Any], current: Mapping[str, Any], modes: Sequence[str]) -> ParamChange:
    """What to send to a corner for one press of ``<CORNER> apply``.

    Parameters
    ----------
    request
        ``{"corner": "fl", "values": {"damping.mode": "linear", "damping.ceq": "25", ...}}``
        (field texts as typed).
    current
        The corner's parameter values as last read from it (only changed values are sent).
    modes
        Known damping laws.

    Returns
    -------
    ParamChange
        ``values``: typed values that differ from ``current``; ``errors``: field -> reason
        for texts that are not numbers (range checks are the corner's: its reason is shown).

    Raises
    ------
    ValueError
        Unknown corner or a malformed request.
    """
    corner = _corner(request.get("corner"))
    fields = request.get("values")
    if not isinstance(fields, Mapping):
        raise ValueError("values: expected an object of parameter name -> text")
    out = ParamChange(corner)
    for name, text in fields.items():
        if name == DAMPING_MODE:
            mode = str(text)
            if mode not in modes:
                out.errors[name] = f"{name}: unknown law {mode!r} (known: {', '.join(modes)})"
            elif current.get(name) != mode:
                out.values[name] = mode
            continue
        if name not in DAMPING_FIELDS:
            raise ValueError(f"{name}: not a damping parameter (known: {DAMPING_MODE}, {', '.join(DAMPING_FIELDS)})")
        s = str(text).strip()
        try:
            v = float(s)
        except ValueError:
            out.errors[name] = f"{name}: not a number: {s!r}"
            continue
        if not math.isfinite(v):
            out.errors[name] = f"{name}: must be finite, got {s!r}"
            continue
        if current.get(name) != v:
            out.values[name] = v
    return out


def parse_command(request: Mapping[str, Any]) -> tuple[str, int]:
    """``(corner, CornerCommand code)`` of ``{"corner": "rr", "command": "idle"}``.

    Raises
    ------
    ValueError
        Unknown corner or command.
    """
    corner = _corner(request.get("corner"))
    name = str(request.get("command"))
    if name not in COMMANDS:
        raise ValueError(f"unknown command {name!r} (known: {', '.join(COMMANDS)})")
    return corner, COMMANDS[name]


class _CornerView:
    """What the dashboard knows about one corner."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.values: dict[str, float | None] = {}
        self.control_state = 0
        self.mode = ""
        self.fault_flags = 0
        self.step = 0
        self.t_state: float | None = None  # sim time of the last CornerState [s]
        self.in_graph = False
        self.params: dict[str, Any] = {}
        self.param_reasons: dict[str, str] = {}
        self.param_message = ""
        self.command_message = ""
        self.command_ok: bool | None = None
        self.lost_events = 0
        self._was_lost = False

    def status(self, sim_time: float | None, lost_timeout: float) -> str:
        if self.t_state is None:
            return "LOST" if self._was_lost else "WAITING"
        if not self.in_graph:
            return "LOST"
        if sim_time is not None and sim_time - self.t_state > lost_timeout:
            return "LOST"
        return CONTROL_STATE_NAMES.get(self.control_state, f"STATE_{self.control_state}")


class DashboardState:
    """The state of the road-test console, updated from messages, read as a JSON-ready snapshot.

    Parameters
    ----------
    lost_timeout
        A corner whose last CornerState is older than this in sim time (while /clock
        advances), or that left the graph, is shown LOST [s].
    history_s
        Length of the strip charts [s of sim time].
    fault_log_size
        Entries kept in the fault log.
    """

    def __init__(self, lost_timeout: float = 1.0, history_s: float = 30.0, fault_log_size: int = 200) -> None:
        from regen_suspension.nodes._cdr import CornerStateCodec

        self.lost_timeout = lost_timeout
        self.history_s = history_s
        self._codec = CornerStateCodec()
        self._ix = {n: i for i, n in enumerate(self._codec.names)}
        self._pick = [(self._ix[f], key, scale) for f, (key, scale) in _CORNER_FIELDS.items()]
        self.corners = {c: _CornerView(c) for c in topics.CORNERS}
        self.axles: dict[str, dict[str, Any]] = {a: {} for a in topics.AXLES}
        self.battery: dict[str, Any] = {}
        self.vehicle: dict[str, Any] = {}
        self.sim_time: float | None = None
        self.fault_log: deque[dict[str, Any]] = deque(maxlen=fault_log_size)
        self.fault_seq = 0
        self.diagnostics: dict[str, dict[str, Any]] = {}
        self.history: deque[list[float | None]] = deque()
        self._t_sample: float | None = None

    # -- inputs ------------------------------------------------------------------------------
    def on_corner_state(self, corner: str, raw: bytes) -> None:
        """A serialized CornerState of ``corner`` (decoded with the raw CDR codec)."""
        sec, nsec, _fid, _cid, cs, mode, v = self._codec.decode(raw)
        view = self.corners[corner]
        view.values = {key: finite(float(v[i]) * scale) for i, key, scale in self._pick}
        view.control_state = int(cs)
        view.mode = mode
        view.fault_flags = int(v[self._ix["fault_flags"]])
        view.step = int(v[self._ix["step"]])
        view.t_state = sec + 1e-9 * nsec
        view.in_graph = True
        if self.sim_time is None or view.t_state > self.sim_time:
            self.sim_time = view.t_state

    def on_clock(self, t: float) -> None:
        """Sim time from /clock [s]; a jump back (a new run, a replay loop) clears the charts."""
        if self.sim_time is not None and t < self.sim_time - 1.0:
            self.history.clear()
            self._t_sample = None
            for view in self.corners.values():
                view.t_state = None if view.t_state is not None and view.t_state > t else view.t_state
        self.sim_time = t

    def on_axle_power(self, axle: str, m: Any) -> None:
        """An AxlePower message of ``axle``."""
        self.axles[axle] = {
            "power_W": finite(m.power_sum),
            "power_left_W": finite(m.power_left),
            "power_right_W": finite(m.power_right),
            "energy_J": finite(m.energy_sum),
            "energy_damper_J": finite(m.energy_damper_sum),
            "power_damper_W": finite(m.power_damper_sum),
            "eta_g": finite(m.eta_g),
            "dissipative_load": bool(m.dissipative_load),
        }

    def on_vehicle_state(self, m: Any) -> None:
        """A VehicleState message."""
        self.vehicle = {
            "speed_kmh": finite(m.speed * 3.6),
            "distance_m": finite(m.distance),
            "real_time_factor": finite(m.real_time_factor),
            "step": int(m.step),
            "failsafe": [bool(x) for x in m.corner_failsafe],
        }
        t = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
        if self.sim_time is None or t > self.sim_time:
            self.sim_time = t

    def on_battery(self, m: Any) -> None:
        """A sensor_msgs/BatteryState (percentage is a fraction, as ROS defines it)."""
        status = {1: "charging", 2: "discharging", 3: "not charging", 4: "full"}.get(int(m.power_supply_status), "")
        self.battery = {
            "soc_pct": finite(100.0 * m.percentage),
            "voltage_V": finite(m.voltage),
            "current_A": finite(m.current),
            "status": status,
        }

    def on_fault(self, m: Any) -> None:
        """A Fault message: appended to the fault log."""
        cid = int(m.corner.id)
        self.fault_seq += 1
        self.fault_log.append(
            {
                "seq": self.fault_seq,
                "t": finite(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec),
                "corner": _CORNER_LABELS.get(cid, "vehicle"),
                "code": FAULT_NAMES.get(int(m.code), f"FAULT_{m.code}"),
                "active": bool(m.active),
                "severity": int(m.severity),
                "value": finite(m.value),
                "threshold": finite(m.threshold),
                "message": str(m.message),
                "source": str(m.source),
            }
        )

    def on_diagnostics(self, m: Any) -> None:
        """A DiagnosticArray: the latest status per name."""
        level_names = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
        for st in m.status:
            level = st.level[0] if isinstance(st.level, bytes | bytearray) else int(st.level)
            self.diagnostics[str(st.name)] = {"level": level_names.get(level, str(level)), "message": str(st.message)}

    def on_parameters(self, corner: str, values: Mapping[str, Any]) -> None:
        """Parameter values of a corner (read from it, or from /parameter_events)."""
        self.corners[corner].params.update(values)

    def set_in_graph(self, present: Mapping[str, bool]) -> list[str]:
        """Which corner nodes are in the ROS graph; returns the corners that (re)joined."""
        joined = []
        for c, here in present.items():
            view = self.corners[c]
            if here and not view.in_graph:
                joined.append(c)
            if not here and view.in_graph:
                view.lost_events += 1
                view._was_lost = True
            view.in_graph = here
        return joined

    # -- answers of the corners' services -----------------------------------------------------
    def param_result(self, change: ParamChange, successful: bool, reason: str) -> dict[str, Any]:
        """Book the answer of ``set_parameters_atomically`` for ``change``; returns what the page shows.

        A rejection puts the node's reason next to the field it names (or next to every
        field sent when it names none); the corner keeps its old values.
        """
        view = self.corners[change.corner]
        for name in change.values:
            view.param_reasons.pop(name, None)
        for name, why in change.errors.items():
            view.param_reasons[name] = why
        if successful:
            view.params.update(change.values)
            sent = ", ".join(
                f"{k.removeprefix('damping.')}={v:g}" if isinstance(v, float) else f"{v}"
                for k, v in change.values.items()
            )
            view.param_message = f"applied {sent}" if change.values else "no change"
        else:
            named = [n for n in change.values if n in reason]
            for name in named or list(change.values):
                view.param_reasons[name] = f"rejected: {reason}"
            view.param_message = f"rejected by /{change.corner}/corner_controller: {reason}"
        if change.errors and not change.values:
            view.param_message = "not sent: " + "; ".join(change.errors.values())
        return {
            "corner": change.corner,
            "ok": successful and not change.errors,
            "message": view.param_message,
            "reasons": dict(view.param_reasons),
            "params": dict(view.params),
        }

    def command_result(self, corner: str, command: str, accepted: bool, state: int, message: str) -> dict[str, Any]:
        """Book the answer of ``/<corner>/command``; returns what the page shows."""
        view = self.corners[corner]
        view.command_ok = accepted
        verdict = "accepted" if accepted else "rejected"
        view.command_message = f"{command}: {verdict}: {message}"
        if accepted and state:
            view.control_state = int(state)
        return {
            "corner": corner,
            "ok": accepted,
            "message": view.command_message,
            "state": CONTROL_STATE_NAMES.get(state, ""),
        }

    # -- outputs -------------------------------------------------------------------------------
    def corner_snapshot(self, corner: str) -> dict[str, Any]:
        view = self.corners[corner]
        return {
            "status": view.status(self.sim_time, self.lost_timeout),
            "mode": view.mode,
            "values": dict(view.values),
            "faults": fault_names(view.fault_flags),
            "t_state": finite(view.t_state) if view.t_state is not None else None,
            "params": dict(view.params),
            "reasons": dict(view.param_reasons),
            "param_message": view.param_message,
            "command_message": view.command_message,
            "command_ok": view.command_ok,
            "lost_events": view.lost_events,
        }

    def sample(self) -> list[float | None] | None:
        """Add one strip-chart row (sim time, front and rear power, every corner's chart signals)
        if sim time advanced; returns it (None if not), keeping the last ``history_s`` seconds."""
        t = self.sim_time
        if t is None or (self._t_sample is not None and t <= self._t_sample):
            return None
        self._t_sample = t
        row: list[float | None] = [t, self.axles["front"].get("power_W"), self.axles["rear"].get("power_W")]
        for c in topics.CORNERS:
            vals = self.corners[c].values
            row += [vals.get(k) for k in CHART_SIGNALS]
        self.history.append(row)
        while self.history and self.history[0][0] is not None and t - float(self.history[0][0]) > self.history_s:
            self.history.popleft()
        return row

    @staticmethod
    def columns() -> list[str]:
        """Names of a strip-chart row's columns."""
        return ["t", "front.power_W", "rear.power_W", *(f"{c}.{k}" for c in topics.CORNERS for k in CHART_SIGNALS)]

    def snapshot(self, row: list[float | None] | None = None, faults: int = 50) -> dict[str, Any]:
        """Everything the page shows, JSON-ready (the last ``faults`` fault-log entries)."""
        log: Iterable[dict[str, Any]] = list(self.fault_log)[-faults:]
        return {
            "type": "snapshot",
            "sim_time": finite(self.sim_time) if self.sim_time is not None else None,
            "vehicle": dict(self.vehicle),
            "battery": dict(self.battery),
            "axles": {a: dict(v) for a, v in self.axles.items()},
            "corners": {c: self.corner_snapshot(c) for c in topics.CORNERS},
            "faults": list(log),
            "fault_seq": self.fault_seq,
            "diagnostics": dict(self.diagnostics),
            "sample": row,
        }

    def history_message(self) -> dict[str, Any]:
        """The strip charts so far, for a browser that connects late."""
        return {
            "type": "history",
            "columns": self.columns(),
            "signals": {k: {"label": lab, "unit": u} for k, (lab, u) in CHART_SIGNALS.items()},
            "history_s": self.history_s,
            "rows": list(self.history),
        }
