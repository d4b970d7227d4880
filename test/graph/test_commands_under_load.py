"""Commands on a running vehicle: 40 concurrent CornerCommand calls all answered; the ECU forwards without deadlock.

Issue 10, item 12: 40 concurrent CornerCommand calls to a corner of a running
vehicle got 16 answers within 20 s. Measured here: 40 calls from one client got 10
answers (the service kept rclpy's default 10 requests, the rest were overwritten
before the busy executor took them); 40 clients with rclpy's default reply queue
got 24-31 (each client receives every reply on the service's reply topic and its
queue of 10 overflows). Both queues are deep now (``service_qos``). And a
forwarded ``fl.command`` through the ECU must come back with the corner's verdict
even when the ECU and the corner share one executor (``up --single-process``): the
ECU's answer is sent when the corner's arrives, it never waits in a callback. Then a
NODE_STALL of fl: the in-process lockstep's step waits for its deadline, fl gets fail-safe
damping while it stalls and rejoins.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from test.conftest import Processes

CLI = str(Path(sys.executable).parent / "regen-suspension")
pytestmark = [pytest.mark.graph, pytest.mark.slow]  # ~30 s: a vehicle (or two nodes) brought up

N_CALLS = 40

# Every call sent before any answer is read: 40 from one client, then one each from 40 clients made as
# the project's tools make theirs (service_qos: with rclpy's default reply queue of 10 a client loses
# replies, because every client of a service receives every reply on the service's reply topic).
_CALLER = r"""
import json, sys, time
import rclpy
from regen_suspension.nodes._runtime import service_qos
from regen_suspension_msgs.srv import CornerCommand
n = int(sys.argv[1])
rclpy.init()
node = rclpy.create_node("command_storm")
one = node.create_client(CornerCommand, "/fl/command", qos_profile=service_qos())
many = [node.create_client(CornerCommand, "/fl/command", qos_profile=service_qos()) for _ in range(n)]
for c in (one, *many):
    assert c.wait_for_service(timeout_sec=30.0)
out = {}
for label, clients in (("one_client", [one] * n), ("many_clients", many)):
    t0 = time.monotonic()
    futures = [c.call_async(CornerCommand.Request(command=CornerCommand.Request.ENABLE)) for c in clients]
    while time.monotonic() - t0 < 20.0 and not all(f.done() for f in futures):
        rclpy.spin_once(node, timeout_sec=0.05)
    done = [f.result() for f in futures if f.done()]
    out[label] = {"answered": len(done), "seconds": round(time.monotonic() - t0, 3),
                  "messages": sorted({r.message for r in done}), "accepted": sum(r.accepted for r in done)}
print(json.dumps(out))
node.destroy_node()
rclpy.shutdown()
"""


def _cli(procs: Processes, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([CLI, *args], env=procs.env, capture_output=True, text=True, timeout=60)


def test_concurrent_commands_and_forwarded_verdicts_on_a_running_vehicle(procs: Processes, tmp_path: Path) -> None:
    domain = procs.env["ROS_DOMAIN_ID"]  # this test's claimed domain
    summary = tmp_path / "up.json"
    up = procs.start(
        [CLI, "up", "--single-process", "--duration", "3600", "--domain-id", domain, "--quiet", "--json", str(summary)]
    )
    end = time.monotonic() + 60
    r = _cli(procs, "param", "get", "fl", "damping.ceq")
    while r.returncode != 0 and time.monotonic() < end:
        time.sleep(0.5)
        r = _cli(procs, "param", "get", "fl", "damping.ceq")
    assert r.returncode == 0, (r.stdout, r.stderr)
    time.sleep(2.0)  # the run is under way (corners EXECUTING)

    storm = subprocess.run(
        [sys.executable, "-c", _CALLER, str(N_CALLS)], env=procs.env, capture_output=True, text=True, timeout=90
    )
    assert storm.returncode == 0, storm.stderr[-2000:]
    out = json.loads(storm.stdout.strip().splitlines()[-1])
    for res in out.values():
        assert res["answered"] == N_CALLS, out  # every call answered (was 10-16 of 40)
        assert res["accepted"] == 0 and any("EXECUTING" in m for m in res["messages"]), out  # enable while EXECUTING

    # through the ECU, on the same executor as the corner: the corner's verdict, not a timeout
    t0 = time.monotonic()
    wrong = _cli(procs, "param", "set", "front", "fl.command", "enable")
    took = time.monotonic() - t0
    assert wrong.returncode == 1 and "rejected enable" in wrong.stderr, (wrong.stdout, wrong.stderr)
    assert "no answer" not in wrong.stderr and took < 20.0, (took, wrong.stderr)
    ok = _cli(procs, "param", "set", "front", "fl.damping.ceq", "21.5")
    assert ok.returncode == 0, (ok.stdout, ok.stderr)
    assert "21.5" in _cli(procs, "param", "get", "fl", "damping.ceq").stdout

    # a stalled corner (NODE_STALL: no replies for 0.5 s of sim) in the in-process lockstep's slices:
    # the step waits for its deadline, the corner gets fail-safe damping while it stalls and rejoins
    stall = _cli(procs, "command", "fl", "inject", "node_stall", "--duration", "0.5")
    assert stall.returncode == 0, (stall.stdout, stall.stderr)
    time.sleep(3.0)
    up.send_signal(signal.SIGINT)
    up.communicate(timeout=60)
    s = json.loads(summary.read_text())
    fs = s["failsafe_steps"]
    assert 245 <= fs[0] <= 256 and fs[1:] == [0, 0, 0], fs  # 0.5 s / 2 ms = 250 steps while stalled, then back
    assert s["extra"]["deadline_misses"] >= 1 and s["extra"]["node_lost_events"] >= 1, s["extra"]
    assert s["extra"]["clean_shutdown"] and s["steps"] > fs[0] + 1000, s["steps"]
