"""Graph-test client: sends every custom message type and calls both services.

Run as a separate process next to ``echo_peer.py``. Prints one JSON object with
the outcome of each check on stdout and exits 0 (the test judges the JSON).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from regen_suspension_msgs import msg as M
from regen_suspension_msgs import srv as S
from test.graph.peers.echo_peer import TYPES
from test.msgfill import fill


def spin_until(node: Node, cond: Any, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        rclpy.spin_once(node, timeout_sec=0.02)
    return bool(cond())


def main() -> int:
    rclpy.init()
    node = Node("roundtrip_client")
    out: dict[str, Any] = {"messages": {}, "services": {}}
    got: dict[str, Any] = {}
    pubs = {}
    for name in TYPES:
        cls = getattr(M, name)
        pubs[name] = node.create_publisher(cls, f"/test/in/{name}", 10)
        node.create_subscription(cls, f"/test/out/{name}", lambda m, n=name: got.__setitem__(n, m), 10)
    # Wait until the peer's subscriptions and publishers have matched ours.
    matched = spin_until(
        node,
        lambda: (
            all(p.get_subscription_count() > 0 for p in pubs.values())
            and all(node.count_publishers(f"/test/out/{n}") > 0 for n in TYPES)
        ),
        10.0,
    )
    out["matched"] = matched
    sent = {}
    for i, name in enumerate(TYPES):
        sent[name] = fill(getattr(M, name)(), 100 * (i + 1))
        pubs[name].publish(sent[name])
    spin_until(node, lambda: len(got) == len(TYPES), 10.0)
    for name in TYPES:
        out["messages"][name] = {"received": name in got, "equal": name in got and got[name] == sent[name]}

    for srv_name, cls, req in (
        ("/test/command", S.CornerCommand, S.CornerCommand.Request(command=S.CornerCommand.Request.ENABLE)),
        (
            "/test/inject_fault",
            S.InjectFault,
            S.InjectFault.Request(code=M.Fault.OVERCURRENT, duration=0.5, value=55.5),
        ),
    ):
        client = node.create_client(cls, srv_name)
        ready = client.wait_for_service(timeout_sec=10.0)
        res = None
        if ready:
            fut = client.call_async(req)
            spin_until(node, fut.done, 10.0)
            r = fut.result()
            if r is not None:
                res = {
                    k: (v.value if hasattr(v, "value") else v)
                    for k, v in ((f, getattr(r, f)) for f in r.get_fields_and_field_types())
                }
        out["services"][srv_name] = {"ready": ready, "response": res}

    # Late subscriber: the peer published once, long before this subscription exists.
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)
    late: list[Any] = []
    node.create_subscription(M.VehicleState, "/test/latched", late.append, latched)
    spin_until(node, lambda: bool(late), 10.0)
    out["late_subscriber"] = {"received": bool(late), "equal": bool(late) and late[0] == fill(M.VehicleState(), 7)}
    node.destroy_node()
    rclpy.shutdown()
    print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
