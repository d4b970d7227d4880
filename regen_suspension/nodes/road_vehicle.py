"""``/road_vehicle``: road, full car and 48 V battery; the lockstep time master (thin adapter).

The vehicle side lives in :class:`regen_suspension.plant.run.VehiclePlant` (the
object the batch run steps too); this node moves its excitations and the
corners' replies over DDS. Each step k (ARCHITECTURE.md, "Time and coupling") it publishes one
``<corner>/excitation`` per corner from the full car's lockstep call (a), collects
the four ``<corner>/damper_force`` replies for step k with
:class:`regen_suspension.plant.lockstep.LockstepCoordinator`, advances the car
with their forces and slopes dF/dv (implicit coupling, call (c)) and publishes
``/clock`` = t_{k+1}. A corner that misses its wall-clock deadline is replaced
by fail-safe loss damping (a corner model with the bridge off; the first 10 steps of a run
allow max(deadline, 5 s), the first round trips of a fresh graph: ``plant.lockstep.STARTUP_STEPS``) and a
``NODE_LOST`` fault is raised on ``/faults``; it rejoins when it answers again.

Pacing: ``pace`` = 0 runs as fast as the corners answer (default), ``pace`` > 0
holds that real-time factor. With ``recorder_window`` > 0 (``up --bag``) it also
waits for the bag logger: a step is not started while the sim time is more than
that window ahead of the last ``/clock`` the logger reports written
(``bag_logger/recorded``), and the run ends only once the logger has its last
``/clock``; a logger that stops answering for ``recorder_timeout`` or leaves the
graph is no longer waited for (a warning). With ``clock_record`` (``up --bag``) the logger gets the
``/clock`` values as ClockRecords on ``~/_clock_record``, :data:`CLOCK_RECORD_VALUES` a message and
at once before any wait and at the end, instead of a ``/clock`` delivery every step; the first step
also waits for its subscription. With ``lockstep_record`` too (``up --bag``) the records also carry
the bytes of every excitation it sent and every reply it received since the record before (with
``--single-process``, as the in-process corners encode them for it) and its ``/vehicle/state``; the
logger then needs no subscription of its own to these nine topics. A record sent before the vehicle
waits for the logger asks to be acknowledged at once (``acknowledge``).
``/vehicle/state`` (100 Hz), ``/vehicle/battery``
(10 Hz) and ``/diagnostics`` (1 Hz) are decimated by step count (this node owns
time). At the end of ``duration`` (sim s) it stops stepping and writes the run
summary (:func:`regen_suspension.plant.run.summarize`) to ``summary_path``
and, with ``exit_on_complete`` (default), ends its process, so that a launch file
(OnProcessExit, Shutdown) or ``up`` ends the graph; on shutdown before that it
writes the partial summary.
"""

from __future__ import annotations

import functools
import json
import math
import signal
import time
from array import array
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import BatteryState

from regen_suspension import topics
from regen_suspension.nodes._cdr import as_delivered, decode_damper_force, encode_excitation, encode_vehicle_state
from regen_suspension.nodes._runtime import (
    ListenedPublisher,
    ParamSpec,
    declare_all,
    diagnostic_array,
    diagnostics_qos,
    fault_qos,
    main_for,
    reject,
    reliable_qos,
    stop_requested,
)
from regen_suspension.physics.battery import BatteryParams
from regen_suspension.plant.corner import CALIBRATIONS
from regen_suspension.plant.lockstep import STARTUP_STEPS, CornerReply, LockstepCoordinator
from regen_suspension.plant.run import ROAD_CLASSES, VehiclePlant, run_config_from_values
from regen_suspension_msgs.msg import ClockRecord, CornerExcitation, CornerId, DamperForce, Fault, VehicleState

__all__ = ["LOCAL_SLICE_S", "LOCAL_SLICE_STEPS", "ROAD_VEHICLE_PARAMETERS", "RoadVehicleNode", "main"]

_B = BatteryParams()
ROAD_VEHICLE_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("vehicle_config", "vehicle", "vehicle YAML (name in config/ or path)", read_only=True),
    ParamSpec("road.class", "C", "ISO 8608 road class", read_only=True, choices=ROAD_CLASSES),
    ParamSpec("road.seed", 1, "road generator seed", "", 0, 2**31 - 1, read_only=True),
    ParamSpec("speed_kmh", 50.0, "forward speed", "km/h", 1.0, 250.0, read_only=True),
    ParamSpec("dt", 0.002, "vehicle step", "s", 1e-4, 0.02, read_only=True),
    ParamSpec("duration", 60.0, "simulated time of the run", "s", 0.01, 36000.0, read_only=True),
    ParamSpec("pace", 0.0, "real-time factor to hold; 0 = as fast as possible", "-", 0.0, 1000.0),
    ParamSpec("deadline", 0.5, "wall-clock time a corner may take to answer one step", "s", 0.001, 60.0),
    ParamSpec("startup_timeout", 30.0, "wall time to wait for the four corners before starting", "s", 0.0, 600.0),
    ParamSpec(
        "startup_subscribers",
        1,
        "subscribers each excitation topic needs before the first step (2 with a bag logger recording it)",
        "",
        1,
        100,
        read_only=True,
    ),
    ParamSpec(
        "startup_battery_subscribers",
        0,
        "subscribers /vehicle/battery needs before the first step (the two axle ECUs in a bring-up)",
        "",
        0,
        100,
        read_only=True,
    ),
    ParamSpec(
        "failsafe.calibration",
        "prototype",
        "corner model of the fail-safe loss damping",
        read_only=True,
        choices=CALIBRATIONS,
    ),
    ParamSpec(
        "dissipative_on_full",
        True,
        "a full battery sends the corners' DC power to the dissipative load (§2.1.2; the ECUs switch the relays)",
        read_only=True,
    ),
    ParamSpec("state_rate_hz", 100.0, "/vehicle/state rate (sim time)", "Hz", 1.0, 1000.0, read_only=True),
    ParamSpec("battery_rate_hz", 10.0, "/vehicle/battery rate (sim time)", "Hz", 0.1, 1000.0, read_only=True),
    ParamSpec("diagnostics_rate_hz", 1.0, "/diagnostics rate (sim time)", "Hz", 0.1, 100.0, read_only=True),
    ParamSpec("summary_path", "", "write the run summary (JSON) here at the end; empty = do not", read_only=True),
    ParamSpec(
        "recorder_window",
        0.0,
        "sim time the vehicle may run ahead of the bag logger's recorded /clock (0: do not wait for it)",
        "s",
        0.0,
        3600.0,
        read_only=True,
    ),
    ParamSpec(
        "recorder_timeout",
        10.0,
        "wall time without progress of the bag logger after which it is no longer waited for",
        "s",
        0.1,
        3600.0,
        read_only=True,
    ),
    ParamSpec(
        "clock_record",
        False,
        "hand /clock to the bag logger a few values at a time on ~/_clock_record (up --bag sets it)",
        read_only=True,
    ),
    ParamSpec(
        "lockstep_record",
        False,
        "also hand the excitations sent and the replies received to the bag logger in those records "
        "(needs clock_record and corners in their own processes; up --bag sets it)",
        read_only=True,
    ),
    ParamSpec("exit_on_complete", True, "end the process after a finished run (summary written first)", read_only=True),
    ParamSpec("battery.capacity_ah", _B.capacity_Ah, "48 V battery capacity", "A·h", 0.01, 1e5, read_only=True),
    ParamSpec("battery.initial_soc", _B.initial_soc, "state of charge at start", "-", 0.0, 1.0, read_only=True),
    ParamSpec(
        "battery.full_soc", _B.full_soc, "SOC at which the battery counts as full", "-", 0.0, 1.0, read_only=True
    ),
    ParamSpec("battery.resume_soc", _B.resume_soc, "SOC below which it accepts charge again", "-", 0.0, 1.0, True),
    ParamSpec("battery.nominal_voltage", _B.nominal_voltage_V, "OCV at 50 % SOC", "V", 1.0, 1000.0, read_only=True),
    ParamSpec("battery.internal_resistance", _B.internal_resistance_ohm, "series resistance", "Ω", 0.0, 10.0, True),
    ParamSpec("battery.auxiliary_load", _B.auxiliary_load_W, "constant 48 V consumers", "W", 0.0, 1e6, read_only=True),
)
_SPECS = {s.name: s for s in ROAD_VEHICLE_PARAMETERS}
# --single-process: steps one executor task runs at most, and its wall time [s] (then the
# executor's other events: the ECUs' battery messages, services, parameters, the tick timer)
LOCAL_SLICE_STEPS = 16
LOCAL_SLICE_S = 0.002


#: /clock values a ClockRecord carries at most (20 ms of sim at 2 ms steps; ``recorder_window`` is 0.1 s):
#: one DDS delivery to the bag logger every 10 steps instead of every step. A record also goes out
#: whenever the vehicle waits (pace, back-pressure) and at the end of the run.
CLOCK_RECORD_VALUES = 10
#: topic number t of corner 0's excitation and of its reply in a ClockRecord (topics.LOCKSTEP_RECORD_KINDS)
_EXCITATION_T0 = topics.LOCKSTEP_RECORD_KINDS.index(topics.EXCITATION) * len(topics.CORNERS)
_REPLY_T0 = topics.LOCKSTEP_RECORD_KINDS.index(topics.DAMPER_FORCE) * len(topics.CORNERS)
#: topic number t of /vehicle/state in a ClockRecord (topics.record_topics)
_STATE_T = topics.record_topics().index(topics.VEHICLE_STATE)


def _stamp(msg_stamp: Any, t_s: float) -> None:
    ns = round(t_s * 1e9)
    msg_stamp.sec, msg_stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000


class RoadVehicleNode(Node):
    """The time master: road profile, full car, battery, lockstep with the four corners."""

    def __init__(self, **kwargs: Any) -> None:
        # the time master: its own clock is not driven by the /clock it publishes (stamps are k·dt), whatever
        # the parameter files say (up's /** sets use_sim_time); an override, not a set_parameters() call, so
        # that no parameter change is published (a bag recording /parameter_events would show one)
        overrides = [*kwargs.pop("parameter_overrides", []), Parameter("use_sim_time", value=False)]
        super().__init__(topics.NODE_ROAD_VEHICLE, parameter_overrides=overrides, **kwargs)
        p = declare_all(self, ROAD_VEHICLE_PARAMETERS)
        self.params = p
        self.add_on_set_parameters_callback(self._on_set_parameters)
        from regen_suspension.errors import UserError

        try:
            self.cfg = run_config_from_values(p, {})
            self.plant = VehiclePlant(self.cfg)
        except ValueError as exc:
            raise UserError(f"road_vehicle: {exc}") from None
        self.dt = self.cfg.dt_s
        self.n_steps = self.cfg.n_steps
        self.vehicle = self.plant.vehicle
        self.battery = self.plant.battery
        self.coord = LockstepCoordinator(4, p["deadline"])
        self.started = False
        self.finished = False
        self.summary_written = False
        self.node_lost_events = 0
        self.wall_start = 0.0
        self.wall_created = time.monotonic()
        self.rtf = 0.0
        self._rtf_mark = (0.0, 0)
        self._publish_due = False
        # real-time health of the lockstep (summary, diagnostics): steps closed by the deadline,
        # the slowest step (wall time from its excitations to the advanced car)
        self.deadline_misses = 0
        self.worst_step_wall_s = 0.0
        self.worst_step = -1
        self._local: list[Any] | None = None  # --single-process: corner nodes stepped by direct calls
        self._local_exc: tuple[Any, ...] | None = None
        self._in_local_step = False  # _local_step() is running (the next step joins its slice)
        self._local_next = False
        self._failsafe_now = np.zeros(4, dtype=bool)
        self._every_state = max(1, round(1.0 / (p["state_rate_hz"] * self.dt)))
        self._every_batt = max(1, round(1.0 / (p["battery_rate_hz"] * self.dt)))
        self._every_diag = max(1, round(1.0 / (p["diagnostics_rate_hz"] * self.dt)))
        # body accelerations -> heave/pitch/roll accelerations (least squares over the 4 corners)
        self._body_pinv = np.linalg.pinv(self.vehicle.body_map[:, :3])

        # the vehicle's names under its namespace (topics.py: /car1/clock, /car1/fl/excitation, ...)
        ns = self.get_namespace()
        self.pub_clock = self.create_publisher(ClockMsg, topics.in_namespace(ns, topics.CLOCK), reliable_qos())
        # no node of the vehicle subscribes to /clock (they take sim time from the lockstep messages)
        self._clock_out = ListenedPublisher(self.pub_clock)
        self.pub_exc = [
            self.create_publisher(
                CornerExcitation, topics.in_namespace(ns, topics.corner_topic(c, topics.EXCITATION)), reliable_qos()
            )
            for c in topics.CORNERS
        ]
        self._reply_subs: list[Any] = []
        for i, c in enumerate(topics.CORNERS):
            # raw: the per-step replies are decoded with struct (nodes/_cdr.py), no message objects
            sub = self.create_subscription(
                DamperForce,
                topics.in_namespace(ns, topics.corner_topic(c, topics.DAMPER_FORCE)),
                lambda m, i=i: self._on_reply(i, m),
                reliable_qos(),
                raw=True,
            )
            self._reply_subs.append(sub)
        self.pub_state = self.create_publisher(
            VehicleState, topics.in_namespace(ns, topics.VEHICLE_STATE), reliable_qos()
        )
        # built and written only while someone subscribes (looked up every 10 messages, 0.1 s of sim time)
        self._state_out = ListenedPublisher(self.pub_state, every=10, startup=100)  # 100 Hz: 1 s of sim
        # back-pressure of the bag logger (module docstring): its latest recorded /clock
        self._recorded_s = 0.0
        self._recorder_seen = False
        self._recorder_off = p["recorder_window"] <= 0.0
        self._recorder_progress_at = time.monotonic()
        self._hold_since: float | None = None
        self._drain = False
        self.recorder_holds = 0
        self.recorder_wait_s = 0.0
        self._recorded_sub = None
        if not self._recorder_off:
            self._recorded_sub = self.create_subscription(
                ClockMsg,
                topics.RECORDED_BY_LOGGER,
                self._on_recorded,
                QoSProfile(
                    depth=1,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL,
                ),
            )
        # /clock for the bag logger of up --bag, a few values a record (topics.CLOCK_RECORD): the logger
        # then does not subscribe to /clock, which nothing else of the vehicle reads (docs/performance.md)
        self.pub_clock_record = None
        self._record_clock_ns: list[int] = []
        self._record_wall_ns: list[int] = []
        self._record_index = 0
        # lockstep_record: the excitations and replies since the last record (topic t, time, CDR bytes)
        # and, per topic t, how many earlier records carried (ClockRecord.msg)
        if p["lockstep_record"] and not p["clock_record"]:
            raise UserError("road_vehicle: parameter lockstep_record: needs clock_record true")
        self._lockstep_record = bool(p["lockstep_record"])
        self._record_topics = array("B")
        self._record_times = array("q")
        self._record_sizes = array("I")
        self._record_datas: list[bytes] = []
        self._record_counts = [0] * len(topics.record_topics())
        self._record_sent = array("Q", self._record_counts)
        if p["clock_record"]:
            self.pub_clock_record = self.create_publisher(
                ClockRecord,
                f"~/{topics.CLOCK_RECORD}",
                QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE),
            )
        self.pub_batt = self.create_publisher(
            BatteryState, topics.in_namespace(ns, topics.VEHICLE_BATTERY), reliable_qos()
        )
        self.pub_fault = self.create_publisher(Fault, topics.in_namespace(ns, topics.FAULTS), fault_qos())
        self.pub_diag = self.create_publisher(
            DiagnosticArray, topics.in_namespace(ns, topics.DIAGNOSTICS), diagnostics_qos()
        )
        self._clock_msg = ClockMsg()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        pace = p["pace"]
        period = min(0.005, self.dt / pace) if pace > 0 else 0.005
        self.create_timer(period, self._on_tick, clock=self._steady)
        self.get_logger().info(
            f"road class {self.cfg.road_class}, {self.cfg.speed_kmh:g} km/h, {self.cfg.duration_s:g} s "
            f"({self.n_steps} steps of {self.dt * 1e3:g} ms), seed {self.cfg.seed}, "
            f"pace {'max' if pace <= 0 else f'{pace:g}x'}"
        )

    # -- parameters ----------------------------------------------------------------------
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for prm in params:
            if not prm.name:
                return reject("a parameter name must not be empty")
            spec = _SPECS.get(prm.name)
            if spec is not None:
                reason = spec.check(prm.value)
                if reason:
                    return reject(reason)
            if prm.name == "deadline":
                self.coord.deadline_s = float(prm.value)
            elif prm.name == "pace":
                self.params["pace"] = float(prm.value)
                self.wall_start = time.monotonic() - self.plant.k * self.dt / max(float(prm.value), 1e-12)
        return SetParametersResult(successful=True)

    def _corners_present(self) -> list[bool]:
        if self._local is not None:
            # in-process corners; only other subscribers (the bag logger) must have matched, on
            # the excitations and on the replies (published only while someone listens)
            need = self.params["startup_subscribers"] - 1
            return [
                p.get_subscription_count() >= need and c.pub_force.get_subscription_count() >= need
                for p, c in zip(self.pub_exc, self._local, strict=True)
            ]
        out = []
        for i, c in enumerate(topics.CORNERS):
            subs = self.pub_exc[i].get_subscription_count()
            pubs = self.count_publishers(
                topics.in_namespace(self.get_namespace(), topics.corner_topic(c, topics.DAMPER_FORCE))
            )
            out.append(subs >= self.params["startup_subscribers"] and pubs > 0)
        return out

    # -- the loop --------------------------------------------------------------------------
    def _on_tick(self) -> None:
        now = time.monotonic()
        if self.finished:
            if self._drain and not self._recorder_behind(now, 0.0):
                self._drain = False
                self._end_run()
            return
        if not self.started:
            present = self._corners_present()
            waited = now - self.wall_created
            # The ECUs must hear the battery from step 0 on (a full battery switches
            # their corners to the dissipative load at the first battery message).
            ecus_ready = self.pub_batt.get_subscription_count() >= self.params["startup_battery_subscribers"]
            if self.pub_clock_record is not None:  # ... and the bag logger its /clock from step 0
                ecus_ready = ecus_ready and self.pub_clock_record.get_subscription_count() > 0
            if all(present) and ecus_ready:
                if not hasattr(self, "_all_present_at"):
                    self._all_present_at = now
                if now - self._all_present_at < 0.3:  # let the reverse direction match too
                    return
            elif waited < self.params["startup_timeout"]:
                return
            self.coord = LockstepCoordinator(4, self.params["deadline"], initially_online=present)
            missing = [c for c, ok in zip(topics.CORNERS, present, strict=True) if not ok]
            if missing:
                self.get_logger().warning(f"starting without corners {missing}: fail-safe damping for them")
                for i, ok in enumerate(present):
                    if not ok:
                        self._link_fault(i, True, now - self.wall_created)
            self.started = True
            self.wall_start = now
            self._rtf_mark = (now, 0)
            self._publish_clock()
            self._publish_step(now)
            return
        if self.coord.open and self.coord.complete():
            # no corner online (none came up within startup_timeout, or every one lost): no reply will
            # close the step, the tick closes up to LOCAL_SLICE_STEPS of them (fail-safe damping for all)
            for _ in range(LOCAL_SLICE_STEPS):
                self._advance(now)
                if self.finished or not (self.coord.open and self.coord.complete()):
                    break
                now = time.monotonic()
        elif self.coord.open and self.coord.expired(now):
            self.deadline_misses += 1
            self._advance(now)
        elif self._publish_due and now >= self._due_at() and not self._recorder_behind(now):
            self._publish_step(now)

    # -- back-pressure of the bag logger ---------------------------------------------------
    def _on_recorded(self, msg: Any) -> None:
        t = msg.clock.sec + 1e-9 * msg.clock.nanosec
        now = time.monotonic()
        if t > self._recorded_s or not self._recorder_seen:
            self._recorder_progress_at = now
        self._recorded_s = max(self._recorded_s, t)
        self._recorder_seen = True
        if self._publish_due and self.started and not self.finished and now >= self._due_at():
            if not self._recorder_behind(now):
                self._publish_step(now)

    def _recorder_behind(self, now: float, window: float | None = None) -> bool:
        """True while the vehicle must wait for the bag logger (more than ``window`` sim s ahead of it)."""
        if self._recorder_off:
            return False
        w = self.params["recorder_window"] if window is None else window
        if self.plant.time_s - self._recorded_s <= w + 1e-9:
            if self._hold_since is not None:
                self.recorder_wait_s += now - self._hold_since
                self._hold_since = None
            return False
        if self._hold_since is None:
            self._hold_since = now
            self.recorder_holds += 1
        sub = self._recorded_sub
        gone = self._recorder_seen and sub is not None and sub.get_publisher_count() == 0
        if gone or now - self._recorder_progress_at > self.params["recorder_timeout"]:
            why = "left the graph" if gone else f"recorded nothing for {self.params['recorder_timeout']:g} s"
            self.get_logger().warning(f"the bag logger {why}: no longer waiting for it")
            self._recorder_off = True
            self.recorder_wait_s += now - self._hold_since
            self._hold_since = None
            return False
        return True

    def _due_at(self) -> float:
        pace = self.params["pace"]
        return self.wall_start + self.plant.k * self.dt / pace if pace > 0 else 0.0

    def _publish_clock(self, flush: bool = False, acknowledge: bool = False) -> None:
        """/clock = the plant's time, to its readers and (``clock_record``) into the bag logger's record;
        ``flush``: send the record now (the vehicle is about to wait, or the run ends); ``acknowledge``:
        it waits for the logger (back-pressure, the end), which then acknowledges at once."""
        out = self._clock_out
        if out.ready():  # the message is filled only while someone listens
            _stamp(self._clock_msg.clock, self.plant.time_s)
            out.pub.publish(self._clock_msg)
        if self.pub_clock_record is not None:
            self._record_clock_ns.append(round(self.plant.time_s * 1e9))  # as _stamp
            self._record_wall_ns.append(time.time_ns())
            if flush or len(self._record_clock_ns) >= CLOCK_RECORD_VALUES:
                self._flush_clock_record(acknowledge)

    def _flush_clock_record(self, acknowledge: bool = False) -> None:
        """Send the /clock values (and lockstep messages) not sent yet as one ClockRecord; ``acknowledge``:
        the vehicle waits for the logger's acknowledgement of them."""
        if self.pub_clock_record is None or not (self._record_clock_ns or self._record_datas):
            return
        msg = ClockRecord(
            index=self._record_index,
            clock_ns=self._record_clock_ns,
            publish_time_ns=self._record_wall_ns,
            acknowledge=acknowledge,
        )
        if self._lockstep_record:
            # array fields: rosidl's setters take them without a per-element check
            msg.message_index = self._record_sent
            msg.message_topic = self._record_topics
            msg.message_time_ns = self._record_times
            msg.message_size = self._record_sizes
            msg.message_data = array("B", b"".join(self._record_datas))
        self.pub_clock_record.publish(msg)
        self._record_index += len(self._record_clock_ns)
        self._record_clock_ns, self._record_wall_ns = [], []
        if self._lockstep_record:
            self._record_sent = array("Q", self._record_counts)
            self._record_topics, self._record_times, self._record_sizes = array("B"), array("q"), array("I")
            self._record_datas = []

    def _record_lockstep(self, topic: int, data: bytes) -> None:
        """A lockstep message (topic t of ClockRecord.msg) for the next record, stamped now."""
        self._record_topics.append(topic)
        self._record_times.append(time.time_ns())
        self._record_sizes.append(len(data))
        self._record_datas.append(data)
        self._record_counts[topic] += 1

    def _record_delivered(self, topic: int, data: bytes) -> None:
        """:meth:`_record_lockstep` of a message this process did not take from DDS (``--single-process``)."""
        self._record_lockstep(topic, as_delivered(data))

    def _publish_step(self, now: float) -> None:
        self._publish_due = False
        e = self.plant.excitation()
        k = e.step
        self.coord.begin(k, now)  # the first STARTUP_STEPS wait at least STARTUP_DEADLINE_S
        ns = round(e.t_s * 1e9)
        sec, nsec = ns // 1_000_000_000, ns % 1_000_000_000
        dt, speed = e.dt_s, e.speed_mps
        s, v, ha, ba, rd = e.stroke_m, e.stroke_velocity_mps, e.hub_accel_mps2, e.body_accel_mps2, e.road_m
        if self._local is not None:
            # the values themselves (a new tuple: _local_step() may still be handing the previous one to
            # a late corner); the excitation bytes only for another subscriber (a probe, a bag)
            self._local_exc = (sec, nsec, k, dt, s, v, ha, ba)
            record = self._lockstep_record
            for i, name in enumerate(topics.CORNERS):
                out = self.pub_exc[i]
                listened = out.ready()
                if listened or record:
                    data = encode_excitation(sec, nsec, name, i, k, (dt, s[i], v[i], ha[i], ba[i], rd[i], speed))
                    if listened:
                        out.pub.publish(data)
                    if record:
                        self._record_delivered(_EXCITATION_T0 + i, data)
            if self._in_local_step:
                self._local_next = True  # the running _local_step() goes on with it
            elif not stop_requested():
                # one executor event per slice of steps, queued behind the messages, services and
                # parameter changes already waiting: the graph interleaves with the lockstep
                self.executor.create_task(self._local_step)
            return
        record = self._lockstep_record
        for i, name in enumerate(topics.CORNERS):
            data = encode_excitation(sec, nsec, name, i, k, (dt, s[i], v[i], ha[i], ba[i], rd[i], speed))
            self.pub_exc[i].publish(data)
            if record:
                self._record_lockstep(_EXCITATION_T0 + i, data)

    def use_local_corners(self, corners: list[Any]) -> None:
        """``--single-process``: step these corner nodes (index = corner id) by direct calls.

        Each needs ``lockstep_values(sec, nsec, step, dt, stroke, velocity, hub_a, body_a) ->
        CornerReply | None`` (what ``lockstep(excitation_bytes)`` computes, without the CDR in
        between) and ``use_local_lockstep()``. The excitations and replies are handed over in
        corner order (as the coordinator indexes them in every mode) and still published on
        their topics, as the same CDR bytes, for any other subscriber (skipped while there is
        none); one executor task runs a slice of steps (:meth:`_local_step`).
        """
        if len(corners) != len(topics.CORNERS):
            raise ValueError(f"corners: expected {len(topics.CORNERS)}, got {len(corners)}")
        for sub in self._reply_subs:
            self.destroy_subscription(sub)
        self._reply_subs = []
        for i, c in enumerate(corners):
            # lockstep_record: each reply's CDR into the next record as the corner returns it (the
            # vehicle's receive time, as _on_reply records a reply from another process), as a
            # subscriber would have received it
            c.use_local_lockstep(
                functools.partial(self._record_delivered, _REPLY_T0 + i) if self._lockstep_record else None
            )
        self._local = list(corners)
        self.pub_exc = [ListenedPublisher(p) for p in self.pub_exc]

    def _local_step(self) -> None:
        """Run the in-process lockstep for a slice of steps (one executor task).

        Each step hands the open step's excitation to the in-process corners and offers their
        replies in corner order; the last reply closes the step, whose next one this loop runs
        too, up to :data:`LOCAL_SLICE_STEPS` steps or :data:`LOCAL_SLICE_S` of wall time, then
        it queues itself again behind whatever else waits on the executor. A step that stays open
        (a stalled corner: the tick timer closes it at the deadline), a pace or the bag logger's
        back-pressure end the slice.
        """
        if self._in_local_step:  # pragma: no cover - the executor runs one callback at a time
            return
        local = self._local
        if local is None:
            return
        self._in_local_step = True
        try:
            t_end = time.monotonic() + LOCAL_SLICE_S
            for _ in range(LOCAL_SLICE_STEPS):
                exc = self._local_exc
                self._local_exc = None
                if exc is None:
                    return
                self._local_next = False
                sec, nsec, k, dt, s, v, ha, ba = exc
                for i, corner in enumerate(local):
                    reply = corner.lockstep_values(sec, nsec, k, dt, s[i], v[i], ha[i], ba[i])
                    if reply is not None:
                        self._offer(i, reply)  # the last one closes the step and opens the next
                if not self._local_next or time.monotonic() >= t_end:
                    break
        finally:
            self._in_local_step = False
        if self._local_next:
            self._local_next = False
            if not stop_requested():  # SIGINT: let the executor run dry, spin_nodes then stops
                self.executor.create_task(self._local_step)

    def _on_reply(self, corner: int, raw: bytes) -> None:
        if self._lockstep_record:
            self._record_lockstep(_REPLY_T0 + corner, raw)
        _s, _ns, _fid, _cid, step, force, slope, p_d, p_dc, cs, failsafe = decode_damper_force(raw)
        self._offer(corner, CornerReply(step, force, slope, p_d, p_dc, cs, failsafe))

    def _offer(self, corner: int, reply: CornerReply) -> None:
        if not self.started or self.finished:
            return
        coord = self.coord
        coord.offer(corner, reply)
        if coord.complete():
            self._advance(time.monotonic())

    def _advance(self, now: float) -> None:
        exc = self.plant.exc
        out = self.plant.close_step(self.coord, now)
        self.plant.advance(out)
        step_wall = time.monotonic() - self.coord.started_s
        if step_wall > self.worst_step_wall_s and out.step >= STARTUP_STEPS:  # after the start-up steps
            self.worst_step_wall_s, self.worst_step = step_wall, out.step
        done = self.plant.done
        paced = self.params["pace"] > 0 and now < self._due_at()
        held = not done and self._recorder_behind(now)
        if not done and not paced and not held:
            # the next excitations first, then /clock = t_{k+1}: the corners start their step at
            # once and the bookkeeping below runs while they compute
            self._publish_step(now)
            self._publish_clock()
        for ev in out.events:
            self._link_fault(ev.corner, ev.lost, ev.waited_s)
        self._failsafe_now = out.substituted
        k = self.plant.k
        if k % self._every_state == 0:
            listened = self._state_out.ready()
            if listened or self._lockstep_record:  # built while someone listens, or for the bag's records
                self._publish_vehicle_state(exc, out, listened)
        if k % self._every_batt == 0:
            self._publish_battery()
        if k % self._every_diag == 0:
            self._update_rtf(now)
            self._publish_diagnostics()
        if done:
            self._publish_clock(flush=True, acknowledge=True)
            self._finish_run()
        elif paced or held:
            self._publish_clock(flush=True, acknowledge=held)
            self._publish_due = True

    def _update_rtf(self, now: float) -> None:
        t0, k0 = self._rtf_mark
        if now > t0:
            self.rtf = (self.plant.k - k0) * self.dt / (now - t0)
        self._rtf_mark = (now, self.plant.k)

    def _finish_run(self) -> None:
        self.finished = True
        if self._recorder_behind(time.monotonic(), 0.0):
            self._drain = True  # the bag logger has not written the last /clock yet: _on_tick ends the run
            return
        self._end_run()

    def _end_run(self) -> None:
        wall = time.monotonic() - self.wall_start
        k = self.plant.k
        self.get_logger().info(
            f"run complete: {k} steps, {k * self.dt:g} s sim in {wall:.2f} s wall "
            f"(real-time factor {k * self.dt / max(wall, 1e-9):.2f})"
        )
        self.write_summary()
        if self.params["exit_on_complete"]:
            # like a launch file's node ending: the process leaves once the summary is on disk, through
            # the Ctrl-C path (finish, destroy the node, then shut down), which closes the DDS participant
            # and its shared memory cleanly; shutting the context down first here left the segment behind
            self.get_logger().info("exiting (exit_on_complete)")
            signal.raise_signal(signal.SIGINT)

    # -- outputs ---------------------------------------------------------------------------
    def _link_fault(self, corner: int, lost: bool, waited_s: float) -> None:
        name = topics.CORNERS[corner]
        if lost:
            self.node_lost_events += 1
            self.get_logger().warning(f"corner {name} missed its deadline: fail-safe loss damping")
        else:
            self.get_logger().info(f"corner {name} answers again: rejoined")
        f = Fault()
        _stamp(f.header.stamp, self.plant.time_s)
        f.source = self.get_fully_qualified_name()
        f.corner = CornerId(id=corner)
        f.code = Fault.NODE_LOST
        f.severity = Fault.SEVERITY_ERROR if lost else Fault.SEVERITY_INFO
        f.active = lost
        f.value = waited_s
        f.threshold = self.coord.step_deadline_s
        f.message = (
            f"{name}: no damper_force within {self.coord.step_deadline_s:g} s, fail-safe loss damping"
            if lost
            else f"{name}: answering again, rejoined the lockstep"
        )
        self.pub_fault.publish(f)

    def _publish_vehicle_state(self, exc: Any, out: Any, listened: bool = True) -> None:
        """``/vehicle/state`` of the step just taken: published if ``listened``, into the next record
        with ``lockstep_record`` (the logger then needs no subscription of its own)."""
        v = self.vehicle
        x = self.plant.state.x
        nd = v.n_dof
        k = self.plant.k
        ns = round(k * self.dt * 1e9)
        acc = self._body_pinv @ exc.body_accel_mps2
        scalars = (
            self.dt,
            self.cfg.speed_mps,
            self.cfg.speed_mps * k * self.dt,
            float(x[0]),
            float(x[1]),
            float(x[2]),
            float(x[nd]),
            float(x[nd + 1]),
            float(x[nd + 2]),
            float(acc[0]),
        )
        # the 11 float64[4] fields in message order (body_position ... tyre_force)
        arrays = np.concatenate(
            (
                exc.z_body_m,
                exc.body_accel_mps2,
                exc.z_hub_m,
                exc.v_hub_mps,
                exc.hub_accel_mps2,
                exc.road_m,
                exc.stroke_m,
                exc.stroke_velocity_mps,
                self.plant.applied_force_N,  # step-mean applied, not the replies' linearisation at v_k
                v.k_s * exc.stroke_m,
                exc.tyre_force_N - v.k_u * v.delta0,
            )
        ).tolist()
        flags = [bool(t > 0.0) for t in exc.tyre_force_N] + [bool(s) for s in out.substituted]
        # raw CDR (nodes/_cdr.py): the 30-field message object cost more than publishing it
        data = encode_vehicle_state(ns // 1_000_000_000, ns % 1_000_000_000, k, scalars, arrays, flags, self.rtf)
        if listened:
            self.pub_state.publish(data)
        if self._lockstep_record:
            self._record_delivered(_STATE_T, data)

    def _publish_battery(self) -> None:
        b = self.battery
        m = BatteryState()
        _stamp(m.header.stamp, self.plant.time_s)
        m.header.frame_id = "battery_48v"
        m.voltage = float(b.voltage_V)
        m.current = float(b.current_A)
        m.charge = float(b.soc * b.params.capacity_Ah)
        m.capacity = float(b.params.capacity_Ah)
        m.design_capacity = float(b.params.capacity_Ah)
        m.percentage = float(b.soc)
        m.temperature = math.nan
        if b.full:
            # FULL: the plant routes the DC power to the dissipative load (the ECUs switch the relays)
            m.power_supply_status = (
                BatteryState.POWER_SUPPLY_STATUS_FULL
                if self.cfg.dissipative_on_full
                else BatteryState.POWER_SUPPLY_STATUS_NOT_CHARGING
            )
        elif b.current_A > 0.0:
            m.power_supply_status = BatteryState.POWER_SUPPLY_STATUS_CHARGING
        else:
            m.power_supply_status = BatteryState.POWER_SUPPLY_STATUS_DISCHARGING
        m.power_supply_health = BatteryState.POWER_SUPPLY_HEALTH_GOOD
        m.power_supply_technology = BatteryState.POWER_SUPPLY_TECHNOLOGY_LION
        m.present = True
        m.location = "luggage compartment"
        m.serial_number = "48V-array"
        self.pub_batt.publish(m)

    def _publish_diagnostics(self) -> None:
        lost = [c for i, c in enumerate(topics.CORNERS) if not self.coord.online(i)]
        level = DiagnosticStatus.WARN if lost else DiagnosticStatus.OK
        message = f"fail-safe damping on {', '.join(lost)}" if lost else "lockstep with four corners"
        kv = {
            "step": str(self.plant.k),
            "sim_time_s": f"{self.plant.time_s:.3f}",
            "real_time_factor": f"{self.rtf:.3f}",
            "lost_corners": ",".join(lost),
            "battery_soc": f"{self.battery.soc:.5f}",
            "stale_replies": str(self.coord.stale_replies),
            "deadline_misses": str(self.deadline_misses),
            "worst_step_wall_ms": f"{1e3 * self.worst_step_wall_s:.2f}",
        }
        arr = diagnostic_array(self, topics.VEHICLE_HARDWARE_ID, level, message, kv)
        _stamp(arr.header.stamp, self.plant.time_s)
        self.pub_diag.publish(arr)

    def summary(self) -> dict[str, Any]:
        """The run summary so far (energies, powers, η_g, comfort, road holding)."""
        d = self.plant.summary().to_dict()
        wall = time.monotonic() - self.wall_start if self.started else 0.0
        d["extra"].update(
            {
                "complete": self.plant.done,
                "wall_time_s": wall,
                "real_time_factor": (self.plant.time_s / wall) if wall > 0 else float("nan"),
                "node_lost_events": self.node_lost_events,
                "deadline_misses": self.deadline_misses,
                "worst_step_wall_s": self.worst_step_wall_s,
                "worst_step": self.worst_step,
                "recorder_holds": self.recorder_holds,
                "recorder_wait_s": self.recorder_wait_s,
                "config": {
                    "road_class": self.cfg.road_class,
                    "speed_kmh": self.cfg.speed_kmh,
                    "duration_s": self.cfg.duration_s,
                    "seed": self.cfg.seed,
                    "dt_s": self.dt,
                    "pace": self.params["pace"],
                },
            }
        )
        return d

    def write_summary(self) -> None:
        """Write the summary JSON to ``summary_path`` (atomically) if one is set."""
        path = self.params["summary_path"]
        if not path or self.summary_written:
            return
        self.summary_written = True
        tmp = Path(path).with_suffix(".tmp")
        tmp.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(self.summary(), indent=1))
        tmp.replace(path)

    def finish(self) -> None:
        """At shutdown: the partial summary if the run did not complete (and the last /clock values to the bag)."""
        self.write_summary()
        try:
            self._flush_clock_record(acknowledge=True)
        except Exception as exc:  # a context already shut down: the values are lost with it
            from regen_suspension.nodes._runtime import is_shutdown_error

            if not is_shutdown_error(exc):
                raise


def main(args: list[str] | None = None) -> int:
    """Console script ``road_vehicle``."""
    return main_for(RoadVehicleNode, "road_vehicle", args)


if __name__ == "__main__":  # pragma: no cover
    from regen_suspension.nodes._runtime import exit_process

    exit_process(main())  # without the interpreter's slow finalisation (up starts the nodes so)
