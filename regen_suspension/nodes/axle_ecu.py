"""``/<axle>/axle_ecu``: one axle ECU with two channels (front: FL+FR, rear: RL+RR; thesis §6.3).

Thin adapter, no physics. It mirrors its corners' ``state`` (CornerState),
sums axle power and energy and publishes ``<axle>/power`` (AxlePower, 50 Hz sim
time by default; the power of a window is the corners' energy increment over
it, so the energies add up exactly), reads ``/vehicle/battery`` and, when the
battery reports FULL (the vehicle plant then routes the DC power to the
dissipative load, §2.1.2), switches its corners' load relays through
their ``dissipative_load`` parameter (raising a ``BATTERY_FULL`` fault; cleared
when the battery takes charge again). ``/diagnostics`` at 1 Hz with a
hardware_id per ECU.

Sim time comes from the messages it receives (CornerState and
``/vehicle/battery`` stamps), not from ``/clock`` (one wake-up less per step,
docs/performance.md): a power window closes at each multiple of the period once
both channels have reported up to it (or one of them is ``state_timeout`` late),
diagnostics at each multiple of theirs; the node clock is set from those stamps.

Per-channel damping, as the road-test UI of Fig. 6.19: parameters
``<corner>.damping.mode``, ``<corner>.damping.ceq`` (mA/rpm), ... for its two
corners, validated here with the same rules as on the corner and forwarded to
the corner's standard parameter service (AsyncParameterClient). Commands are
forwarded the same way: setting ``<corner>.command`` to ``enable``, ``idle`` or
``reset`` calls the corner's ``command`` service (the UI's ON / OFF / FaultReset
cells). The ECU's answer to such a set is the corner's own verdict: its parameter
services answer a forwarded change only once the corner has (the response is sent
from the client's callback, :func:`~regen_suspension.nodes._runtime.defer_responses`,
so the executor never waits and a corner on the same executor, ``up
--single-process``, still answers); a corner's rejection comes back with the
corner's reason and the ECU keeps its old value; no answer within
``forward_timeout`` is a rejection too.
"""

from __future__ import annotations

import functools
import math
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.task import Future
from rclpy.time import Time
from sensor_msgs.msg import BatteryState

from regen_suspension import topics
from regen_suspension.bringup import NODE_TABLE
from regen_suspension.nodes._cdr import ECU_STATE_FIELDS, CornerStateCodec, LocalStateReader, encode_axle_power
from regen_suspension.nodes._runtime import (
    ListenedPublisher,
    ParamSpec,
    declare_all,
    defer_responses,
    diagnostic_array,
    diagnostics_qos,
    drop_clock_subscription,
    fault_qos,
    main_for,
    reject,
    reliable_qos,
    service_qos,
)
from regen_suspension.nodes._tables import CORNER_PARAMETERS
from regen_suspension.plant.axle import ChannelEnergy
from regen_suspension.plant.corner_unit import check_damping
from regen_suspension_msgs.msg import AxlePower, CornerId, CornerState, Fault
from regen_suspension_msgs.srv import CornerCommand

__all__ = ["ECU_PARAMETERS", "AxleEcuNode", "main"]

ECU_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("power_rate_hz", 50.0, "AxlePower publication rate (sim time)", "Hz", 1.0, 1000.0, read_only=True),
    ParamSpec("diagnostics_rate_hz", 1.0, "diagnostics rate (sim time)", "Hz", 0.1, 100.0, read_only=True),
    ParamSpec("state_timeout", 0.5, "a channel without CornerState for this long is reported lost", "s", 0.01, 60.0),
    ParamSpec(
        "forward_timeout", 3.0, "wall time a corner may take to answer a forwarded change or command", "s", 0.1, 60.0
    ),
)
_COMMAND_CODES = {
    "enable": CornerCommand.Request.ENABLE,
    "idle": CornerCommand.Request.FORCE_IDLE,
    "reset": CornerCommand.Request.FAULT_RESET,
}
_DAMPING_SPECS = tuple(s for s in CORNER_PARAMETERS if s.name.startswith("damping."))


def _channel_specs(corner: str) -> tuple[ParamSpec, ...]:
    damping = tuple(
        ParamSpec(
            f"{corner}.{s.name}",
            s.default,
            f"channel {corner.upper()}: {s.description} (forwarded to /{corner}/corner_controller)",
            s.unit,
            s.min_value,
            s.max_value,
            s.read_only,
            s.choices,
        )
        for s in _DAMPING_SPECS
    )
    return (
        *damping,
        ParamSpec(
            f"{corner}.command",
            "none",
            f"channel {corner.upper()}: send a CornerCommand to /{corner}/command, as the road-test UI's "
            f"{corner.upper()}.ON / .OFF / .FaultReset cells (Fig. 6.19); holds the last command sent",
            choices=("none", "enable", "idle", "reset"),
        ),
    )


class _Mirror:
    """The fields of a corner's CornerState the ECU uses."""

    __slots__ = ("control_state", "current_q_ref", "fault_flags", "pump_speed")

    def __init__(self, control_state: int, fault_flags: int, pump_speed: float, current_q_ref: float) -> None:
        self.control_state = control_state
        self.fault_flags = fault_flags
        self.pump_speed = pump_speed
        self.current_q_ref = current_q_ref


_CODEC = CornerStateCodec()
# the six CornerState fields the ECU reads (the other 64 are skipped when decoding)
_READ = _CODEC.picker(ECU_STATE_FIELDS)


class _Channel:
    """What the ECU knows about one of its corners (energies booked by :class:`ChannelEnergy`)."""

    def __init__(self, corner: str) -> None:
        self.corner = corner
        self.id = topics.CORNERS.index(corner)
        self.state: _Mirror | None = None
        self.t_state = -math.inf
        self.t_ns = -1
        self.book = ChannelEnergy()

    def update_values(self, sec: int, nsec: int, cs: int, values: tuple[Any, ...]) -> None:
        """A state's stamp, control state and :data:`ECU_STATE_FIELDS` values (decoded or handed over)."""
        step, e_dc, e_damper, flags, pump_speed, i_q_ref = values
        self.book.update(int(step), float(e_dc), float(e_damper))
        self.state = _Mirror(cs, int(flags), float(pump_speed), float(i_q_ref))
        self.t_state = sec + 1e-9 * nsec
        self.t_ns = sec * 1_000_000_000 + nsec


def _gather(results: list[SetParametersResult | Future], fill: Any) -> Any:
    """``fill(results)`` now if none is pending, else a Future of it once every pending one is done."""
    pending = [r for r in results if isinstance(r, Future)]
    if not pending:
        return fill(results)
    out: Future = Future()

    def one_done(_: Future) -> None:
        if not out.done() and all(f.done() for f in pending):
            out.set_result(fill([r.result() if isinstance(r, Future) else r for r in results]))

    for f in pending:
        f.add_done_callback(one_done)
    return out


def _fill(response: Any, field: str, value: Any) -> Any:
    if field == "results":
        response.results = list(value)
    else:
        response.result = value
    return response


class AxleEcuNode(Node):
    """The ECU of one axle; the namespace (front, rear) says which."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(topics.NODE_AXLE_ECU, **kwargs)
        try:
            # any namespace ending in the axle's name: /front, or /car1/front under a vehicle prefix
            prefix, ns = topics.vehicle_prefix(self.get_namespace(), topics.AXLES)
        except ValueError as exc:
            from regen_suspension.errors import UserError

            raise UserError(f"axle_ecu: {exc}, got {self.get_namespace()!r}") from None
        self.axle = ns
        left, right = topics.AXLE_CORNERS[ns]
        self.channels = (_Channel(left), _Channel(right))
        self._specs = {s.name: s for s in (*ECU_PARAMETERS, *_channel_specs(left), *_channel_specs(right))}
        self.params = declare_all(self, self._specs.values())
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        fqn = {n.namespace: topics.in_namespace(prefix, n.fqn) for n in NODE_TABLE}
        # deep reply queues: every client of a service gets every reply on its topic (DDS), 10 overflow
        self.param_clients = {
            c.corner: AsyncParameterClient(self, fqn[c.corner], qos_profile=service_qos()) for c in self.channels
        }
        self.command_clients = {
            c.corner: self.create_client(
                CornerCommand,
                topics.in_namespace(prefix, topics.corner_topic(c.corner, topics.CORNER_COMMAND)),
                qos_profile=service_qos(),
            )
            for c in self.channels
        }
        # the set-parameters services answer a forwarded change with the corner's verdict, once it has come
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        for srv in self.services:
            if srv.srv_type is SetParameters:
                srv.callback = self._srv_set_parameters
                defer_responses(srv)
            elif srv.srv_type is SetParametersAtomically:
                srv.callback = self._srv_set_parameters_atomically
                defer_responses(srv)
        self.dissipative = False
        self.battery: BatteryState | None = None
        self._t_power: float | None = None
        self._fault_flags = [0, 0]
        self.forwarded = 0

        self._state_subs = [
            self.create_subscription(
                CornerState,
                topics.in_namespace(prefix, topics.corner_topic(ch.corner, topics.CORNER_STATE)),
                lambda m, ch=ch: self._on_state(ch, m),
                10,
                raw=True,
            )
            for ch in self.channels
        ]
        self.create_subscription(
            BatteryState, topics.in_namespace(prefix, topics.VEHICLE_BATTERY), self._on_battery, 10
        )
        self.pub_power = self.create_publisher(AxlePower, topics.AXLE_POWER, reliable_qos())
        # written only while someone subscribes (a write to nobody still costs a DDS publish: docs/performance.md,
        # change 14); a late subscriber gets the messages from at most 10 (0.2 s of sim) after its match
        self._power_out = ListenedPublisher(self.pub_power, every=10)
        self.pub_fault = self.create_publisher(Fault, topics.in_namespace(prefix, topics.FAULTS), fault_qos())
        self.pub_diag = self.create_publisher(
            DiagnosticArray, topics.in_namespace(prefix, topics.DIAGNOSTICS), diagnostics_qos()
        )
        # power and diagnostics on the sim time of the received stamps (no timers, no /clock)
        self._now_ns = 0
        self._power_period_ns = max(1, round(1e9 / self.params["power_rate_hz"]))
        self._diag_period_ns = max(1, round(1e9 / self.params["diagnostics_rate_hz"]))
        self._power_due_ns = self._power_period_ns
        self._diag_due_ns = self._diag_period_ns
        self._diag_window = (0.0, 0.0)  # (axle energy_dc [J], time [s]) of the windows since the diagnostics
        self._clock = self.get_clock()
        drop_clock_subscription(self)
        # AxlePower's axle, left and right corner ids
        self._power_ids = (
            AxlePower.FRONT if ns == "front" else AxlePower.REAR,
            int(self.channels[0].id),
            int(self.channels[1].id),
        )

    # -- per-channel damping -----------------------------------------------------------------
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        proposed = dict(self.params)
        for p in params:
            if not p.name:
                return reject("a parameter name must not be empty")
            spec = self._specs.get(p.name)
            if spec is None:
                continue
            reason = spec.check(p.value)
            if reason:
                return reject(reason)
            proposed[p.name] = p.value
        for ch in self.channels:
            damping = any(p.name.startswith(f"{ch.corner}.damping.") for p in params)
            if damping:
                values = {k[len(ch.corner) + 1 :]: v for k, v in proposed.items() if k.startswith(f"{ch.corner}.")}
                reason = check_damping(values)
                if reason:
                    return reject(f"{ch.corner}.{reason}")
                if not self.param_clients[ch.corner].services_are_ready():
                    # never report success for a change that cannot reach the corner
                    return reject(
                        f"{ch.corner}: /{ch.corner}/corner_controller is not running (its parameter services do not "
                        "answer); nothing forwarded"
                    )
            command = next((p.value for p in params if p.name == f"{ch.corner}.command"), "none")
            if command != "none" and not self.command_clients[ch.corner].service_is_ready():
                return reject(f"{ch.corner}.command: /{ch.corner}/command is not available; {command} not sent")
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params: list[Parameter]) -> None:
        for p in params:
            if p.name in self._specs:
                self.params[p.name] = p.value

    # -- forwarding: the corner's verdict is the answer ---------------------------------------
    def _srv_set_parameters(self, request: Any, response: Any) -> Any:
        """``set_parameters``: each parameter on its own; the response once every forward is answered."""
        results = [self._apply([Parameter.from_parameter_msg(p)]) for p in request.parameters]
        return _gather(results, lambda done: _fill(response, "results", done))

    def _srv_set_parameters_atomically(self, request: Any, response: Any) -> Any:
        """``set_parameters_atomically``: all or nothing (the corners asked first, then the ECU commits)."""
        result = self._apply([Parameter.from_parameter_msg(p) for p in request.parameters])
        return _gather([result], lambda done: _fill(response, "result", done[0]))

    def _apply(self, params: list[Parameter]) -> SetParametersResult | Future:
        """Check ``params``, forward what goes to a corner, commit here only if every corner accepted."""
        check = self._on_set_parameters(params)
        if not check.successful:
            return check
        calls: list[tuple[Future, Any]] = []
        damping: dict[str, list[Parameter]] = {}
        for p in params:
            corner, _, local = p.name.partition(".")
            if corner in self.param_clients and local.startswith("damping."):
                damping.setdefault(corner, []).append(Parameter(local, value=p.value))
            elif corner in self.command_clients and local == "command" and p.value != "none":
                calls.append(self._send_command(corner, str(p.value)))
        for corner, plist in damping.items():
            calls.append(self._forward(corner, plist))
        if not calls:
            return self._commit(params)
        out: Future = Future()
        timer: list[Any] = []

        def finish(reasons: list[str]) -> None:
            if out.done():
                return
            if timer:
                timer[0].cancel()
                self.destroy_timer(timer[0])
            out.set_result(reject("; ".join(reasons)) if reasons else self._commit(params))

        def answered(_: Future) -> None:
            if all(f.done() for f, _v in calls):
                finish([r for f, verdict in calls if (r := verdict(f))])

        def expired() -> None:
            late = ", ".join(sorted({p.name for p in params}))
            finish([f"{late}: no answer from the corner within {self.params['forward_timeout']:g} s; not confirmed"])

        timer.append(self.create_timer(float(self.params["forward_timeout"]), expired, clock=self._steady))
        for f, _v in calls:
            f.add_done_callback(answered)
        return out

    def _commit(self, params: list[Parameter]) -> SetParametersResult:
        try:
            return self.set_parameters_atomically(params)
        except ParameterNotDeclaredException as exc:
            return reject(str(exc))

    def _send_command(self, corner: str, name: str) -> tuple[Future, Any]:
        """ENABLE / FORCE_IDLE / FAULT_RESET to a corner; the verdict gives the reason of a rejection or ''."""
        fut = self.command_clients[corner].call_async(CornerCommand.Request(command=_COMMAND_CODES[name]))
        self.forwarded += 1

        def verdict(f: Future) -> str:
            try:
                r = f.result()
            except Exception as exc:  # the service went away mid-call
                return f"{corner}.command: {name} to /{corner}/corner_controller failed: {exc}"
            if r.accepted:
                return ""
            return f"{corner}.command: /{corner}/corner_controller rejected {name}: {r.message}"

        return fut, verdict

    def _forward(self, corner: str, plist: list[Parameter]) -> tuple[Future, Any]:
        """Damping values to a corner (atomically); the verdict gives the corner's reason or ''."""
        fut = self.param_clients[corner].set_parameters_atomically(plist)
        self.forwarded += 1

        def verdict(f: Future) -> str:
            try:
                r = f.result().result
            except Exception as exc:  # the service went away mid-call
                return f"{corner}: forwarding to /{corner}/corner_controller failed: {exc}"
            if r.successful:
                return ""
            names = ", ".join(f"{corner}.{p.name}" for p in plist)
            return f"{names}: /{corner}/corner_controller rejected it: {r.reason}"

        return fut, verdict

    def set_dissipative(self, on: bool) -> None:
        """Switch both corners to (or back from) the dissipative load."""
        if on == self.dissipative:
            return
        self.dissipative = on
        for ch in self.channels:
            client = self.param_clients[ch.corner]
            if client.services_are_ready():
                client.set_parameters([Parameter("dissipative_load", value=on)])
        f = Fault()
        f.header.stamp = self.get_clock().now().to_msg()
        f.source = self.get_fully_qualified_name()
        f.corner = CornerId(id=CornerId.NONE)
        f.code = Fault.BATTERY_FULL
        f.severity = Fault.SEVERITY_WARNING if on else Fault.SEVERITY_INFO
        f.active = on
        f.value = float(self.battery.percentage) if self.battery is not None else 0.0
        f.threshold = 1.0
        f.message = (
            f"{self.axle}: battery full, corners switched to the dissipative load"
            if on
            else f"{self.axle}: battery accepts charge again, corners back on the battery"
        )
        self.pub_fault.publish(f)
        self.get_logger().info(f.message)

    def _on_battery(self, msg: BatteryState) -> None:
        self.battery = msg
        self._advance_time(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        # FULL: the vehicle plant routes the DC power to the dissipative load; switch the relays
        self.set_dissipative(msg.power_supply_status == BatteryState.POWER_SUPPLY_STATUS_FULL)

    def use_local_states(self) -> dict[str, LocalStateReader]:
        """``--single-process``: the corner nodes of this process hand their states by direct calls.

        The state subscriptions go; returns, per corner name, the reader to give that
        corner (:meth:`CornerControllerNode.add_local_state_reader`): the values the CDR
        would carry (:data:`LocalStateReader`), into the same handler, without the 70-field
        CDR in between (docs/performance.md, change 15: about 3 % of the run).
        """
        for sub in self._state_subs:
            self.destroy_subscription(sub)
        self._state_subs = []

        return {ch.corner: functools.partial(self._on_state_values, ch) for ch in self.channels}

    def _on_state(self, ch: _Channel, raw: bytes) -> None:
        self._on_state_values(ch, *_READ(raw))

    def _on_state_values(self, ch: _Channel, sec: int, nsec: int, cs: int, values: tuple[Any, ...]) -> None:
        """A corner's state, decoded (:meth:`_on_state`) or handed over (``--single-process``)."""
        ch.update_values(sec, nsec, cs, values)
        self._advance_time(ch.t_ns)

    def _advance_time(self, t_ns: int) -> None:
        """Sim time reached ``t_ns`` (a received stamp): close the power windows and diagnostics due."""
        if t_ns > self._now_ns:
            self._now_ns = t_ns
            self._clock.set_ros_time_override(Time(nanoseconds=t_ns))
        now = self._now_ns
        while now >= self._power_due_ns:
            due = self._power_due_ns
            # wait for the other channel's state of that instant, unless it is state_timeout late
            if any(ch.t_ns < due for ch in self.channels) and (now - due) * 1e-9 < self.params["state_timeout"]:
                break
            self._power_due_ns += self._power_period_ns
            self._publish_power(due)
        if now >= self._diag_due_ns:
            self._diag_due_ns += self._diag_period_ns * ((now - self._diag_due_ns) // self._diag_period_ns + 1)
            self._publish_diagnostics(now)

    # -- outputs ---------------------------------------------------------------------------
    def _publish_power(self, t_ns: int) -> None:
        t = t_ns * 1e-9
        t_prev, self._t_power = self._t_power, t
        (dl, ddl), (dr, ddr) = (ch.book.take_window() for ch in self.channels)
        if t_prev is None or t <= t_prev:
            return
        dt = t - t_prev
        e_win, t_win = self._diag_window
        self._diag_window = (e_win + dl + dr, t_win + dt)
        out = self._power_out
        if not out.ready():  # the windows and the book are closed; the message only for a reader
            return
        left, right = self.channels
        p_left, p_right = dl / dt, dr / dt
        e_left, e_right = left.book.energy_dc_J, right.book.energy_dc_J
        e_sum = e_left + e_right
        e_damper = left.book.energy_damper_J + right.book.energy_damper_J
        values = (
            p_left,
            p_right,
            p_left + p_right,
            e_left,
            e_right,
            e_sum,
            (ddl + ddr) / dt,
            e_damper,
            e_sum / e_damper if e_damper > 0 else math.nan,
        )
        sl, sr = left.state, right.state
        # raw CDR (nodes/_cdr.py): the message object with its nested ControlState/CornerId costs more
        data = encode_axle_power(
            t_ns // 1_000_000_000,
            t_ns % 1_000_000_000,
            self.axle,
            self._power_ids,
            values,
            (sl.control_state if sl is not None else 0, sr.control_state if sr is not None else 0),
            self.dissipative,
            (int(sl.fault_flags) if sl is not None else 0, int(sr.fault_flags) if sr is not None else 0),
        )
        out.pub.publish(data)

    def _publish_diagnostics(self, t_ns: int) -> None:
        t = t_ns * 1e-9
        lost = [ch.corner for ch in self.channels if t - ch.t_state > self.params["state_timeout"]]
        faults = [ch.corner for ch in self.channels if ch.state is not None and ch.state.fault_flags]
        if lost or faults:
            level = DiagnosticStatus.ERROR
            message = "; ".join(
                [f"no state from {', '.join(lost)}"] * bool(lost) + [f"fault on {', '.join(faults)}"] * bool(faults)
            )
        else:
            level, message = DiagnosticStatus.OK, "both channels running"
        kv: dict[str, str] = {"dissipative_load": str(self.dissipative), "forwarded_changes": str(self.forwarded)}
        # the axle's mean DC power over the power windows closed since the last diagnostics
        # (the mean of their power_sum weighted by their lengths; what up's progress line shows)
        e_win, t_win = self._diag_window
        self._diag_window = (0.0, 0.0)
        kv["power_sum_W"] = f"{e_win / t_win:.4f}" if t_win > 0.0 else "nan"
        for ch in self.channels:
            s = ch.state
            kv[f"{ch.corner}.control_state"] = str(s.control_state) if s is not None else "unknown"
            kv[f"{ch.corner}.energy_dc_J"] = f"{ch.book.energy_dc_J:.3f}"
            kv[f"{ch.corner}.restarts"] = str(ch.book.restarts)
            if s is not None:
                kv[f"{ch.corner}.pump_speed_rpm"] = f"{s.pump_speed * 60.0 / (2.0 * math.pi):.0f}"
                kv[f"{ch.corner}.current_q_ref_A"] = f"{s.current_q_ref:.2f}"
        arr = diagnostic_array(self, f"{topics.AXLE_HARDWARE_ID}{self.axle}", level, message, kv)
        arr.header.stamp = Time(nanoseconds=t_ns).to_msg()
        self.pub_diag.publish(arr)


def main(args: list[str] | None = None) -> int:
    """Console script ``axle_ecu`` (run with ``--ros-args -r __ns:=/front``)."""
    return main_for(AxleEcuNode, "axle_ecu", args)


if __name__ == "__main__":  # pragma: no cover
    from regen_suspension.nodes._runtime import exit_process

    exit_process(main())  # without the interpreter's slow finalisation (up starts the nodes so)
