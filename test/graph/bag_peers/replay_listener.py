"""Subscribe raw to topics and print their DDS receive times as JSON (replay timing tests).

Usage: replay_listener.py COUNT TOPIC=pkg/msg/Type ...
Exits after COUNT messages, 1.5 s without a message once some arrived (with env REPLAY_LISTENER_QUIET_TOPIC:
without a message of that topic once one arrived), or 30 s. For each topic it also
prints the messages' CDR as hex under "<topic>#data".
"""

from __future__ import annotations

import importlib
import json
import os
import sys
import time
from typing import Any

import rclpy
from rclpy.executors import SingleThreadedExecutor


def main() -> int:
    want = int(sys.argv[1])
    quiet_topic = os.environ.get("REPLAY_LISTENER_QUIET_TOPIC")
    rclpy.init()
    node = rclpy.create_node("replay_listener")
    got: dict[str, list[Any]] = {}
    total = [0]
    last = [0.0]
    subs = []
    for spec in sys.argv[2:]:
        topic, typename = spec.split("=")
        pkg, kind, name = typename.split("/")
        cls = getattr(importlib.import_module(f"{pkg}.{kind}"), name)
        got[topic] = []

        def cb(msg: bytes, info: dict, topic: str = topic) -> None:
            if quiet_topic is None or topic == quiet_topic:
                last[0] = time.monotonic()
            got[topic].append(int(info["received_timestamp"]))
            got.setdefault(topic + "#source", []).append(int(info["source_timestamp"]))
            got.setdefault(topic + "#data", []).append(msg.hex())
            total[0] += 1

        subs.append(node.create_subscription(cls, topic, cb, 100, raw=True))
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    print("READY", flush=True)
    end = time.monotonic() + 30
    while total[0] < want and time.monotonic() < end and rclpy.ok():
        ex.spin_once(timeout_sec=0.05)
        if last[0] and time.monotonic() - last[0] > 1.5:
            break
    print(json.dumps(got), flush=True)
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
