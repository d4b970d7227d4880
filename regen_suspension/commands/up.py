"""``regen-suspension up``: bring up the whole vehicle on ROS 2 (the ``ros2 launch`` of this repo).

Four ``corner_controller`` processes, two ``axle_ecu``, the ``road_vehicle`` and
(with ``--bag``) the ``bag_logger``, from the node table of
:mod:`regen_suspension.bringup` and one parameter file; or all of them in one
process (``--single-process``); or the same run through the plant without ROS
(``--batch``, :func:`regen_suspension.plant.run.run_batch`). Shows a live progress
line, stops after ``--duration`` sim seconds or on Ctrl-C with every process shut
down, and prints the summary table. :func:`run_up` with :class:`UpOptions` is the
library entry point.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from regen_suspension import topics
from regen_suspension.commands.args import (
    add_dashboard_argument,
    fault_schedule_arg,
    law_arg,
    non_negative_float,
    positive_float,
)
from regen_suspension.faults import FAULT_NAMES

if TYPE_CHECKING:
    from regen_suspension.bringup import RecordingGates

__all__ = ["UpOptions", "add_up_arguments", "format_summary", "register", "run", "run_up"]

ROAD_CLASSES = ("A", "B", "C", "D", "E", "F", "G", "H")
#: wall time ``up`` waits after a run for the corners' last /diagnostics (the loss-split band's
#: energies) [s]: transient-local, so a monitor the nodes discover late still gets them, within
#: their next periodic DDS announcement (~3 s) plus a margin
LAST_DIAGNOSTICS_WAIT_S = 4.0


@dataclass
class UpOptions:
    """What ``up`` runs (``None`` = the parameter file's value). The CLI options, by name."""

    config: str | None = None
    road: str | None = None
    speed: float | None = None
    duration: float | None = None
    seed: int | None = None
    pace: float | None = None
    deadline: float | None = None
    law: str | None = None
    calibration: str | None = None
    inject: list[str] | None = None
    bag: str | None = None
    dashboard: int | None = None
    single_process: bool = False
    batch: bool = False
    json: str | None = None
    domain_id: int | None = None
    namespace: str | None = None
    log_dir: str | None = None
    quiet: bool = False

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> UpOptions:
        """The options of a parsed ``up``/``demo`` command line."""
        return cls(**{f.name: getattr(args, f.name) for f in fields(cls) if hasattr(args, f.name)})


def add_up_arguments(p: argparse.ArgumentParser) -> None:
    """Options shared by ``up`` and ``demo``; road, speed, duration, seed, pace and deadline
    override the ``/road_vehicle`` values of the parameter file."""
    p.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="ros__parameters YAML of the nodes (default: config/nodes.yaml); a section or parameter name "
        "no vehicle node declares is refused",
    )
    p.add_argument("--road", default=None, type=str.upper, choices=ROAD_CLASSES, help="ISO 8608 road class (config: C)")
    p.add_argument("--speed", type=positive_float, default=None, metavar="KMH", help="speed [km/h] (config: 50)")
    p.add_argument("--duration", type=positive_float, default=None, metavar="S", help="sim time [s] (config: 60)")
    p.add_argument("--seed", type=int, default=None, help="road seed (config: 1)")
    p.add_argument(
        "--pace",
        type=non_negative_float,
        default=None,
        metavar="RTF",
        help="real-time factor to hold; 0 = as fast as possible (config: 0)",
    )
    p.add_argument(
        "--deadline",
        type=positive_float,
        default=None,
        metavar="S",
        help="wall time a corner may take per step before fail-safe substitution (config: 0.5)",
    )
    p.add_argument(
        "--law",
        type=law_arg,
        default=None,
        metavar="MODE[:VALUE]",
        help="damping law of every corner, e.g. constant_ceq:5 [mA/rpm], linear:2500 [N*s/m], shunt:0.14 [ohm], "
        "skyhook:2000 / groundhook:2000 [N*s/m], open_circuit, short_circuit (config: constant_ceq:6)",
    )
    p.add_argument(
        "--calibration",
        choices=("prototype", "design"),
        default=None,
        help="corner model calibration (config: prototype)",
    )
    p.add_argument(
        "--inject",
        type=fault_schedule_arg,
        action="append",
        default=None,
        metavar="CORNER:FAULT@T_S[+D_S]",
        help="inject a fault at sim time T_S for D_S seconds (default 0.5), e.g. rr:overcurrent@2+0.5; "
        "faults: overcurrent, overtemperature, dc_overvoltage, sensor_fault; repeatable",
    )
    p.add_argument(
        "--bag",
        nargs="?",
        const="auto",
        default=None,
        metavar="DIR",
        help="also record every topic with the bag_logger (to DIR, a new or empty directory; default bags/vehicle-<time>)",
    )
    add_dashboard_argument(p)
    p.add_argument("--single-process", action="store_true", help="all nodes in one process on one executor")
    p.add_argument(
        "--batch",
        action="store_true",
        help="the same run through the plant in this process, without ROS (same summary and --json; "
        "--domain-id, --log-dir, --deadline and --namespace have no effect, --bag, --single-process and --pace "
        "are refused)",
    )
    p.add_argument("--json", default=None, metavar="FILE", help="write the summary as JSON")
    p.add_argument(
        "--domain-id",
        type=int,
        default=None,
        metavar="ID",
        help="ROS_DOMAIN_ID to use (default: claim a free one, printed at start)",
    )
    p.add_argument(
        "--namespace",
        default=None,
        metavar="NAME",
        help="bring the whole car up under this namespace (/NAME/fl/..., /NAME/road_vehicle, /NAME/clock), "
        "so that several cars share one ROS graph (e.g. with --domain-id); --dashboard is refused",
    )
    p.add_argument("--log-dir", default=None, metavar="DIR", help="keep the node logs here (default: a temp dir)")
    p.add_argument("--quiet", action="store_true", help="no progress line")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "up",
        help="bring up the whole vehicle (4 corners, 2 ECUs, road_vehicle) as ROS 2 processes",
        description="Bring up the vehicle on ROS 2: four corner_controller, two axle_ecu and the "
        "road_vehicle (and the bag_logger with --bag) as separate processes in lockstep on sim time. "
        "Stops after --duration sim seconds or on Ctrl-C and prints energy and mean power per corner "
        "and axle, eta_g, comfort, road holding and faults. While it runs, 'regen-suspension param' and "
        "'regen-suspension command' reach the nodes with the printed ROS_DOMAIN_ID.",
        epilog="Exit status: 0 the run completed with every node alive; 1 it did not (stopped by Ctrl-C or "
        "SIGTERM, or a node died: the summary, covering the sim time reached, is still printed and written); "
        "2 bad input (an option, the --config file) or a vehicle that never wrote a summary (its log is named).",
    )
    add_up_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    summary = run_up(UpOptions.from_args(args))
    extra = summary.get("extra", {})
    # a node that died unexpectedly (the bag logger included) makes the run fail, even if it completed
    return 0 if extra.get("complete") and not extra.get("dead_nodes") else 1


# --------------------------------------------------------------------------------------------
# CLI option -> /road_vehicle parameter
_RV_OPTIONS = {
    "road": "road.class",
    "speed": "speed_kmh",
    "duration": "duration",
    "seed": "road.seed",
    "pace": "pace",
    "deadline": "deadline",
}


def _corner_values(args: UpOptions) -> dict[str, Any]:
    """``/**/corner_controller`` overrides of ``--law``, ``--calibration`` and ``--inject``."""
    from regen_suspension.plant.corner_unit import parse_law

    values: dict[str, Any] = {}
    if args.law:
        values.update(parse_law(args.law))
    if args.calibration:
        values["calibration"] = args.calibration
    if args.inject:
        values["fault_schedule"] = ",".join(args.inject)
    return values


def _road_vehicle_values(args: UpOptions, params: dict[str, Any]) -> dict[str, Any]:
    """Effective /road_vehicle values: node defaults, then the parameter file, then the options."""
    from regen_suspension.nodes.road_vehicle import ROAD_VEHICLE_PARAMETERS

    values: dict[str, Any] = {s.name: s.default for s in ROAD_VEHICLE_PARAMETERS}
    values.update((params.get("/road_vehicle") or {}).get("ros__parameters") or {})
    for opt, name in _RV_OPTIONS.items():
        v = getattr(args, opt, None)
        if v is not None:
            values[name] = v
    return values


def _overrides(
    args: UpOptions,
    summary_path: Path,
    bag_dir: str | None,
    prefix: str = "",
    monitor: bool = True,
    gates: RecordingGates | None = None,
) -> dict[str, Any]:
    """The parameter file ``up`` writes after the user's: start-up gates, options, output paths
    (node sections under the vehicle namespace ``prefix``; ``monitor``: up's own monitor subscribes to the
    battery, a launch file has none; ``gates``: what the vehicle waits for from the bag logger, from the
    user's parameter file by :func:`regen_suspension.bringup.recording_gates`; with ``bag_dir`` and no
    ``gates``, those of a logger that records every topic)."""
    if bag_dir and gates is None:
        from regen_suspension.bringup import recording_gates

        gates = recording_gates({}, prefix, in_process_corners=bool(args.single_process))
    rv: dict[str, Any] = {"summary_path": str(summary_path)}
    for opt, name in _RV_OPTIONS.items():
        v = getattr(args, opt, None)
        if v is not None:
            rv[name] = float(v) if name in ("speed_kmh", "duration", "pace", "deadline") else v
    # the first step also waits for both axle ECUs, up's own monitor and the bag logger to subscribe to
    # the battery (a count the first of them could fill for another: every one of them must hear it from
    # step 0); the monitor, created before the nodes, is discovered by them only at its next periodic DDS
    # announcement (up to ~3 s later): a fast run was over before it heard a corner
    rv["startup_battery_subscribers"] = (
        len(topics.AXLES) + (1 if monitor else 0) + (gates.battery_subscribers if gates else 0)
    )
    root = f"/{prefix}" if prefix else ""
    over: dict[str, Any] = {
        # the lockstep runs on sim time whatever a partial parameter file says (without it an in-process
        # vehicle waits for ever); the bag logger and the dashboard keep wall-clock timers of their own
        "/**": {"ros__parameters": {"use_sim_time": True}},
        f"{root}/{topics.NODE_ROAD_VEHICLE}": {"ros__parameters": rv},
    }
    corner = _corner_values(args)
    if corner:
        over[f"/**/{topics.NODE_CORNER_CONTROLLER}"] = {"ros__parameters": corner}
    if args.dashboard is not None:
        over["/dashboard"] = {"ros__parameters": {"port": args.dashboard}}
    if bag_dir and gates:
        # /clock handed to the logger a few values at a time (bringup.RecordingGates.clock_record)
        over[f"{root}/{topics.NODE_BAG_LOGGER}"] = {
            "ros__parameters": {
                "output": bag_dir,
                "clock_record": gates.clock_record,
                # ... and the excitations and replies with it (separate processes)
                "lockstep_record": gates.lockstep_record,
                # matched with the corners' and axles' publishers before the first step (RecordingGates)
                "startup_topics": list(gates.startup_topics) or [""],
            }
        }
        rv["clock_record"] = gates.clock_record
        rv["lockstep_record"] = gates.lockstep_record
        # the first step waits until the logger subscribes too (on the lockstep topics it records), so
        # the bag starts at step 0
        rv["startup_subscribers"] = gates.startup_subscribers
        # back-pressure: the vehicle never runs more than this far ahead of the /clock the logger wrote
        rv["recorder_window"] = gates.recorder_window_s
    return over


def _bag_drops(bag_dir: str) -> dict[str, int] | None:
    """Per-topic messages the logger found lost (0 when none); None if the bag is unreadable or unfinished."""
    from regen_suspension.bags.drops import dropped_messages
    from regen_suspension.bags.reader import Bag
    from regen_suspension.errors import UserError

    try:
        with Bag(bag_dir) as bag:
            return dropped_messages(bag)
    except (UserError, OSError):
        return None


def _awaits_last_diagnostics(bag: bool, interrupted: bool, error: str | None) -> bool:
    """Whether ``up`` waits (up to :data:`LAST_DIAGNOSTICS_WAIT_S`) for the corners' /diagnostics of the
    run's last whole second: only after a run that ended by itself without a bag (with a bag the band
    comes from the bag). A run stopped by a signal or an error never sends them (the band then covers
    the seconds reported): waiting would only hold a Ctrl-C for 4 s."""
    return not bag and not interrupted and error is None


def _band_from_monitor(monitor: _Monitor | None, summary: Mapping[str, Any]) -> dict[str, Any] | None:
    """The loss-split band of a run without a bag, from the energies the corners report in /diagnostics."""
    from regen_suspension.studies.uncertainty import band_document, speed_loss_W_per_radps
    from regen_suspension.topics import CORNERS

    p_dc = [float(v) for v in summary.get("mean_power_dc_W", [])]
    p_d = [float(v) for v in summary.get("mean_power_damper_W", [])]
    ls = monitor.loss_split if monitor is not None else {}
    if len(p_dc) != len(CORNERS) or any(ls.get(c, (0.0, 0.0, 0.0))[2] <= 0.0 for c in CORNERS):
        return None
    alt = [p + (ls[c][0] - ls[c][1]) / ls[c][2] for p, c in zip(p_dc, CORNERS, strict=True)]
    t = min(ls[c][2] for c in CORNERS)
    how = f"energies booked by the corner nodes every step, reported in /diagnostics (first {t:.0f} s of sim time)"
    return band_document(p_dc, p_d, alt, speed_loss_W_per_radps("prototype"), how)


class _Monitor:
    """A small rclpy node in the ``up`` process: progress, axle power and the fault log."""

    def __init__(self, domain_id: int, prefix: str = "") -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import BatteryState

        from regen_suspension import topics
        from regen_suspension.nodes._runtime import diagnostics_qos, fault_qos
        from regen_suspension_msgs.msg import Fault, VehicleState

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("up_monitor", namespace=f"/{prefix}" if prefix else "", context=self.context)
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        # progress from the nodes' /diagnostics (1 Hz of sim time): a subscriber to the 100 Hz
        # /vehicle/state or the 50 Hz axle powers in this process made every one of those
        # publications a cross-process delivery (single process: -30 % real time). /vehicle/state
        # is read only until its first message, which says the vehicle has stepped.
        self.started = False
        self.sim_time = 0.0
        self.rtf = float("nan")
        self.power = {a: float("nan") for a in topics.AXLES}
        self.faults: dict[str, int] = {}
        self.fault_log: list[str] = []
        ns = f"/{prefix}" if prefix else ""
        self._start_sub: Any = self.node.create_subscription(
            VehicleState, topics.in_namespace(ns, topics.VEHICLE_STATE), self._on_first_state, 1
        )
        self.node.create_subscription(Fault, topics.in_namespace(ns, topics.FAULTS), self._on_fault, fault_qos())
        # the vehicle's start gate counts this subscription (startup_battery_subscribers, _overrides): the
        # first step waits until the nodes have discovered this monitor, so it hears every /diagnostics
        # (its messages are not needed: the summary has the battery)
        self.node.create_subscription(BatteryState, topics.in_namespace(ns, topics.VEHICLE_BATTERY), lambda _m: None, 1)
        # the loss-split band of a run without a bag: each corner node reports its meter's energies
        # (booked every step, as run_batch_with_band does) in its 1 Hz /diagnostics
        self.loss_split: dict[str, tuple[float, float, float]] = {}
        self.node.create_subscription(
            DiagnosticArray, topics.in_namespace(ns, topics.DIAGNOSTICS), self._on_diagnostics, diagnostics_qos(50)
        )
        # parameters set while the vehicle runs (a damping change through the parameter services): the
        # summary says its figures mix the settings. Parameter events are sent only on a change.
        from rcl_interfaces.msg import ParameterEvent
        from rclpy.qos import qos_profile_parameter_events

        from regen_suspension.bringup import vehicle_nodes

        self._vehicle_nodes = {n.fqn for n in vehicle_nodes(bag=True, prefix=prefix)}
        self.parameter_changes: list[dict[str, Any]] = []
        self.node.create_subscription(
            ParameterEvent, topics.PARAMETER_EVENTS, self._on_parameter_event, qos_profile_parameter_events
        )

    def _on_parameter_event(self, ev: Any) -> None:
        """A vehicle node's parameter set (or deleted) during the run: the summary's figures mix the settings."""
        from rclpy.parameter import parameter_value_to_python

        # before the first step the nodes configure themselves (the road_vehicle, the time master, turns
        # its use_sim_time off): not changes of the run
        if not self.started or ev.node not in self._vehicle_nodes:
            return
        from regen_suspension.bags.params import is_sim_stamp

        stamp_ns = ev.stamp.sec * 1_000_000_000 + ev.stamp.nanosec
        # the node's clock: sim time on the bring-up (a node on wall time: the latest sim time seen)
        t = stamp_ns * 1e-9 if is_sim_stamp(stamp_ns) else self.sim_time
        for kind, params in (("changed", ev.changed_parameters), ("deleted", ev.deleted_parameters)):
            for p in params:
                value = None if kind == "deleted" else parameter_value_to_python(p.value)
                if isinstance(value, list):  # a byte array holds bytes objects: plain numbers for the JSON
                    value = [int.from_bytes(x, "little", signed=True) if isinstance(x, bytes) else x for x in value]
                self.parameter_changes.append(
                    {"t_s": t, "node": ev.node, "parameter": p.name, "value": value, "change": kind}
                )

    def _on_first_state(self, m: Any) -> None:
        self.started = True
        self.sim_time = max(self.sim_time, m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)

    def _on_diagnostics(self, m: Any) -> None:
        from regen_suspension.studies.uncertainty import LOSS_SPLIT_KEYS

        for st in m.status:
            kv = {x.key: x.value for x in st.values}
            if st.hardware_id == topics.VEHICLE_HARDWARE_ID:
                self.started = True
                self.sim_time = max(self.sim_time, _number(kv.get("sim_time_s")))
                self.rtf = _number(kv.get("real_time_factor"))
                continue
            axle = st.hardware_id.removeprefix(topics.AXLE_HARDWARE_ID)
            if axle in self.power:
                self.power[axle] = _number(kv.get("power_sum_W"))
                continue
            corner = st.hardware_id.removeprefix(topics.CORNER_HARDWARE_ID)
            if corner != st.hardware_id and all(k in kv for k in LOSS_SPLIT_KEYS):
                e_sw, e_speed, t = (float(kv[k]) for k in LOSS_SPLIT_KEYS)
                self.loss_split[corner] = (e_sw, e_speed, t)

    def _on_fault(self, m: Any) -> None:
        name = FAULT_NAMES.get(m.code, str(m.code))
        if m.active:
            self.faults[name] = self.faults.get(name, 0) + 1
        t = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
        self.fault_log.append(f"t={t:.3f} s {'RAISED' if m.active else 'cleared'} {name}: {m.message}")

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=max(0.0, min(0.1, end - time.monotonic())))
            if self.started and self._start_sub is not None:
                self.node.destroy_subscription(self._start_sub)  # it has said what it had to say
                self._start_sub = None

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def _shown(x: float, spec: str) -> str:
    """``x`` formatted for the progress line, ``--`` while it is not known yet (NaN)."""
    return "--" if math.isnan(x) else format(x, spec)


def _number(text: str | None) -> float:
    """A /diagnostics value as a float (NaN if missing or not a number)."""
    try:
        return float(text) if text is not None else math.nan
    except ValueError:
        return math.nan


def _check_json_path(path: str | None) -> None:
    """Fail before the run, not after it, if ``--json`` cannot be written."""
    from regen_suspension.errors import UserError

    if not path:
        return
    parent = Path(path).resolve().parent
    if Path(path).is_dir():
        raise UserError(f"--json: {path} is a directory")
    if not parent.is_dir():
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"--json: cannot create {parent}: {exc.strerror}") from None
    if not os.access(parent, os.W_OK):
        raise UserError(f"--json: {parent} is not writable")


def _write_json(path: str, summary: dict[str, Any]) -> None:
    """The summary JSON, written to a temporary name and renamed."""
    target = Path(path)
    tmp = target.with_name(f".{target.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(summary, indent=1))
    tmp.replace(target)
    print(f"wrote {path}", file=sys.stderr)


def _run_batch(args: UpOptions, params_file: str, params: dict[str, Any], progress: bool | None) -> dict[str, Any]:
    """``up --batch``: the same run through the plant in this process, no ROS."""
    from regen_suspension.errors import UserError
    from regen_suspension.plant.run import run_config_from_data
    from regen_suspension.progress import Progress
    from regen_suspension.studies.uncertainty import run_batch_with_band

    # --domain-id, --log-dir and --deadline have nothing to act on without ROS (accepted, so that one
    # command line runs all three modes); these would change what the run produces:
    for flag, used in (
        ("--bag", args.bag),
        ("--single-process", args.single_process),
        ("--pace", args.pace),
        ("--dashboard", args.dashboard is not None),
    ):
        if used:
            raise UserError(f"{flag}: not available with --batch (no ROS graph to record, no wall-clock pacing)")
    rv = _road_vehicle_values(args, params)
    try:
        cfg = run_config_from_data(params, rv, _corner_values(args))
    except ValueError as exc:
        raise UserError(f"{params_file}: {exc}") from None
    print(
        f"regen-suspension up --batch: road {cfg.road_class} at {cfg.speed_kmh:g} km/h for {cfg.duration_s:g} s sim, "
        f"seed {cfg.seed}; {cfg.calibration}/{cfg.fidelity}, damping {cfg.damping['damping.mode']} (no ROS)",
        file=sys.stderr,
        flush=True,
    )
    show = (not args.quiet) if progress is None else progress
    with Progress(cfg.duration_s, label="vehicle", unit="s sim", enabled=show) as bar:
        s = run_batch_with_band(cfg, progress=bar.update)  # extra.uncertainty: the loss-split band
        bar.update(s.sim_time_s)
    summary = s.to_dict()
    summary["extra"].update(
        {
            "complete": s.steps >= cfg.n_steps,
            "batch": True,
            "single_process": False,
            "node_lost_events": 0,
            "config": {
                "road_class": cfg.road_class,
                "speed_kmh": cfg.speed_kmh,
                "duration_s": cfg.duration_s,
                "seed": cfg.seed,
                "dt_s": cfg.dt_s,
                "pace": 0.0,
            },
        }
    )
    print(format_summary(summary))
    if args.json:
        _write_json(args.json, summary)
    return summary


def run_up(args: UpOptions, progress: bool | None = None) -> dict[str, Any]:
    """Bring up the vehicle, run it, shut it down; returns the summary dict (also printed)."""
    from regen_suspension.bringup import DEFAULT_PARAMS_FILE, bag_logger_available, vehicle_nodes
    from regen_suspension.commands._params import check_params_file
    from regen_suspension.config import find_config, load_yaml
    from regen_suspension.errors import UserError
    from regen_suspension.launcher import NodeCpuMeter, VehicleProcesses
    from regen_suspension.progress import Progress
    from regen_suspension.ros_env import claim_domain_id, ros_child_env

    params_file = str(find_config(args.config or DEFAULT_PARAMS_FILE))
    params = load_yaml(params_file)
    check_params_file(params, params_file)
    _check_json_path(args.json)
    prefix = ""
    if args.namespace is not None:
        from regen_suspension.bringup import check_namespace

        try:
            prefix = check_namespace(args.namespace)
        except ValueError as exc:
            raise UserError(f"--namespace: {exc}") from None
        if args.dashboard is not None:
            raise UserError("--dashboard: not available with --namespace (the console shows the vehicle at the root)")
    if args.batch:
        return _run_batch(args, params_file, params, progress)
    rv = _road_vehicle_values(args, params)
    if args.bag and not bag_logger_available():
        raise UserError("--bag: the bag_logger node is not available in this installation")
    if args.bag and args.bag != "auto":
        from regen_suspension.bags.writer import existing_bag_error

        taken = existing_bag_error(args.bag)
        if taken:  # before any node starts (the logger would refuse it once the vehicle is up)
            raise UserError(f"--bag: {taken}")
    gates = None
    if args.bag:
        from regen_suspension.bringup import recording_gates

        try:  # the logger's topics/exclude decide what the vehicle waits for (and a bad one stops here)
            gates = recording_gates(params, prefix, in_process_corners=bool(args.single_process))
        except UserError as exc:
            raise UserError(f"{params_file}: {topics.NODE_BAG_LOGGER}: {exc}") from None
    claim = None
    if args.domain_id is None:
        claim = claim_domain_id(preferred=os.getpid() % 100 + 1)
        domain_id = claim.domain_id
    else:
        if not 0 <= args.domain_id <= 232:
            raise UserError(f"--domain-id: must be in 0..232, got {args.domain_id}")
        domain_id = args.domain_id
    run_dir = Path(args.log_dir) if args.log_dir else Path(tempfile.mkdtemp(prefix="regen-up-"))
    run_dir.mkdir(parents=True, exist_ok=True)
    summary_path = run_dir / "summary.json"
    summary_path.unlink(missing_ok=True)
    bag_dir = None
    if args.bag:
        bag_dir = args.bag if args.bag != "auto" else f"bags/vehicle-{time.strftime('%Y%m%d-%H%M%S')}"
    import yaml

    over_path = run_dir / "overrides.yaml"
    overrides = _overrides(args, summary_path, bag_dir, prefix, gates=gates)
    for line in gates.notes() if gates else []:
        print(f"regen-suspension up: --bag: {line}", file=sys.stderr, flush=True)
    over_path.write_text(yaml.safe_dump(overrides))
    if prefix:
        # the parameter file's node sections under the vehicle namespace (wildcard sections stay)
        from regen_suspension.bringup import namespaced_params_file

        params_file = namespaced_params_file(params_file, prefix, str(run_dir))
    files = [params_file, str(over_path)]
    env = ros_child_env(domain_id)
    procs = VehicleProcesses(env, run_dir)
    cpu = NodeCpuMeter(procs)  # each node process's CPU from the first step to the end of the run
    mode = "one process" if args.single_process else "separate processes"
    pace_text = "max" if rv["pace"] <= 0 else f"{rv['pace']:g}x"
    print(
        f"regen-suspension up: ROS_DOMAIN_ID={domain_id} ({mode}"
        + (f", namespace /{prefix}" if prefix else "")
        + f"); road {rv['road.class']} at "
        f"{rv['speed_kmh']:g} km/h for {rv['duration']:g} s sim, seed {rv['road.seed']}, "
        f"pace {pace_text}; "
        f"logs in {run_dir}" + ("" if args.log_dir else " (removed after a clean run)"),
        file=sys.stderr,
        flush=True,
    )
    stop = {"signal": None}

    def on_signal(signum: int, frame: Any) -> None:
        stop["signal"] = signum  # type: ignore[assignment]

    old_int = signal.signal(signal.SIGINT, on_signal)
    old_term = signal.signal(signal.SIGTERM, on_signal)
    monitor: _Monitor | None = None
    t0 = time.monotonic()
    error: str | None = None
    dead_nodes: list[dict[str, Any]] = []
    try:
        if args.single_process:
            procs.start_single(files, bag=bool(bag_dir), prefix=prefix)
        else:
            for spec in vehicle_nodes(bag=bool(bag_dir), prefix=prefix):
                procs.start_node(spec, files)
        if args.dashboard is not None:
            from regen_suspension.bringup import DASHBOARD

            procs.start_node(DASHBOARD, files)
            print(f"regen-suspension up: dashboard on http://127.0.0.1:{args.dashboard}/", file=sys.stderr, flush=True)
        monitor = _Monitor(domain_id, prefix)
        show = (not args.quiet) if progress is None else progress
        reported: set[str] = set()

        def sweep() -> None:
            """Record every child that exited by itself (a finished road_vehicle exits with 0)."""
            for p in procs.dead():
                if p.label in reported:
                    continue
                reported.add(p.label)
                rc = p.popen.returncode
                if rc == 0 and p.label in ("road_vehicle", "vehicle") and summary_path.exists():
                    continue
                dead_nodes.append({"node": p.label, "exit_status": rc, "log_tail": p.log_tail(8)})

        with Progress(float(rv["duration"]), label="vehicle", unit="s sim", enabled=show) as bar:
            while stop["signal"] is None:
                monitor.spin(0.25)
                if monitor.started and not cpu.running:
                    cpu.start()
                cpu.sample()
                if summary_path.exists():
                    break
                for p in procs.dead():
                    if p.label in reported:
                        continue
                    if p.popen.returncode == 0 and p.label in ("road_vehicle", "vehicle") and summary_path.exists():
                        continue  # exit_on_complete: it wrote the summary, then ended (the sweep below sees it)
                    reported.add(p.label)
                    dead_nodes.append({"node": p.label, "exit_status": p.popen.returncode, "log_tail": p.log_tail(8)})
                    text = f"{p.label} exited with status {p.popen.returncode}"
                    if p.label in ("road_vehicle", "vehicle") or not monitor.started:
                        # the time master, or anything before the first step (a bad parameter file)
                        error = f"{text}:\n{p.log_tail()}"
                    else:  # the vehicle carries on with fail-safe damping for it
                        bar.note(f"regen-suspension up: warning: {text}")
                if error:
                    break
                pw = monitor.power
                bar.update(
                    monitor.sim_time,
                    f"| sim {monitor.sim_time:.2f} s, RTF {_shown(monitor.rtf, '.2f')}, "
                    f"front {_shown(pw['front'], '.1f')} W, rear {_shown(pw['rear'], '.1f')} W, "
                    f"faults {sum(monitor.faults.values())}",
                )
            bar.update(monitor.sim_time)
        cpu.sample()  # the end of the run: before any wait below
        if _awaits_last_diagnostics(bool(bag_dir), stop["signal"] is not None, error):
            # the corners' last /diagnostics (the band's energies) may still be on the way
            t_end = math.floor(float(rv["duration"]) + 1e-9)
            deadline = time.monotonic() + LAST_DIAGNOSTICS_WAIT_S
            while time.monotonic() < deadline and any(
                monitor.loss_split.get(c, (0.0, 0.0, 0.0))[2] < t_end - 1e-6 for c in topics.CORNERS
            ):
                monitor.spin(0.05)
        sweep()
    finally:
        # a second Ctrl-C while stopping must not leave children behind: keep our handler
        wall = time.monotonic() - t0
        rss = procs.resident_memory_bytes()
        pss = procs.proportional_memory_bytes()
        # the bag logger last, once every publisher is gone: it writes what is still on its way
        logger = [p for p in procs.procs if p.label == topics.NODE_BAG_LOGGER]
        clean = procs.stop([p for p in procs.procs if p not in logger])
        clean = procs.stop(logger) and clean
        if monitor is not None:
            monitor.close()
        if claim is not None:
            claim.release()
        signal.signal(signal.SIGINT, old_int)
        signal.signal(signal.SIGTERM, old_term)
    if stop["signal"] is not None:
        print(f"regen-suspension up: stopped by {signal.Signals(stop['signal']).name}", file=sys.stderr)
    if not clean:
        print(
            f"regen-suspension up: had to kill {', '.join(procs.killed) or 'a process group'}; ran fastdds shm clean; "
            f"where each hung (its threads' stacks, dumped before the kill) is at the end of its log in {run_dir}",
            file=sys.stderr,
        )
    for label, status in procs.failed_stops:
        clean = False
        print(
            f"regen-suspension up: warning: {label} ended with status {status} when stopped; its log is kept in "
            f"{run_dir}",
            file=sys.stderr,
        )
    for label in procs.watchdog_stops:
        # nodes/_runtime.shutdown_watchdog: its work was done (outputs written), then destroying its DDS
        # participant hung; the shutdown stays clean, the log (its stacks) is kept
        print(
            f"regen-suspension up: note: {label}'s teardown hung in rclpy/Fast DDS after its work was done "
            f"(a rare DDS shutdown hang); its shutdown watchdog ended it, the run's results are complete; its stacks "
            f"are at the end of its log in {run_dir}",
            file=sys.stderr,
        )
    if not summary_path.exists():
        raise UserError(error or "the road_vehicle wrote no summary (see the logs in " + str(run_dir) + ")")
    summary: dict[str, Any] = json.loads(summary_path.read_text())
    if error and not summary.get("steps"):
        raise UserError(error)
    extra = summary.setdefault("extra", {})
    extra.update(
        {
            "domain_id": domain_id,
            "namespace": f"/{prefix}" if prefix else "/",
            "single_process": bool(args.single_process),
            "bringup_wall_time_s": wall,
            "resident_memory_bytes": rss,
            "proportional_memory_bytes": pss,
            "clean_shutdown": clean,
            # the nodes that ignored SIGINT and SIGTERM (killed), or left a process in their group
            "killed_nodes": list(procs.killed),
            # the nodes that, asked to stop, ended by themselves with an error status
            "failed_stops": [{"node": label, "exit_status": status} for label, status in procs.failed_stops],
            # the nodes whose teardown hung after their work and that their shutdown watchdog ended
            "teardown_hangs": list(procs.watchdog_stops),
            "log_dir": str(run_dir),
            "bag": bag_dir,
            "fault_log": monitor.fault_log if monitor else [],
            "parameter_changes": sorted(monitor.parameter_changes, key=lambda c: c["t_s"]) if monitor else [],
            "dead_nodes": dead_nodes,
        }
    )
    report = cpu.report()
    if report is not None and report.wall_s > 0:
        # CPU of each node process from the first step the monitor saw to the end of the run (a 0.25 s tick)
        extra["node_cpu_s"] = {label: round(t, 3) for label, t in sorted(report.cpu_s.items())}
        extra["node_cpu_wall_s"] = round(report.wall_s, 3)
        extra["node_cpu_share"] = report.share
        extra["cpu_count"] = report.cores
    summary["faults"] = dict(monitor.faults) if monitor else {}
    if error:
        extra["error"] = error
    drops = _bag_drops(bag_dir) if bag_dir else {}
    # per topic, 0 when none; None: the bag is unfinished (its logger died), losses unknown
    extra["dropped_messages"] = drops
    # the loss-split band of P_g and η_g (studies.uncertainty): the corners' switching loss and speed
    # are in the bag's corner states only (not on the lockstep wire)
    if bag_dir and drops is not None:
        from regen_suspension.commands.analyze import summary_band_from_bag

        # a bag whose topics/exclude leave out the corner states: the band of the /diagnostics up heard
        extra["uncertainty"] = (
            summary_band_from_bag(bag_dir, summary)
            or _band_from_monitor(monitor, summary)
            or {"note": "no corner states in the bag"}
        )
    else:
        extra["uncertainty"] = _band_from_monitor(monitor, summary) or {"note": "no corner states received"}
    lost = sum((drops or {}).values())
    keep = bool(error or dead_nodes or args.log_dir or not clean or lost or procs.watchdog_stops)
    if not keep and extra.get("complete"):
        import shutil

        shutil.rmtree(run_dir, ignore_errors=True)  # the temporary logs of a clean run
        extra["log_dir"] = None
    print(format_summary(summary))
    if args.json:
        _write_json(args.json, summary)
    if error:
        print(f"regen-suspension up: error: {error}", file=sys.stderr)
    if lost:
        print(
            f"regen-suspension up: warning: the bag lost {lost} messages "
            f"({', '.join(f'{t} {n}' for t, n in (drops or {}).items() if n)}); the logs are kept in {run_dir}",
            file=sys.stderr,
        )
    for d in dead_nodes:
        if error and d["node"] in error:
            continue
        print(
            f"regen-suspension up: error: {d['node']} died during the run (exit status {d['exit_status']}); "
            f"its log is kept in {run_dir}",
            file=sys.stderr,
        )
    return summary


def _f(x: float, digits: int = 2) -> str:
    return "nan" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _thesis_line(cfg: dict[str, Any], damper_power_W: float, eta_g: float, comfort: float) -> str:
    """One line: the run against the thesis (Eq. 2.43 damper power, Table 2.3's eta_g, ISO 2631 comfort)."""
    from regen_suspension.errors import ConfigError

    try:
        from regen_suspension.physics import metrics
        from regen_suspension.physics.road import iso_class
        from regen_suspension.physics.vehicle import load_vehicle_config

        G_r = iso_class(str(cfg["road_class"])).G_r
        v = float(cfg["speed_kmh"]) / 3.6
        vc = load_vehicle_config()
        k_u = 2.0 * (vc.front.k_u_Npm + vc.rear.k_u_Npm)
    except (KeyError, TypeError, ValueError, ConfigError):
        return ""
    est = float(metrics.damper_power_estimate(G_r, v, k_u))
    # ISO 2631-1 Annex C comfort bands (a_w in m/s²)
    bands: tuple[tuple[float, str], ...] = (
        (0.315, "not uncomfortable"),
        (0.63, "a little uncomfortable"),
        (1.0, "fairly uncomfortable"),
        (1.6, "uncomfortable"),
        (2.5, "very uncomfortable"),
    )
    feel = next((b for lim, b in bands if comfort < lim), "extremely uncomfortable")
    return (
        f"against the thesis: damper power {_f(damper_power_W, 0)} W vs {est:.0f} W of Eq. 2.43 "
        f"(pi^2*G_r*v*sum k_u, class {cfg['road_class']} at {float(cfg['speed_kmh']):g} km/h); "
        f"eta_g {_f(eta_g, 2)} vs the 0.54 Table 2.3 assumes; comfort {_f(comfort, 2)} m/s^2 = {feel} (ISO 2631)"
    )


def format_summary(s: dict[str, Any]) -> str:
    """The summary as a readable table."""
    from regen_suspension import topics
    from regen_suspension.plant.lockstep import STARTUP_STEPS

    extra = s.get("extra", {})
    cfg = extra.get("config", {})
    lines = [
        f"vehicle run: {s['sim_time_s']:.2f} s sim ({s['steps']} steps) on road {cfg.get('road_class')} at "
        f"{cfg.get('speed_kmh')} km/h, seed {cfg.get('seed')}; real-time factor {_f(extra.get('real_time_factor', math.nan))}"
        + ("" if extra.get("complete", False) else "  [INCOMPLETE]"),
        "",
        f"{'':8}{'E_dc [J]':>10}{'P_dc [W]':>10}{'P_d [W]':>10}{'eta_g':>8}{'comfort':>9}{'eta_rh':>8}{'fail-safe':>10}",
    ]
    for i, c in enumerate(topics.CORNERS):
        lines.append(
            f"{c.upper():8}{_f(s['energy_dc_J'][i], 1):>10}{_f(s['mean_power_dc_W'][i]):>10}"
            f"{_f(s['mean_power_damper_W'][i]):>10}{_f(s['eta_g'][i], 3):>8}{_f(s['comfort_rms_mps2'][i], 3):>9}"
            f"{_f(s['road_holding_rms'][i], 3):>8}{s['failsafe_steps'][i]:>10}"
        )
    for a in topics.AXLES:
        i, j = (topics.CORNERS.index(c) for c in topics.AXLE_CORNERS[a])
        pd = s["mean_power_damper_W"][i] + s["mean_power_damper_W"][j]
        lines.append(
            f"{a:8}{_f(s['axle_energy_dc_J'][a], 1):>10}{_f(s['axle_mean_power_dc_W'][a]):>10}{_f(pd):>10}"
            f"{_f(s['axle_eta_g'][a], 3):>8}"
        )
    T = s["sim_time_s"]
    total_pd = sum(s["mean_power_damper_W"])
    lines.append(
        f"{'vehicle':8}{_f(s['total_energy_dc_J'], 1):>10}{_f(s['total_energy_dc_J'] / T if T else math.nan):>10}"
        f"{_f(total_pd):>10}{_f(s['total_eta_g'], 3):>8}{_f(s['comfort_mean_rms_mps2'], 3):>9}"
    )
    lines.append("")
    lines.append(
        "comfort: ISO 2631 weighted RMS body acceleration [m/s^2]; eta_rh: road-holding index RMS; "
        "eta_g = E_dc / E_damper"
    )
    thesis = _thesis_line(cfg, total_pd, s.get("total_eta_g", math.nan), s.get("comfort_mean_rms_mps2", math.nan))
    if thesis:
        lines.append(thesis)
    for d in extra.get("dead_nodes") or []:
        lines.append(f"DIED DURING THE RUN: {d['node']} (exit status {d['exit_status']})")
    changes = extra.get("parameter_changes") or []
    if changes:
        shown = [
            f"{c['node']} {c['parameter']}"
            + (" deleted" if c["change"] == "deleted" else f" = {c['value']}")
            + f" at {c['t_s']:.2f} s"
            for c in changes[:4]
        ]
        more = f", and {len(changes) - 4} more" if len(changes) > 4 else ""
        lines.append(f"settings changed during the run (the figures mix them): {', '.join(shown)}{more}")
    faults = s.get("faults") or {}
    lines.append("faults: " + (", ".join(f"{k} x{v}" for k, v in sorted(faults.items())) if faults else "none"))
    soc = s.get("battery_soc", math.nan)
    if soc is not None and math.isfinite(soc):
        load = sum(s.get("energy_load_J") or [0.0])
        lines.append(
            f"battery: SOC {100 * soc:.3f} %, {_f(s.get('battery_energy_in_J', 0.0), 1)} J in"
            + (f"; {load:.1f} J to the dissipative load (battery full)" if load > 0 else "")
        )
    if "deadline_misses" in extra:
        lines.append(
            f"lockstep: {extra['deadline_misses']} deadline misses, worst step "
            f"{1e3 * extra.get('worst_step_wall_s', math.nan):.2f} ms wall (step {extra.get('worst_step')}; "
            f"the {STARTUP_STEPS} start-up steps not counted)"
        )
    if extra.get("bag"):
        drops = extra.get("dropped_messages")
        lost = {t: n for t, n in (drops or {}).items() if n}
        text = (
            "unknown (the bag is unfinished)"
            if drops is None
            else ", ".join(f"{t} {n}" for t, n in lost.items())
            if lost
            else f"none on {len(drops)} topics"
        )
        waited = extra.get("recorder_wait_s")
        lines.append(
            f"bag: {extra['bag']}; dropped messages: {text}"
            + (f"; the vehicle waited {waited:.2f} s wall for the logger" if waited else "")
        )
    node_cpu = extra.get("node_cpu_s")
    if node_cpu and extra.get("node_cpu_wall_s"):
        busiest = sorted(node_cpu.items(), key=lambda kv: -kv[1])
        lines.append(
            f"CPU of the node processes over the run: {sum(node_cpu.values()):.1f} s in "
            f"{extra['node_cpu_wall_s']:.1f} s wall ({100 * extra.get('node_cpu_share', math.nan):.0f} % of "
            f"{extra.get('cpu_count', '?')} cores): " + ", ".join(f"{label} {t:.2f} s" for label, t in busiest)
        )
    if extra.get("resident_memory_bytes"):
        lines.append(
            f"memory of the node processes: {extra.get('proportional_memory_bytes', 0) / 2**20:.0f} MiB "
            f"(PSS; RSS summed {extra['resident_memory_bytes'] / 2**20:.0f} MiB, shared libraries once per process)"
        )
    return "\n".join(lines)
