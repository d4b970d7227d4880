"""``regen-suspension run NODE [--ros-args ...]``: start one node (the ``ros2 run`` of this repo)."""

from __future__ import annotations

import argparse
import importlib

__all__ = ["NODES", "register", "run"]

# executable -> module with main(); the node table plus the one-process bring-up.
NODES: dict[str, str] = {
    "corner_controller": "regen_suspension.nodes.corner_controller",
    "axle_ecu": "regen_suspension.nodes.axle_ecu",
    "road_vehicle": "regen_suspension.nodes.road_vehicle",
    "bag_logger": "regen_suspension.nodes.bag_logger",
    "dashboard": "regen_suspension.nodes.dashboard",
    "single_process": "regen_suspension.nodes.single_process",
}


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "run",
        help="run one node: run corner_controller --ros-args -r __ns:=/fl (like ros2 run)",
        description="Run one node of regen_suspension in this process, as 'ros2 run regen_suspension NODE' "
        "does on a ROS install. Everything after NODE is passed to the node (--ros-args -r __ns:=/fl "
        "--params-file config/nodes.yaml -p damping.ceq:=30.0 ...). Stops on Ctrl-C/SIGTERM.",
    )
    p.add_argument("node", choices=sorted(NODES), metavar="NODE", help=f"one of: {', '.join(sorted(NODES))}")
    p.add_argument("node_args", nargs=argparse.REMAINDER, help="arguments for the node (--ros-args ...)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    module = importlib.import_module(NODES[args.node])
    return int(module.main([args.node, *args.node_args]) or 0)
