"""Put on PYTHONPATH of an ``up`` (test_up_failures.py): the front axle ECU's ``destroy_node`` hangs in a
C call that holds the GIL, as rcl's node destruction was seen to (docs/performance.md, change 21)."""

from __future__ import annotations

import sys


def _patch() -> None:
    with open("/proc/self/cmdline", "rb") as f:
        cmd = f.read().replace(b"\0", b" ").decode()
    # an ECU started with python -m, or the fork server up forks its nodes from (they inherit the patch;
    # only the front ECU's destroy_node hangs)
    if "regen_suspension.nodes.axle_ecu" not in cmd and "regen_suspension.nodes._forkserver" not in cmd:
        return
    import ctypes

    import rclpy.node

    destroy = rclpy.node.Node.destroy_node

    def hang(self: rclpy.node.Node) -> None:
        if self.get_namespace() == "/front":
            ctypes.PyDLL(None).sleep(60)  # never returns in time; the GIL held
        destroy(self)

    rclpy.node.Node.destroy_node = hang


try:
    _patch()
except Exception as exc:  # a broken test helper must say so, not hide in a node's log
    print(f"hung_teardown/sitecustomize: {exc}", file=sys.stderr)
