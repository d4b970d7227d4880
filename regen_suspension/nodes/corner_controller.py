"""``/<corner>/corner_controller``: one motor-pump damper corner on the ROS graph (thin adapter).

Moves messages in and out of :class:`regen_suspension.plant.corner_unit.CornerUnit`
(the corner model with its velocity observer, fault schedule and load relay:
the same object the batch run steps). For each
``excitation`` (step k from ``/road_vehicle``) it steps the unit and replies
on ``damper_force`` with the force and its slope dF/dv (lockstep, one reply per
excitation). It publishes ``state`` (CornerState, 100 Hz sim time by default),
``/faults`` on change and ``/diagnostics`` (1 Hz), and serves ``command``
(CornerCommand: ENABLE, FORCE_IDLE, FAULT_RESET, Table 5.1) and
``inject_fault`` (InjectFault; NODE_STALL stops the replies for a while).

Damping is set live through the standard parameter services (``damping.mode``,
``damping.ceq`` mA/rpm, ``damping.coefficient`` N·s/m,
``damping.shunt_resistance`` Ω, ``damping.skyhook_gain``,
``damping.groundhook_gain`` N·s/m); a change is validated by the damping law
(reason on rejection) and acts from the next step.

Sim time comes from the excitations, not from ``/clock``: ``state`` and
``/diagnostics`` are decimated from the excitation callback (published when the
step's end time t_k + dt reaches the next multiple of their period, the instants a
sim-time timer would fire at) and the node clock (``use_sim_time``) is set from the
excitation stamps. A ``/clock`` subscription would wake the process once more per
step (docs/performance.md).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time

from regen_suspension import topics
from regen_suspension.faults import FAULT_NAMES, INJECT_NODE_STALL
from regen_suspension.nodes._cdr import (
    ECU_STATE_FIELDS,
    CornerStateCodec,
    LocalStateReader,
    decode_excitation,
    encode_damper_force,
)
from regen_suspension.nodes._runtime import (
    ListenedPublisher,
    declare_all,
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
from regen_suspension.plant.corner_unit import (
    DAMPING_PARAMETERS,
    INJECTABLE_FAULTS,
    CornerUnit,
    check_damping,
    parse_fault_schedule,
)
from regen_suspension.plant.lockstep import CornerReply
from regen_suspension.studies.uncertainty import LOSS_SPLIT_KEYS, loss_split_step, speed_loss_W_per_radps
from regen_suspension_msgs.msg import ControlState, CornerExcitation, CornerId, CornerState, DamperForce, Fault
from regen_suspension_msgs.srv import CornerCommand, InjectFault

__all__ = ["CORNER_PARAMETERS", "CornerControllerNode", "main"]


_SPECS = {s.name: s for s in CORNER_PARAMETERS}
_DAMPING_NAMES = ("damping.mode", *DAMPING_PARAMETERS)
_INJECTABLE = tuple(getattr(Fault, name) for name in INJECTABLE_FAULTS)
_COMMANDS = {CornerCommand.Request.ENABLE: "enable", CornerCommand.Request.FORCE_IDLE: "idle"}
_COMMANDS[CornerCommand.Request.FAULT_RESET] = "reset"


def _fault_text(code: int) -> str:
    """``OVERCURRENT`` -> ``overcurrent`` (the fault table of :mod:`regen_suspension.faults`)."""
    return FAULT_NAMES.get(code, f"fault {code}").lower().replace("_", " ")


class CornerControllerNode(Node):
    """The corner node; the last part of the namespace (fl, fr, rl, rr; e.g. /car1/fl) says which corner it is."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(topics.NODE_CORNER_CONTROLLER, **kwargs)
        try:
            # any namespace ending in the corner's name: /fl, or /car1/fl for a vehicle under a prefix
            self.vehicle_prefix, ns = topics.vehicle_prefix(self.get_namespace(), topics.CORNERS)
        except ValueError as exc:
            from regen_suspension.errors import UserError

            raise UserError(f"corner_controller: {exc}, got {self.get_namespace()!r}") from None
        self.corner_name = ns
        self.corner_id = topics.CORNERS.index(ns)
        self.params = declare_all(self, CORNER_PARAMETERS)
        from regen_suspension.errors import UserError

        try:
            schedule = parse_fault_schedule(self.params["fault_schedule"], topics.CORNERS)
        except ValueError as exc:
            raise UserError(f"fault_schedule: {exc}") from None
        self.unit = CornerUnit.from_settings(
            self.params["calibration"],
            self.params["fidelity"],
            {n: self.params[n] for n in _DAMPING_NAMES},
            bool(self.params["enable_on_start"]),
            schedule,
            ns,
        )
        self.corner = self.unit.corner
        # the loss-split band's energies, booked every step on floats (studies.uncertainty.LossSplitMeter)
        self._ls_k_omega = speed_loss_W_per_radps(self.params["calibration"])
        self._ls_switching_J = 0.0
        self._ls_speed_J = 0.0
        self._ls_time_s = 0.0
        self.unit.dissipative = bool(self.params["dissipative_load"])
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        self.sim_time_s = 0.0
        self.stall_until_s = -1.0
        self._fault_flags = 0
        self._cid = CornerId(id=self.corner_id)

        self.pub_force = self.create_publisher(DamperForce, topics.DAMPER_FORCE, reliable_qos())
        self.pub_state = self.create_publisher(CornerState, topics.CORNER_STATE, reliable_qos())
        # state is built only for a reader (a lookup every publication: a plain publisher's semantics);
        # with in-process ECUs (add_local_state_reader) the lookups thin out to ListenedPublisher's
        self._state_out = ListenedPublisher(self.pub_state, every=1, startup=0)
        # in-process readers (--single-process): (sec, nanosec, control_state, ECU_STATE_FIELDS values)
        self._state_sinks: list[LocalStateReader] = []
        prefix = self.vehicle_prefix
        self.pub_fault = self.create_publisher(Fault, topics.in_namespace(prefix, topics.FAULTS), fault_qos())
        self.pub_diag = self.create_publisher(
            DiagnosticArray, topics.in_namespace(prefix, topics.DIAGNOSTICS), diagnostics_qos()
        )
        # raw: the per-step lockstep messages are coded with struct (nodes/_cdr.py), no message objects
        self._exc_sub: Any = self.create_subscription(
            CornerExcitation, topics.EXCITATION, self._on_excitation, reliable_qos(), raw=True
        )
        self._force_out: Any = self.pub_force
        self._reply_record: Callable[[bytes], None] | None = None  # use_local_lockstep
        self.create_service(CornerCommand, topics.CORNER_COMMAND, self._on_command, qos_profile=service_qos())
        self.create_service(InjectFault, topics.CORNER_INJECT_FAULT, self._on_inject, qos_profile=service_qos())
        # state and diagnostics by decimation on the excitations' sim time (no timers, no /clock)
        self._state_period_ns = max(1, round(1e9 / self.params["state_rate_hz"]))
        self._diag_period_ns = max(1, round(1e9 / self.params["diagnostics_rate_hz"]))
        self._state_due_ns = self._state_period_ns
        self._diag_due_ns = self._diag_period_ns
        self._clock = self.get_clock()
        drop_clock_subscription(self)
        self._state_codec = CornerStateCodec()
        self._state_values = operator.attrgetter(*self._state_codec.names)
        self._state_index = {n: i for i, n in enumerate(self._state_codec.names)}
        self._ecu_values = operator.attrgetter(*ECU_STATE_FIELDS)
        self.get_logger().info(
            f"corner {ns}: {self.params['calibration']}/{self.params['fidelity']}, "
            f"damping {self.params['damping.mode']}, state {int(self.corner.state)}"
        )

    # -- parameters ------------------------------------------------------------------------
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        proposed = dict(self.params)
        for p in params:
            if not p.name:
                return reject("a parameter name must not be empty")
            spec = _SPECS.get(p.name)
            if spec is None:
                continue
            reason = spec.check(p.value)
            if reason:
                return reject(reason)
            proposed[p.name] = p.value
        if any(p.name in _DAMPING_NAMES for p in params):
            reason = check_damping(proposed)
            if reason:
                return reject(reason)
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params: list[Parameter]) -> None:
        changed: dict[str, Any] = {}
        for p in params:
            if p.name in _SPECS:
                self.params[p.name] = p.value
                if p.name in _DAMPING_NAMES:
                    changed[p.name] = p.value
                if p.name == "dissipative_load":
                    self.unit.dissipative = bool(p.value)
        if changed:
            self.unit.request_damping(changed)  # acts from the next step

    # -- lockstep --------------------------------------------------------------------------
    def use_local_lockstep(self, reply_record: Callable[[bytes], None] | None = None) -> None:
        """``--single-process``: the road_vehicle of this process calls :meth:`lockstep_values` directly.

        The excitation subscription goes (the same values arrive by the call) and
        ``damper_force`` is still published, for whoever else subscribes
        (skipped while nobody does, :class:`~regen_suspension.nodes._runtime.ListenedPublisher`).
        ``reply_record``: called with each reply's CDR, the bytes ``damper_force`` carries (the road
        vehicle's records for the bag logger, ``lockstep_record``).
        """
        if self._exc_sub is not None:
            self.destroy_subscription(self._exc_sub)
            self._exc_sub = None
        self._force_out = ListenedPublisher(self.pub_force)
        self._reply_record = reply_record

    def add_local_state_reader(self, reader: LocalStateReader) -> None:
        """``--single-process``: hand each ``state`` to ``reader`` by a direct call.

        ``reader(sec, nanosec, control_state, values)`` gets the stamp, the control state and the
        values of :data:`~regen_suspension.nodes._cdr.ECU_STATE_FIELDS` as the CDR carries them (the
        same numbers: a float64 and an integer go through CDR unchanged). ``state`` itself is built
        and published only while someone else subscribes
        (:class:`~regen_suspension.nodes._runtime.ListenedPublisher`).
        """
        self._state_sinks.append(reader)
        self._state_out = ListenedPublisher(self.pub_state)

    def _on_excitation(self, raw: bytes) -> None:
        self.lockstep(raw)

    def lockstep(self, raw: bytes) -> bytes | None:
        """Step the unit for one CornerExcitation (CDR bytes); publish and return the DamperForce bytes.

        None while a NODE_STALL holds the replies back.
        """
        sec, nsec, _fid, _cid, step, dt, stroke, velocity, hub_a, body_a, _road, _speed = decode_excitation(raw)
        self.sim_time_s = sec + 1e-9 * nsec
        if self.stall_until_s >= 0.0 and self._stalled(sec, nsec, dt):
            return None
        r = self._step_unit(step, dt, stroke, velocity, hub_a, body_a)
        reply = self._reply_cdr(sec, nsec, r)
        self._force_out.publish(reply)  # first: over DDS the vehicle goes on while this corner reports
        self._after_step(sec, nsec, dt)
        return reply

    def lockstep_values(
        self,
        sec: int,
        nsec: int,
        step: int,
        dt: float,
        stroke: float,
        velocity: float,
        hub_a: float,
        body_a: float,
    ) -> CornerReply | None:
        """:meth:`lockstep` on the excitation's values (``--single-process``: no CDR in between).

        The same step as from the excitation bytes (the CDR round trip of a float64 is exact);
        returns the reply as the coordinator takes it, and publishes ``damper_force`` only while
        someone subscribes (:class:`~regen_suspension.nodes._runtime.ListenedPublisher`, set by
        :meth:`use_local_lockstep`). None while a NODE_STALL holds the replies back.
        """
        self.sim_time_s = sec + 1e-9 * nsec
        if self.stall_until_s >= 0.0 and self._stalled(sec, nsec, dt):
            return None
        r = self._step_unit(step, dt, stroke, velocity, hub_a, body_a)
        out, record = self._force_out, self._reply_record
        listened = out.ready()
        if listened or record is not None:
            data = self._reply_cdr(sec, nsec, r)
            if listened:
                out.pub.publish(data)
            if record is not None:
                record(data)
        self._after_step(sec, nsec, dt)
        return r

    def _reply_cdr(self, sec: int, nsec: int, r: CornerReply) -> bytes:
        """``damper_force`` of the step ``r`` answers, as raw CDR."""
        return encode_damper_force(
            sec,
            nsec,
            self.corner_name,
            self.corner_id,
            r.step,
            r.force,
            r.slope,
            r.power_damper,
            r.power_dc,
            r.control_state,
            r.failsafe,
        )

    def _stalled(self, sec: int, nsec: int, dt: float) -> bool:
        """A NODE_STALL holds the reply of the step at ``sec``/``nsec`` back (it still reports)."""
        if self.sim_time_s < self.stall_until_s:
            self._decimate(sec * 1_000_000_000 + nsec + round(dt * 1e9))  # a stalled corner still reports
            return True
        self.stall_until_s = -1.0
        self._sync_clock(sec * 1_000_000_000 + nsec)
        self._set_fault(Fault.EXCITATION_TIMEOUT, False, 0.0, 0.0, "stall over: answering again")
        return False

    def _step_unit(
        self, step: int, dt: float, stroke: float, velocity: float, hub_a: float, body_a: float
    ) -> CornerReply:
        r = self.unit.step(step, dt, stroke, velocity, hub_a, body_a)
        # the loss-split band's energies, as LossSplitMeter.record books them (run_batch_with_band)
        sw, sp = loss_split_step(self.unit.out, self._ls_k_omega, dt)
        self._ls_switching_J += sw
        self._ls_speed_J += sp
        self._ls_time_s += dt
        return r

    def _after_step(self, sec: int, nsec: int, dt: float) -> None:
        """After the reply: fault changes, then ``state`` / ``/diagnostics`` when due."""
        o = self.unit.out
        flags = o.fault_flags if o is not None else 0
        if flags != self._fault_flags:
            self._sync_clock(sec * 1_000_000_000 + nsec)
            self._publish_fault_changes(flags)
        end_ns = sec * 1_000_000_000 + nsec + round(dt * 1e9)
        if end_ns >= self._state_due_ns or end_ns >= self._diag_due_ns:
            self._decimate(end_ns)

    def _sync_clock(self, t_ns: int) -> None:
        """The node clock (sim time) at ``t_ns``; set where something is stamped, not every step."""
        self._clock.set_ros_time_override(Time(nanoseconds=t_ns))

    def _decimate(self, end_ns: int) -> None:
        """Publish ``state`` / ``/diagnostics`` whose sim-time instant the step ending at ``end_ns`` reached."""
        if end_ns >= self._state_due_ns:
            self._state_due_ns += self._state_period_ns * ((end_ns - self._state_due_ns) // self._state_period_ns + 1)
            self._sync_clock(end_ns)
            self._publish_state(end_ns)
        if end_ns >= self._diag_due_ns:
            self._diag_due_ns += self._diag_period_ns * ((end_ns - self._diag_due_ns) // self._diag_period_ns + 1)
            self._sync_clock(end_ns)
            self._publish_diagnostics()

    # -- faults ----------------------------------------------------------------------------
    def _publish_fault_changes(self, flags: int) -> None:
        changed = flags ^ self._fault_flags
        self._fault_flags = flags
        for code in range(32):
            if changed & (1 << code):
                active = bool(flags & (1 << code))
                name = _fault_text(code)
                self._set_fault(code, active, *self.unit.fault_detail(code), name)

    def _set_fault(self, code: int, active: bool, value: float, threshold: float, text: str) -> None:
        f = Fault()
        f.header.stamp = self.get_clock().now().to_msg()
        f.source = self.get_fully_qualified_name()
        f.corner = self._cid
        f.code = code
        f.severity = Fault.SEVERITY_ERROR if active else Fault.SEVERITY_INFO
        f.active = active
        f.value = value if math.isfinite(value) else 0.0
        f.threshold = threshold if math.isfinite(threshold) else 0.0
        f.message = f"{self.corner_name}: {text} {'raised' if active else 'cleared'}"
        self.pub_fault.publish(f)

    # -- services --------------------------------------------------------------------------
    def _on_command(self, req: CornerCommand.Request, resp: CornerCommand.Response) -> CornerCommand.Response:
        name = _COMMANDS.get(req.command)
        if name is None:
            resp.accepted = False
            resp.state = ControlState(value=int(self.corner.state))
            resp.message = f"unknown command {req.command} (ENABLE=1, FORCE_IDLE=2, FAULT_RESET=3)"
            return resp
        accepted, state, message = self.corner.command(name)
        resp.accepted = bool(accepted)
        resp.state = ControlState(value=int(state))
        resp.message = str(message)
        self.get_logger().info(f"command {name}: {'accepted' if accepted else 'rejected'}: {message}")
        return resp

    def _on_inject(self, req: InjectFault.Request, resp: InjectFault.Response) -> InjectFault.Response:
        duration = float(req.duration)
        if not (math.isfinite(duration) and duration >= 0.0):
            resp.accepted, resp.message = False, f"duration: must be finite and >= 0 s, got {req.duration}"
            return resp
        if req.code == InjectFault.Request.NODE_STALL:  # == faults.INJECT_NODE_STALL (test_faults)
            self.stall_until_s = self.sim_time_s + max(duration, 1e-9)
            self._set_fault(Fault.EXCITATION_TIMEOUT, True, duration, 0.0, "node stall injected: not answering")
            resp.accepted, resp.message = True, f"stalling for {duration:g} s of sim time"
            return resp
        if req.code not in _INJECTABLE:
            known = (
                ", ".join(f"{n}={getattr(Fault, n)}" for n in INJECTABLE_FAULTS) + f", NODE_STALL={INJECT_NODE_STALL}"
            )
            resp.accepted, resp.message = False, f"code {req.code} cannot be injected (known: {known})"
            return resp
        try:
            self.corner.inject_fault(int(req.code), duration, float(req.value) if req.value != 0.0 else None)
        except ValueError as exc:
            resp.accepted, resp.message = False, str(exc)
            return resp
        resp.accepted = True
        resp.message = f"{_fault_text(req.code)} injected for {duration:g} s"
        return resp

    # -- periodic publications ---------------------------------------------------------------
    def _publish_state(self, ns: int) -> None:
        """``state`` stamped ``ns`` [ns] (the sim time the node clock was just set to)."""
        out = self.unit.reported()
        if out is None:
            return
        if not self._clock.ros_time_is_active:  # use_sim_time off: stamped with the node's own clock
            ns = self._clock.now().nanoseconds
        sinks = self._state_sinks
        if sinks:
            # the in-process ECUs: the fields they read, straight from the output (the CDR path below
            # writes step and fault_flags as integers; the reader converts them the same way)
            sec, nsec, cs = ns // 1_000_000_000, ns % 1_000_000_000, int(out.control_state)
            picked = self._ecu_values(out)
            for sink in sinks:
                sink(sec, nsec, cs, picked)
        # the message only for a reader in another process or through DDS (counted once a state:
        # ListenedPublisher.ready, then the plain publish below)
        if not self._state_out.ready():
            return
        values = list(self._state_values(out))
        ix = self._state_index
        values[ix["fault_flags"]] = int(out.fault_flags)
        # the damper force of the state is the step-mean force F̄ the corner computed, not the
        # reply's linearisation F_k = F̄ - s·(v̄ - v_k) at the excitation's velocity (hundreds of N
        # apart while the stroke accelerates, and far more where the slope is steep)
        values[ix["force"]] = out.force_mean
        values[ix["step"]] = int(out.step)
        # raw CDR (nodes/_cdr.py): filling and serializing the 70-field message object costs ~60 µs
        data = self._state_codec.encode(
            ns // 1_000_000_000,
            ns % 1_000_000_000,
            self.corner_name,
            self.corner_id,
            int(out.control_state),
            self.unit.mode,
            values,
        )
        self._state_out.pub.publish(data)

    def _publish_diagnostics(self) -> None:
        state = int(self.corner.state)
        lost = self.stall_until_s >= 0.0
        if state == ControlState.FAULT or lost:
            level, message = DiagnosticStatus.ERROR, "fault present" if not lost else "stalled"
        elif state == ControlState.READY:
            level, message = DiagnosticStatus.WARN, "control ready (bridge off, passive damping)"
        else:
            level, message = DiagnosticStatus.OK, "control executing"
        out = self.unit.reported()
        kv = {
            "control_state": str(state),
            "damping_mode": self.unit.mode,
            "last_step": str(self.unit.last_step),
            "replies": str(self.unit.replies),
            "fault_flags": str(self._fault_flags),
            "dissipative_load": str(self.unit.dissipative),
        }
        if out is not None:
            kv["temperature_winding_degC"] = f"{out.temperature_winding:.1f}"
            kv["energy_dc_J"] = f"{out.energy_dc:.3f}"
        # the loss-split band's two energies (studies.uncertainty), so a run without a bag has its band
        kv[LOSS_SPLIT_KEYS[0]] = f"{self._ls_switching_J:.17g}"
        kv[LOSS_SPLIT_KEYS[1]] = f"{self._ls_speed_J:.17g}"
        kv[LOSS_SPLIT_KEYS[2]] = f"{self._ls_time_s:.17g}"
        arr = diagnostic_array(self, f"{topics.CORNER_HARDWARE_ID}{self.corner_name}", level, message, kv)
        arr.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(arr)


def main(args: list[str] | None = None) -> int:
    """Console script ``corner_controller`` (run with ``--ros-args -r __ns:=/fl``)."""
    return main_for(CornerControllerNode, "corner_controller", args)


if __name__ == "__main__":  # pragma: no cover
    from regen_suspension.nodes._runtime import exit_process

    exit_process(main())  # without the interpreter's slow finalisation (up starts the nodes so)
