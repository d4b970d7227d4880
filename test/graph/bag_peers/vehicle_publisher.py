"""Publish every vehicle topic of ARCHITECTURE.md at its default rate (a stand-in bring-up).

Usage: vehicle_publisher.py STEPS [--dt 0.002] [--fast] [--wait-subscribers]

Per vehicle step: /clock, 4 excitations, 4 damper forces; every 5th step the 4
corner states and /vehicle/state (100 Hz at dt = 2 ms); every 10th step the two
axle powers (50 Hz); every 50th /vehicle/battery (10 Hz); every 500th
/diagnostics (1 Hz); a fault raised and cleared. With --wait-subscribers it
waits until every topic has a subscriber (the bag logger) before publishing.
Prints READY, then one JSON line with the number of messages per topic.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import BatteryState

from regen_suspension import topics as T
from regen_suspension_msgs.msg import AxlePower, CornerExcitation, CornerState, DamperForce, Fault, VehicleState
from test.msgfill import fill


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("steps", type=int)
    ap.add_argument("--dt", type=float, default=0.002)
    ap.add_argument("--fast", action="store_true", help="as fast as possible (no wall-clock pacing)")
    ap.add_argument("--wait-subscribers", action="store_true")
    ap.add_argument("--subscribers", type=int, default=1, help="with --wait-subscribers: how many per topic")
    a = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node("vehicle_publisher")
    pubs = {}

    def pub(topic: str, kind: type) -> None:
        pubs[topic] = (node.create_publisher(kind, topic, 10), kind)

    pub(T.CLOCK, Clock)
    for c in T.CORNERS:
        pub(T.corner_topic(c, T.EXCITATION), CornerExcitation)
        pub(T.corner_topic(c, T.DAMPER_FORCE), DamperForce)
        pub(T.corner_topic(c, T.CORNER_STATE), CornerState)
    for ax in T.AXLES:
        pub(f"/{ax}/{T.AXLE_POWER}", AxlePower)
    pub(T.FAULTS, Fault)
    pub(T.DIAGNOSTICS, DiagnosticArray)
    pub(T.VEHICLE_STATE, VehicleState)
    pub(T.VEHICLE_BATTERY, BatteryState)
    msgs = {t: fill(k(), 1 + 100 * i) for i, (t, (_, k)) in enumerate(pubs.items())}
    diag = DiagnosticArray(status=[DiagnosticStatus(name="x", message="ok", values=[KeyValue(key="k", value="v")])])
    msgs[T.DIAGNOSTICS] = diag
    print("READY", flush=True)
    if a.wait_subscribers:
        end = time.monotonic() + 30
        while time.monotonic() < end and any(p.get_subscription_count() < a.subscribers for p, _ in pubs.values()):
            time.sleep(0.02)
        time.sleep(0.3)
    print("PUBLISHING", flush=True)
    counts = dict.fromkeys(pubs, 0)

    def send(topic: str, k: int) -> None:
        m = msgs[topic]
        if hasattr(m, "step"):
            m.step = k
        if hasattr(m, "header"):
            m.header.stamp.sec = int(k * a.dt)
            m.header.stamp.nanosec = int((k * a.dt % 1.0) * 1e9)
        pubs[topic][0].publish(m)
        counts[topic] += 1

    t0 = time.monotonic()
    for k in range(a.steps):
        if not a.fast:
            delay = t0 + k * a.dt - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        clock = msgs[T.CLOCK]
        clock.clock.sec = int(k * a.dt)
        clock.clock.nanosec = int((k * a.dt % 1.0) * 1e9)
        send(T.CLOCK, k)
        for c in T.CORNERS:
            send(T.corner_topic(c, T.EXCITATION), k)
        for c in T.CORNERS:
            send(T.corner_topic(c, T.DAMPER_FORCE), k)
        if k % 5 == 0:
            for c in T.CORNERS:
                send(T.corner_topic(c, T.CORNER_STATE), k)
            send(T.VEHICLE_STATE, k)
        if k % 10 == 0:
            for ax in T.AXLES:
                send(f"/{ax}/{T.AXLE_POWER}", k)
        if k % 50 == 0:
            send(T.VEHICLE_BATTERY, k)
        if k % 500 == 0:
            send(T.DIAGNOSTICS, k)
        if k in (a.steps // 3, 2 * a.steps // 3):
            msgs[T.FAULTS].active = k == a.steps // 3
            send(T.FAULTS, k)
    elapsed = time.monotonic() - t0
    time.sleep(0.5)  # let reliable delivery finish before the writers go away
    print(json.dumps({"counts": counts, "elapsed_s": elapsed}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
