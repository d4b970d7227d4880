"""The bag logger's start gate seen from the vehicle's side (test_bag_logger.py).

Usage: gate_probe.py --state-after S --until S

Publishes /clock and the road vehicle's ClockRecords (/road_vehicle/_clock_record) from the start, as a
road vehicle waiting for its first step does, and /fl/state only from ``--state-after`` seconds on; prints
one JSON line: when the logger subscribed to the records (``records_subscribed_s``, None if not by
``--until``) and when the state publisher was created (``state_publisher_s``), in seconds from the start.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))

import rclpy
from rosgraph_msgs.msg import Clock

from regen_suspension import topics as T
from regen_suspension_msgs.msg import ClockRecord, CornerState


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--state-after", type=float, required=True)
    ap.add_argument("--until", type=float, required=True)
    opts = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node("gate_probe")
    node.create_publisher(Clock, T.CLOCK, 10)
    records = node.create_publisher(ClockRecord, f"/{T.CLOCK_RECORD_BY_VEHICLE}", 10)
    t0 = time.monotonic()
    state_s = subscribed_s = None
    while time.monotonic() - t0 < opts.until:
        rclpy.spin_once(node, timeout_sec=0.005)
        now = time.monotonic() - t0
        if state_s is None and now >= opts.state_after:
            node.create_publisher(CornerState, T.corner_topic("fl", T.CORNER_STATE), 10)
            state_s = now
        if subscribed_s is None and records.get_subscription_count() > 0:
            subscribed_s = now
        if subscribed_s is not None and state_s is not None:
            break
    print(json.dumps({"records_subscribed_s": subscribed_s, "state_publisher_s": state_s}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
