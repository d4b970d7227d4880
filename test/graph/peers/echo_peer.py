"""Graph-test peer: echoes every custom message type and serves both services.

Run as a separate process. Subscribes ``/test/in/<Type>`` and republishes the
message unchanged on ``/test/out/<Type>``; serves ``/test/command``
(CornerCommand) and ``/test/inject_fault`` (InjectFault); publishes one
transient-local VehicleState on ``/test/latched`` at start for late joiners.
Exits 0 on SIGINT/SIGTERM.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from regen_suspension.nodes._runtime import is_shutdown_error
from regen_suspension_msgs import msg as M
from regen_suspension_msgs import srv as S
from test.msgfill import fill

TYPES = (
    "CornerId",
    "ControlState",
    "CornerExcitation",
    "DamperForce",
    "CornerState",
    "AxlePower",
    "VehicleState",
    "Fault",
)
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)


class EchoPeer(Node):
    def __init__(self) -> None:
        super().__init__("echo_peer")
        self._keep: list[Any] = []
        for name in TYPES:
            cls = getattr(M, name)
            pub = self.create_publisher(cls, f"/test/out/{name}", 10)
            self._keep.append(self.create_subscription(cls, f"/test/in/{name}", pub.publish, 10))
            self._keep.append(pub)
        self.create_service(S.CornerCommand, "/test/command", self._command)
        self.create_service(S.InjectFault, "/test/inject_fault", self._inject)
        self._latched = self.create_publisher(M.VehicleState, "/test/latched", LATCHED)
        self._latched.publish(fill(M.VehicleState(), 7))
        self.get_logger().info("echo peer ready")

    def _command(self, req: Any, res: Any) -> Any:
        states = {S.CornerCommand.Request.ENABLE: 2, S.CornerCommand.Request.FORCE_IDLE: 1}
        res.accepted = req.command in (1, 2, 3)
        res.state.value = states.get(req.command, 1)
        res.message = f"command {req.command}"
        return res

    def _inject(self, req: Any, res: Any) -> Any:
        res.accepted = True
        res.message = f"code={req.code} duration={req.duration!r} value={req.value!r}"
        return res


def main() -> int:
    # rclpy's handlers shut the context down on SIGINT/SIGTERM and chain to
    # Python's, so the signal can surface anywhere as KeyboardInterrupt or, inside
    # spin, as ExternalShutdownException (TOOLCHAIN.md): both are the clean path.
    rclpy.init()
    node: EchoPeer | None = None
    executor: SingleThreadedExecutor | None = None
    try:
        node = EchoPeer()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        print("READY", flush=True)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError as exc:
        # the signal can also land between the executor's checks: "context is not valid" (a shutdown, clean)
        if not is_shutdown_error(exc):
            raise
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    print("CLEAN EXIT", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
