"""Graph-test probe of the running vehicle: one scenario per invocation, JSON lines on stdout.

Run as a child process (graph tests never start rclpy in pytest). Usage::

    probe.py SCENARIO [JSON_ARGS]

Scenarios: ``rates``, ``damping``, ``reject``, ``commands``, ``fault``, ``watch``.
Every scenario ends with one line ``RESULT <json>``.
"""

from __future__ import annotations

import itertools
import json
import math
import sys
import time
from collections import defaultdict
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy

from regen_suspension import topics
from regen_suspension.nodes._runtime import fault_qos
from regen_suspension_msgs.msg import (
    AxlePower,
    CornerExcitation,
    CornerState,
    DamperForce,
    Fault,
    VehicleState,
)
from regen_suspension_msgs.srv import CornerCommand, InjectFault

RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def stamp(m: Any) -> float:
    return m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec


class Probe(Node):
    def __init__(self) -> None:
        super().__init__("graph_probe")
        from rclpy.experimental import EventsExecutor

        self.ex = EventsExecutor()
        self.ex.add_node(self)
        self.sim_time = 0.0
        self.faults: list[dict[str, Any]] = []
        self.vstate: VehicleState | None = None
        self.create_subscription(VehicleState, topics.VEHICLE_STATE, self._on_vs, 10)
        self.create_subscription(Fault, topics.FAULTS, self._on_fault, fault_qos())

    def _on_vs(self, m: VehicleState) -> None:
        self.vstate = m
        self.sim_time = stamp(m)

    def _on_fault(self, m: Fault) -> None:
        self.faults.append(
            {
                "code": m.code,
                "active": m.active,
                "corner": m.corner.id,
                "source": m.source,
                "message": m.message,
                "stamp": stamp(m),
            }
        )

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.05)

    def spin_until(self, cond: Any, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond():
                return True
            self.ex.spin_once(timeout_sec=0.05)
        return bool(cond())

    def wait_sim(self, seconds: float, timeout: float = 60.0) -> None:
        if not self.spin_until(lambda: self.sim_time > 0, timeout):
            print(f"no /vehicle/state within {timeout} s; topics: {self.get_topic_names_and_types()}", file=sys.stderr)
        t0 = self.sim_time
        self.spin_until(lambda: self.sim_time >= t0 + seconds, timeout)

    def call(self, future: Any, timeout: float = 10.0) -> Any:
        if not self.spin_until(future.done, timeout):
            raise TimeoutError("no answer")
        return future.result()

    def params(self, node: str) -> AsyncParameterClient:
        c = AsyncParameterClient(self, node)
        if not self.spin_until(c.services_are_ready, 15.0):
            raise TimeoutError(f"parameter services of {node}")
        return c

    def set_param(self, client: AsyncParameterClient, name: str, value: Any) -> tuple[bool, str]:
        r = self.call(client.set_parameters([Parameter(name, value=value)])).results[0]
        return bool(r.successful), str(r.reason)

    def get_param(self, client: AsyncParameterClient, name: str) -> Any:
        from rclpy.parameter import parameter_value_to_python

        return parameter_value_to_python(self.call(client.get_parameters([name])).values[0])

    def command(self, corner: str, code: int) -> dict[str, Any]:
        cli = self.create_client(CornerCommand, f"/{corner}/{topics.CORNER_COMMAND}")
        if not self.spin_until(cli.service_is_ready, 15.0):
            raise TimeoutError("command service")
        r = self.call(cli.call_async(CornerCommand.Request(command=code)))
        self.destroy_client(cli)
        return {"accepted": r.accepted, "state": r.state.value, "message": r.message}

    def inject(self, corner: str, code: int, duration: float, value: float = 0.0) -> dict[str, Any]:
        cli = self.create_client(InjectFault, f"/{corner}/{topics.CORNER_INJECT_FAULT}")
        if not self.spin_until(cli.service_is_ready, 15.0):
            raise TimeoutError("inject service")
        r = self.call(cli.call_async(InjectFault.Request(code=code, duration=duration, value=value)))
        self.destroy_client(cli)
        return {"accepted": r.accepted, "message": r.message}

    def corner_state(self, corner: str, timeout: float = 10.0) -> CornerState | None:
        got: list[CornerState] = []
        sub = self.create_subscription(CornerState, topics.corner_topic(corner, topics.CORNER_STATE), got.append, 10)
        self.spin_until(lambda: bool(got), timeout)
        self.destroy_subscription(sub)
        return got[-1] if got else None


# --------------------------------------------------------------------------------------------
def scenario_rates(p: Probe, args: dict[str, Any]) -> dict[str, Any]:
    """Stamps of every topic over ``sim_s`` seconds of sim time -> rates [Hz sim]."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import BatteryState

    stamps: dict[str, list[float]] = defaultdict(list)
    hw: set[str] = set()

    def rec(name: str) -> Any:
        return lambda m: stamps[name].append(stamp(m))

    p.create_subscription(
        Clock, topics.CLOCK, lambda m: stamps["/clock"].append(m.clock.sec + 1e-9 * m.clock.nanosec), RELIABLE
    )
    for c in topics.CORNERS:
        p.create_subscription(
            CornerExcitation, topics.corner_topic(c, topics.EXCITATION), rec(f"/{c}/excitation"), RELIABLE
        )
        p.create_subscription(
            DamperForce, topics.corner_topic(c, topics.DAMPER_FORCE), rec(f"/{c}/damper_force"), RELIABLE
        )
        p.create_subscription(CornerState, topics.corner_topic(c, topics.CORNER_STATE), rec(f"/{c}/state"), RELIABLE)
    for a in topics.AXLES:
        p.create_subscription(AxlePower, f"/{a}/{topics.AXLE_POWER}", rec(f"/{a}/power"), RELIABLE)
    p.create_subscription(VehicleState, topics.VEHICLE_STATE, rec(topics.VEHICLE_STATE), RELIABLE)
    p.create_subscription(BatteryState, topics.VEHICLE_BATTERY, rec(topics.VEHICLE_BATTERY), RELIABLE)

    def on_diag(m: DiagnosticArray) -> None:
        for s in m.status:
            hw.add(f"{s.name}={s.hardware_id}")

    p.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag, RELIABLE)
    # the bring-up may still be starting (slow imports on a loaded machine): measure once every
    # expected topic has been heard from
    expected = set(args.get("topics", []))
    p.spin_until(lambda: expected <= set(stamps), 90.0)
    stamps.clear()
    p.wait_sim(args.get("sim_s", 3.0), timeout=90.0)
    rates = {}
    for name, ts in stamps.items():
        ts = sorted(ts)
        span = ts[-1] - ts[0] if len(ts) > 1 else 0.0
        gaps = sorted(b - a for a, b in itertools.pairwise(ts) if b > a)
        median = gaps[len(gaps) // 2] if gaps else 0.0
        rates[name] = {
            "n": len(ts),
            "rate": (len(ts) - 1) / span if span > 0 else 0.0,
            "median_rate": 1.0 / median if median > 0 else 0.0,
            "span": span,
        }
    soc = None
    return {"rates": rates, "hardware_ids": sorted(hw), "soc": soc}


def scenario_ready(p: Probe, args: dict[str, Any]) -> dict[str, Any]:
    """Wait until every node of the bring-up is on the graph and sim time runs."""
    want = set(args["nodes"])

    def names() -> set[str]:
        return {f"{ns.rstrip('/')}/{n}" for n, ns in p.get_node_names_and_namespaces()}

    ok = p.spin_until(lambda: want <= names(), args.get("timeout", 120.0))
    p.wait_sim(0.2, timeout=args.get("timeout", 120.0))
    return {"ok": ok, "missing": sorted(want - names()), "sim_time": p.sim_time}


def scenario_damping(p: Probe, args: dict[str, Any]) -> dict[str, Any]:
    """Set fl to linear damping with two coefficients; record excitations and replies of each segment.

    Segments are cut on sim time, not on when this probe happens to read a message: a loaded
    probe reads its queues late (and /vehicle/state five times faster than the 500 Hz topics), so
    a boundary taken from the probe's own progress mislabels samples. A segment starts at the sim
    stamp of the corner's own parameter event that put the coefficient in force and ends at the
    event of the next change; the probe waits until it has read ``segment_s`` of excitations past
    that start before the next change.
    """
    from rcl_interfaces.msg import ParameterEvent

    corner = args.get("corner", "fl")
    node_name = f"/{corner}/corner_controller"
    cli = p.params(node_name)
    exc: dict[int, list[float]] = {}
    rep: dict[int, list[float]] = {}
    events: list[tuple[float, list[str]]] = []
    latest = {"t": -1.0}

    def on_exc(m: CornerExcitation) -> None:
        t = stamp(m)
        latest["t"] = max(latest["t"], t)
        exc.setdefault(m.step, [t, m.stroke, m.stroke_velocity, m.dt, m.hub_acceleration, m.body_acceleration])

    def on_event(m: ParameterEvent) -> None:
        if m.node == node_name and m.changed_parameters:
            events.append((m.stamp.sec + 1e-9 * m.stamp.nanosec, [x.name for x in m.changed_parameters]))

    p.create_subscription(CornerExcitation, topics.corner_topic(corner, topics.EXCITATION), on_exc, RELIABLE)
    p.create_subscription(
        DamperForce,
        topics.corner_topic(corner, topics.DAMPER_FORCE),
        lambda m: rep.setdefault(m.step, [m.force, m.force_slope]),
        RELIABLE,
    )
    p.create_subscription(ParameterEvent, "/parameter_events", on_event, RELIABLE)
    out: dict[str, Any] = {"segments": []}
    p.wait_sim(0.2)
    before = p.get_param(cli, "damping.mode")
    bounds: list[tuple[float, float]] = []  # (first, last) event stamp of each set
    segment_s = float(args.get("segment_s", 0.6))

    def set_and_stamp(pairs: list[tuple[str, Any]]) -> tuple[list[tuple[bool, str]], tuple[float, float]]:
        n0 = len(events)
        results = [p.set_param(cli, name, value) for name, value in pairs]
        wanted = n0 + sum(ok for ok, _ in results)
        if not p.spin_until(lambda: len(events) >= wanted, 20.0):
            raise TimeoutError(f"parameter events of {node_name}: {len(events) - n0} of {wanted - n0}")
        got = [t for t, _ in events[n0:wanted]]
        return results, (min(got), max(got))

    for c in args["coefficients"]:
        results, b = set_and_stamp([("damping.coefficient", float(c)), ("damping.mode", "linear")])
        bounds.append(b)
        out["segments"].append({"coefficient": c, "set": results})
        if not p.spin_until(lambda b=b: latest["t"] >= b[1] + segment_s, 90.0):
            raise TimeoutError(f"excitations stopped at sim {latest['t']:.3f} s")
    _, last = set_and_stamp([("damping.mode", before)])
    bounds.append(last)
    p.spin_until(lambda: False, 0.2)  # the replies of the last excitations read
    # segment i: from the later event of its set (both values in force) to the first event of the next
    windows = [(bounds[i][1], bounds[i + 1][0]) for i in range(len(args["coefficients"]))]
    out["windows"] = windows
    samples = []
    for k in sorted(exc):
        if k not in rep:
            continue
        t = exc[k][0]
        seg = next((i for i, (a, b) in enumerate(windows) if a < t < b), -1)
        if seg >= 0:
            samples.append([k, seg, *exc[k][1:], *rep[k]])
    out["samples"] = samples
    return out


def scenario_reject(p: Probe, args: dict[str, Any]) -> dict[str, Any]:
    """Bad values on a corner and on an ECU channel: each rejected with a reason, nothing changes."""
    corner = p.params("/fl/corner_controller")
    ecu = p.params("/front/axle_ecu")
    names = ["damping.mode", "damping.ceq", "damping.coefficient", "damping.shunt_resistance", "calibration"]
    before = {n: p.get_param(corner, n) for n in names}
    cases = [
        ("damping.ceq", -1.0),
        ("damping.ceq", math.nan),
        ("damping.ceq", "abc"),
        ("damping.ceq", 20),
        ("damping.ceq", 1e6),
        ("damping.coefficient", -5.0),
        ("damping.coefficient", math.inf),
        ("damping.shunt_resistance", 0.0),
        ("damping.mode", "bogus"),
        ("damping.mode", 3),
        ("calibration", "design"),
    ]
    results = []
    for name, value in cases:
        ok, reason = p.set_param(corner, name, value)
        results.append({"target": "corner", "name": name, "value": repr(value), "ok": ok, "reason": reason})
    for name, value in (("fl.damping.ceq", -1.0), ("fr.damping.mode", "bogus"), ("fl.damping.ceq", math.nan)):
        ok, reason = p.set_param(ecu, name, value)
        results.append({"target": "ecu", "name": name, "value": repr(value), "ok": ok, "reason": reason})
    p.spin_for(0.3)
    after = {n: p.get_param(corner, n) for n in names}
    return {"results": results, "before": before, "after": after}


def scenario_ecu_forward(p: Probe, args: dict[str, Any]) -> dict[str, Any]:
    """Set a channel's damping on the ECU; the corner's parameter follows."""
    ecu = p.params("/rear/axle_ecu")
    corner = p.params("/rr/corner_controller")
    before = p.get_param(corner, "damping.ceq")
    ok, reason = p.set_param(ecu, "rr.damping.ceq", float(args["ceq"]))
    p.spin_until(lambda: False, 0.0)
    got = before
    end = time.monotonic() + 10.0
    while time.monotonic() < end:
        got = p.get_param(corner, "damping.ceq")
        if got == float(args["ceq"]):
            break
        p.spin_for(0.1)
    p.set_param(ecu, "rr.damping.ceq", float(before))
    p.spin_for(0.5)
    restored = p.get_param(corner, "damping.ceq")
    return {"ok": ok, "reason": reason, "before": before, "after": got, "restored": restored}


def scenario_ecu_command(p: Probe, args: dict[str, Any]) -> dict[str, Any]:
    """Send idle then enable to a corner through its ECU's ``<corner>.command`` parameter."""
    corner, axle = args["corner"], args["axle"]
    ecu = p.params(f"/{axle}/axle_ecu")
    states = {}
    for name in ("idle", "enable"):
        ok, reason = p.set_param(ecu, f"{corner}.command", name)
        want = 1 if name == "idle" else 2
        got = None
        end = time.monotonic() + 15.0
        while time.monotonic() < end:
            st = p.corner_state(corner, timeout=2.0)
            got = st.control_state.value if st else None
            if got == want:
                break
        states[name] = {"ok": ok, "reason": reason, "state": got}
    bad = p.set_param(ecu, f"{corner}.command", "explode")
    return {"states": states, "bad": list(bad)}


def scenario_commands(p: Probe, args: dict[str, Any]) -> dict[str, Any]:
    corner = args.get("corner", "rr")
    p.params(f"/{corner}/corner_controller")  # waits until the corner is up
    p.wait_sim(0.05)
    stall = args.get("stall_s", 0.0)
    if stall:
        # pause the corner's plant so that no plant step interleaves with the commands
        p.inject(corner, InjectFault.Request.NODE_STALL, stall)
    seq = []
    for code in (1, 3, 2, 2, 3, 1, 9):
        r = p.command(corner, code)
        r["command"] = code
        seq.append(r)
        if not stall:
            p.wait_sim(0.02)
    if stall:
        p.wait_sim(stall + 0.2)
    st = p.corner_state(corner)
    return {"sequence": seq, "final_state": st.control_state.value if st else None}


def scenario_fault(p: Probe, args: dict[str, Any]) -> dict[str, Any]:
    corner = args.get("corner", "rr")
    cid = topics.CORNERS.index(corner)
    p.wait_sim(0.05)
    out: dict[str, Any] = {}
    out["inject"] = p.inject(corner, Fault.OVERCURRENT, args.get("duration", 0.5), 60.0)
    p.spin_until(
        lambda: any(f["code"] == Fault.OVERCURRENT and f["corner"] == cid and f["active"] for f in p.faults), 20
    )
    st = p.corner_state(corner)
    out["state_after_inject"] = st.control_state.value if st else None
    out["flags_after_inject"] = int(st.fault_flags) if st else None
    out["reset_too_early"] = p.command(corner, 3)
    out["enable_in_fault"] = p.command(corner, 1)
    p.wait_sim(args.get("duration", 0.5) + 0.1)
    p.spin_until(lambda: any(f["code"] == Fault.OVERCURRENT and not f["active"] for f in p.faults), 20)
    out["reset"] = p.command(corner, 3)
    out["enable"] = p.command(corner, 1)
    p.wait_sim(0.05)
    st = p.corner_state(corner)
    out["final_state"] = st.control_state.value if st else None
    out["bad_code"] = p.inject(corner, 77, 0.1)
    out["faults"] = [f for f in p.faults if f["corner"] == cid]
    return out


def scenario_watch(p: Probe, args: dict[str, Any]) -> dict[str, Any]:
    """Print LOST/REJOINED lines as NODE_LOST faults for ``corner`` come and go; stop after rejoin."""
    cid = topics.CORNERS.index(args["corner"])
    p.wait_sim(0.5)
    # a loss and rejoin before this (a slow start on a loaded machine) is not the one the test makes
    t_running = p.sim_time
    print("RUNNING", flush=True)
    seen: dict[str, dict[str, Any] | None] = {"lost": None, "rejoined": None}
    failsafe_while_lost: list[bool] = []
    t_lost = -1.0
    end = time.monotonic() + args.get("timeout", 60.0)
    n = 0
    while time.monotonic() < end:
        p.ex.spin_once(timeout_sec=0.05)
        fresh = None  # a loss raised in this batch, reported once the batch is read
        for f in p.faults[n:]:
            if f["code"] == Fault.NODE_LOST and f["corner"] == cid and f["stamp"] >= t_running:
                if f["active"] and seen["lost"] is None and fresh is None:
                    fresh = f
                elif not f["active"] and fresh is not None:
                    fresh = None  # raised and cleared in one batch: a deadline blip, not the kill
                elif not f["active"] and seen["lost"] is not None and seen["rejoined"] is None:
                    seen["rejoined"] = f
                    print("REJOINED", flush=True)
        if fresh is not None:
            seen["lost"] = fresh
            t_lost = p.sim_time
            print("LOST", flush=True)
        n = len(p.faults)
        if seen["lost"] is not None and seen["rejoined"] is None and p.vstate is not None:
            failsafe_while_lost.append(bool(p.vstate.corner_failsafe[cid]))
        if seen["rejoined"] is not None:
            break
    t_rejoin = p.sim_time
    p.wait_sim(0.3)
    return {
        "lost": seen["lost"],
        "rejoined": seen["rejoined"],
        "sim_lost": t_lost,
        "sim_rejoined": t_rejoin,
        "sim_end": p.sim_time,
        "failsafe_while_lost": failsafe_while_lost,
        "failsafe_after": bool(p.vstate.corner_failsafe[cid]) if p.vstate else None,
    }


def main() -> int:
    import faulthandler

    faulthandler.dump_traceback_later(float(__import__("os").environ.get("PROBE_DUMP_S", "1e6")), exit=False)
    scenario = sys.argv[1]
    args = json.loads(sys.argv[2]) if len(sys.argv) > 2 else {}
    rclpy.init()
    p = Probe()
    try:
        result = globals()[f"scenario_{scenario}"](p, args)
        print("RESULT " + json.dumps(result), flush=True)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 1
    finally:
        p.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
