"""``/dashboard``: the road-test console of thesis Fig. 6.19, a live web page on the ROS graph (thin adapter).

Serves the page on ``http://<host>:<port>/`` (default ``127.0.0.1:8048``; another
address than loopback is refused unless named explicitly, and then warned
about) and pushes a snapshot to every browser at ``push_rate_hz`` over
server-sent events. It subscribes to ``/<corner>/state`` (CornerState, decoded
from raw CDR), ``/<axle>/power``, ``/vehicle/state``, ``/vehicle/battery``,
``/faults`` (transient-local: the faults raised before it joined), ``/diagnostics``,
``/clock`` and ``/parameter_events``, all best-effort where that suffices, so a
slow browser never holds back the lockstep. The state itself lives in
:class:`regen_suspension.nodes._dashboard_state.DashboardState`, the HTTP side in
:mod:`regen_suspension.nodes._dashboard_server`.

Controls: a damping change from the page goes to the corner's standard
parameter service (``set_parameters_atomically``, so a rejected value leaves the
old ones in force and its reason is shown next to the field); ON / OFF / Fault
reset call ``/<corner>/command`` (CornerCommand). Corners that leave the graph
show as LOST and come back when they rejoin (their parameters are read again).

The node runs on wall time (``use_sim_time`` false, like the bag logger): a display
refreshes in real time also when sim time stands still; sim time is shown from
``/clock``.
"""

from __future__ import annotations

import queue
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterEvent, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import BatteryState

from regen_suspension import topics
from regen_suspension.nodes._dashboard_server import DashboardServer, Request, is_loopback
from regen_suspension.nodes._dashboard_state import (
    DAMPING_FIELDS,
    DAMPING_MODE,
    DashboardState,
    ParamChange,
    decode_clock,
    parse_command,
    parse_damping_request,
)
from regen_suspension.nodes._runtime import ParamSpec, declare_all, fault_qos, main_for, reject
from regen_suspension.nodes._tables import CORNER_PARAMETERS
from regen_suspension_msgs.msg import AxlePower, CornerState, Fault, VehicleState
from regen_suspension_msgs.srv import CornerCommand

__all__ = ["DASHBOARD_PARAMETERS", "DashboardNode", "main", "start_dashboard"]

NODE_NAME = "dashboard"
DASHBOARD_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("host", "127.0.0.1", "address the web page is served on (loopback unless named)", read_only=True),
    ParamSpec(
        "port",
        topics.DASHBOARD_PORT,
        "TCP port of the web page; 0 = any free port (printed)",
        "",
        0,
        65535,
        read_only=True,
    ),
    ParamSpec("push_rate_hz", 12.0, "snapshots pushed to each browser per second (wall time)", "Hz", 10.0, 60.0),
    ParamSpec("lost_timeout", 1.0, "a corner without CornerState for this long (sim time) shows LOST", "s", 0.05, 60.0),
    ParamSpec("history_s", 30.0, "length of the strip charts (sim time)", "s", 5.0, 600.0, read_only=True),
    ParamSpec("request_timeout", 5.0, "how long a control from the page waits for the corner's answer", "s", 0.5, 60.0),
)
_MODES = next(s.choices for s in CORNER_PARAMETERS if s.name == DAMPING_MODE)
_DAMPING_NAMES = [DAMPING_MODE, *DAMPING_FIELDS]
_COMMAND_NAMES = {v: k for k, v in {"enable": 1, "idle": 2, "reset": 3}.items()}
_FQN = {c: f"/{c}/{topics.NODE_CORNER_CONTROLLER}" for c in topics.CORNERS}


def _best_effort(depth: int = 10) -> QoSProfile:
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.BEST_EFFORT)


class DashboardNode(Node):
    """The dashboard node: ROS subscriptions and service clients on one side, the web server on the other."""

    def __init__(self, **kwargs: Any) -> None:
        # a display runs on wall time, whatever the parameter files say for /** (sim time comes from /clock)
        overrides = [Parameter("use_sim_time", value=False), *kwargs.pop("parameter_overrides", [])]
        super().__init__(NODE_NAME, parameter_overrides=overrides, **kwargs)
        self._specs = {s.name: s for s in DASHBOARD_PARAMETERS}
        self.params = declare_all(self, DASHBOARD_PARAMETERS)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.state = DashboardState(self.params["lost_timeout"], self.params["history_s"])

        self.param_clients = {c: AsyncParameterClient(self, _FQN[c]) for c in topics.CORNERS}
        self.command_clients = {
            c: self.create_client(CornerCommand, topics.corner_topic(c, topics.CORNER_COMMAND)) for c in topics.CORNERS
        }
        for c in topics.CORNERS:
            self.create_subscription(
                CornerState,
                topics.corner_topic(c, topics.CORNER_STATE),
                lambda raw, c=c: self.state.on_corner_state(c, raw),
                _best_effort(),
                raw=True,
            )
        for a in topics.AXLES:
            self.create_subscription(
                AxlePower, f"/{a}/{topics.AXLE_POWER}", lambda m, a=a: self.state.on_axle_power(a, m), _best_effort()
            )
        self.create_subscription(VehicleState, topics.VEHICLE_STATE, self.state.on_vehicle_state, _best_effort())
        self.create_subscription(BatteryState, topics.VEHICLE_BATTERY, self.state.on_battery, _best_effort())
        self.create_subscription(Fault, topics.FAULTS, self.state.on_fault, fault_qos())
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self.state.on_diagnostics, _best_effort(50))
        self.create_subscription(
            Clock, topics.CLOCK, lambda raw: self.state.on_clock(decode_clock(raw)), _best_effort(1), raw=True
        )
        self.create_subscription(ParameterEvent, topics.PARAMETER_EVENTS, self._on_parameter_event, _best_effort(50))

        host, port = self.params["host"], self.params["port"]
        try:
            self.server = DashboardServer(host, port, self._hello, timeout_s=self.params["request_timeout"])
        except OSError as exc:
            from regen_suspension.errors import UserError

            raise UserError(f"cannot serve on {host}:{port}: {exc.strerror or exc}") from None
        if not is_loopback(host):
            self.get_logger().warning(
                f"serving on {host}, reachable from other machines: anyone who can reach it can change damping "
                "and switch the corners off"
            )
        self.server.start()
        self._ticks = 0
        self._asked: dict[str, float] = {}
        self.create_timer(1.0 / self.params["push_rate_hz"], self._tick)
        self.get_logger().info(f"road-test console on {self.server.url}")
        print(f"dashboard: serving {self.server.url}", flush=True)

    # -- parameters ------------------------------------------------------------------------
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            spec = self._specs.get(p.name)
            if spec is not None:
                reason = spec.check(p.value)
                if reason:
                    return reject(reason)
        for p in params:
            if p.name in self._specs:
                self.params[p.name] = p.value
                if p.name == "lost_timeout":
                    self.state.lost_timeout = float(p.value)
        return SetParametersResult(successful=True)

    # -- the browser side -------------------------------------------------------------------
    def _hello(self) -> list[dict[str, Any]]:
        # runs in an HTTP thread: reads only (a torn snapshot at worst shows one stale value)
        return [self.state.history_message(), self.state.snapshot()]

    def _tick(self) -> None:
        """Wall-clock timer: answer the page's requests, follow the graph, push a snapshot."""
        while True:
            try:
                req = self.server.requests.get_nowait()
            except queue.Empty:
                break
            self._handle(req)
        if self._ticks % max(1, int(self.params["push_rate_hz"] / 2)) == 0:
            self._follow_graph()
        self._ticks += 1
        row = self.state.sample()
        self.server.publish(self.state.snapshot(row))

    def _follow_graph(self) -> None:
        names = {(ns.rstrip("/") + "/" + n) for n, ns in self.get_node_names_and_namespaces()}
        joined = self.state.set_in_graph({c: _FQN[c] in names for c in topics.CORNERS})
        now = time.monotonic()
        for c in topics.CORNERS:
            view = self.state.corners[c]
            # (re)joined, or no answer yet: a request sent just after discovery can be lost; ask again after 2 s
            if c in joined or (view.in_graph and not view.params and now - self._asked.get(c, 0.0) > 2.0):
                self._asked[c] = now
                self._read_parameters(c)

    def _read_parameters(self, corner: str) -> None:
        client = self.param_clients[corner]
        if not client.services_are_ready():
            self.state.corners[corner].in_graph = False  # try again on the next graph check
            return

        def done(f: Any) -> None:
            try:
                values = f.result().values
            except Exception:  # pragma: no cover - service vanished
                return
            self.state.on_parameters(
                corner,
                {
                    n: Parameter.from_parameter_msg(_named(n, v)).value
                    for n, v in zip(_DAMPING_NAMES, values, strict=False)
                },
            )

        client.get_parameters(_DAMPING_NAMES, done)

    def _on_parameter_event(self, ev: ParameterEvent) -> None:
        corner = next((c for c, fqn in _FQN.items() if fqn == ev.node), None)
        if corner is None:
            return
        values = {}
        for p in (*ev.new_parameters, *ev.changed_parameters):
            if p.name in _DAMPING_NAMES:
                values[p.name] = Parameter.from_parameter_msg(p).value
        if values:
            self.state.on_parameters(corner, values)

    def _handle(self, req: Request) -> None:
        try:
            if req.kind == "param":
                corner = str(req.body.get("corner", "")).lower()
                current = self.state.corners[corner].params if corner in self.state.corners else {}
                self._set_damping(req, parse_damping_request(req.body, current, _MODES))
            else:
                self._command(req, *parse_command(req.body))
        except ValueError as exc:
            req.finish({"ok": False, "message": str(exc)}, 400)

    def _set_damping(self, req: Request, change: ParamChange) -> None:
        if not change.values:
            req.finish(self.state.param_result(change, not change.errors, ""))
            return
        client = self.param_clients[change.corner]
        if not client.services_are_ready():
            req.finish(self.state.param_result(change, False, f"{_FQN[change.corner]} is not running"))
            return
        fut = client.set_parameters_atomically([Parameter(n, value=v) for n, v in change.values.items()])

        def done(f: Any) -> None:
            try:
                r = f.result().result
                req.finish(self.state.param_result(change, bool(r.successful), str(r.reason)))
            except Exception as exc:  # pragma: no cover - service vanished
                req.finish(self.state.param_result(change, False, f"no answer: {exc}"))

        fut.add_done_callback(done)

    def _command(self, req: Request, corner: str, code: int) -> None:
        client = self.command_clients[corner]
        name = _COMMAND_NAMES[code]
        if not client.service_is_ready():
            req.finish(self.state.command_result(corner, name, False, 0, f"/{corner}/command is not available"))
            return
        fut = client.call_async(CornerCommand.Request(command=code))

        def done(f: Any) -> None:
            try:
                r = f.result()
                req.finish(self.state.command_result(corner, name, bool(r.accepted), int(r.state.value), r.message))
            except Exception as exc:  # pragma: no cover - service vanished
                req.finish(self.state.command_result(corner, name, False, 0, f"no answer: {exc}"))

        fut.add_done_callback(done)

    def finish(self) -> None:
        """Stop the web server (called by the runtime at shutdown)."""
        self.server.close()


def _named(name: str, value: Any) -> Any:
    from rcl_interfaces.msg import Parameter as ParameterMsg

    return ParameterMsg(name=name, value=value)


def start_dashboard(port: int, timeout_s: float = 20.0) -> Any:
    """Start the dashboard as a child process (``replay --dashboard``) and wait until it serves.

    Returns the :class:`regen_suspension.launcher.VehicleProcesses` holding it (``.stop()`` ends it).

    Raises
    ------
    UserError
        The dashboard exited (its log tail says why) or did not serve within ``timeout_s``.
    """
    import tempfile
    import time
    from pathlib import Path

    from regen_suspension.bringup import DASHBOARD
    from regen_suspension.errors import UserError
    from regen_suspension.launcher import VehicleProcesses
    from regen_suspension.ros_env import ros_child_env

    procs = VehicleProcesses(ros_child_env(None), Path(tempfile.mkdtemp(prefix="regen-dashboard-")))
    p = procs.start(DASHBOARD.label, [sys.executable, "-m", DASHBOARD.module, "--ros-args", "-p", f"port:={port}"])
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        text = p.log_path.read_text(errors="replace") if p.log_path.exists() else ""
        line = next((ln for ln in text.splitlines() if ln.startswith("dashboard: serving")), None)
        if line:
            print(line, file=sys.stderr, flush=True)
            return procs
        if not p.alive():
            break
        time.sleep(0.1)
    tail = p.log_tail()
    procs.stop()
    raise UserError(f"--dashboard: the dashboard did not start: {tail or 'no output'}")


def main(args: list[str] | None = None) -> int:
    """Console script ``dashboard`` (``regen-suspension run dashboard``; ``-p port:=8048``)."""
    return main_for(DashboardNode, "dashboard", args)


if __name__ == "__main__":  # pragma: no cover
    from regen_suspension.nodes._runtime import exit_process

    exit_process(main())  # without the interpreter's slow finalisation (up starts the nodes so)
