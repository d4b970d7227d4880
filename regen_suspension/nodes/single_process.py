"""Every node of the vehicle in one process on one EventsExecutor (``regen-suspension up --single-process``).

The nodes are the same classes the separate processes run, created from the
node table of :mod:`regen_suspension.bringup` with their namespaces; parameter
files given with ``--ros-args --params-file`` apply by node name as they do for
separate processes. The lockstep runs in-process: the road_vehicle hands each
step's excitation values to the four corner nodes by direct calls and takes their
replies back (``RoadVehicleNode.use_local_corners``, ``CornerControllerNode.lockstep_values``),
one executor task per slice of up to 16 steps or 2 ms of wall time; excitation and
damper_force are still published on their topics (as CDR) while anyone subscribes. The axle ECUs take their corners' states the same way
(``AxleEcuNode.use_local_states``; ``state`` is still published for anyone else).
Everything else (power, battery, faults, diagnostics, services, parameters)
travels over DDS as between processes. No
node subscribes to ``/clock``: the corners and ECUs take sim time from the
lockstep messages (``_runtime.drop_clock_subscription``).
"""

from __future__ import annotations

import argparse
import importlib
import sys

import rclpy
from rclpy.node import Node

from regen_suspension.bringup import vehicle_nodes
from regen_suspension.errors import UserError
from regen_suspension.nodes._runtime import init_ros, spin_nodes

__all__ = ["main"]

_CLASSES = {
    "corner_controller": "CornerControllerNode",
    "axle_ecu": "AxleEcuNode",
    "road_vehicle": "RoadVehicleNode",
    "bag_logger": "BagLoggerNode",
}


def main(args: list[str] | None = None) -> int:
    """Run all vehicle nodes in this process until SIGINT/SIGTERM (``--bag`` adds the bag logger)."""
    argv = sys.argv if args is None else args
    init_ros(argv)
    own = rclpy.utilities.remove_ros_args(argv)[1:]
    parser = argparse.ArgumentParser(prog="single_process")
    parser.add_argument("--bag", action="store_true")
    parser.add_argument("--namespace", default="", help="the vehicle's namespace prefix (up --namespace)")
    opts = parser.parse_args(own)
    nodes: list[Node] = []
    try:
        for spec in vehicle_nodes(bag=opts.bag, prefix=opts.namespace):
            cls = getattr(importlib.import_module(spec.module), _CLASSES[spec.name])
            nodes.append(cls(namespace=spec.full_namespace) if spec.full_namespace else cls())
    except UserError as exc:
        print(f"single_process: error: {exc}", file=sys.stderr)
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
        return 2
    _link_lockstep(nodes)
    spin_nodes(nodes)
    return 0


def _link_lockstep(nodes: list[Node]) -> None:
    """Connect the road_vehicle to the corner nodes of this process (in-process lockstep)."""
    vehicle = next((n for n in nodes if hasattr(n, "use_local_corners")), None)
    corners = sorted((n for n in nodes if hasattr(n, "lockstep")), key=lambda n: int(getattr(n, "corner_id", 0)))
    if vehicle is not None and len(corners) == 4:
        vehicle.use_local_corners(corners)
    # the axle ECUs read their corners' states (100 Hz) by direct calls too
    by_name = {str(getattr(c, "corner_name", "")): c for c in corners}
    for ecu in (n for n in nodes if hasattr(n, "use_local_states")):
        readers = ecu.use_local_states()
        for name, reader in readers.items():
            by_name[name].add_local_state_reader(reader)


if __name__ == "__main__":  # pragma: no cover
    from regen_suspension.nodes._runtime import exit_process

    exit_process(main())  # without the interpreter's slow finalisation (up starts the nodes so)
