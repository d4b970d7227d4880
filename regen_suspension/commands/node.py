"""``regen-suspension node list|info`` (the ``ros2 node`` of this repo), on any ROS 2 graph."""

from __future__ import annotations

import argparse

from regen_suspension.commands.args import positive_float

__all__ = ["format_node_info", "register", "run"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "node",
        help="nodes of the graph: list, info NODE (publishers, subscribers, services, actions; like ros2 node)",
        description="Nodes of any ROS 2 graph on this ROS_DOMAIN_ID (like ros2 node). NODE is a full name "
        "(/fl/corner_controller), a vehicle label (fl, front, road_vehicle) or a bare node name (talker).",
    )
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True, parser_class=type(p))
    q = verbs.add_parser("list", help="fully qualified node names", description="Node names on the graph, sorted.")
    q.add_argument("-a", "--all", action="store_true", help="also hidden nodes (names starting with _)")
    q.add_argument("-c", "--count-nodes", action="store_true", help="only print the number of nodes")
    q.add_argument(
        "--spin-time",
        type=positive_float,
        default=5.0,
        metavar="S",
        help="longest wait for discovery to settle (no change for 1.5 s; an empty graph is waited out) [s] (default 5)",
    )
    q.set_defaults(func=run_list)
    q = verbs.add_parser(
        "info",
        help="publishers, subscribers, services and actions of a node",
        description="Subscribers, publishers, service servers and clients, action servers and clients of NODE.",
    )
    q.add_argument("node", metavar="NODE")
    q.add_argument(
        "--timeout", type=positive_float, default=5.0, metavar="S", help="wait for the node this long [s] (default 5)"
    )
    q.set_defaults(func=run_info)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:  # pragma: no cover - argparse requires a verb
    return 2


def run_list(args: argparse.Namespace) -> int:
    from regen_suspension.commands._graph import CLI_NODE_PREFIX, graph_nodes, settle, temporary_node

    with temporary_node(CLI_NODE_PREFIX) as node:
        # nothing found is no answer yet: an empty graph is reported only after --spin-time
        names = settle(
            lambda: graph_nodes(node, include_hidden=args.all),
            args.spin_time,
            quiet_s=1.5,
            min_s=2.0,
            empty_settles=False,
        )
    if args.count_nodes:
        print(len(names))
        return 0
    for n in names:
        print(n)
    return 0


def format_node_info(fqn: str, sections: list[tuple[str, list[tuple[str, list[str]]]]]) -> str:
    """``ros2 node info`` text: the name, then each section's ``name: type`` lines, indented."""
    lines = [fqn]
    for title, items in sections:
        lines.append(f"  {title}:")
        for name, types in sorted(items):
            lines.append(f"    {name}: {', '.join(types)}")
    return "\n".join(lines)


def run_info(args: argparse.Namespace) -> int:
    from rclpy.action import get_action_client_names_and_types_by_node, get_action_server_names_and_types_by_node

    from regen_suspension.commands._graph import (
        CLI_NODE_PREFIX,
        resolve_graph_node,
        settle,
        split_fqn,
        temporary_node,
    )

    with temporary_node(CLI_NODE_PREFIX) as node:
        fqn = resolve_graph_node(node, args.node, args.timeout)
        name, ns = split_fqn(fqn)

        def snapshot() -> list[tuple[str, list[tuple[str, list[str]]]]]:
            def clean(items: list[tuple[str, list[str]]]) -> list[tuple[str, list[str]]]:
                return [(n, list(t)) for n, t in items]

            return [
                ("Subscribers", clean(node.get_subscriber_names_and_types_by_node(name, ns))),
                ("Publishers", clean(node.get_publisher_names_and_types_by_node(name, ns))),
                ("Service Servers", clean(node.get_service_names_and_types_by_node(name, ns))),
                ("Service Clients", clean(node.get_client_names_and_types_by_node(name, ns))),
                ("Action Servers", clean(get_action_server_names_and_types_by_node(node, name, ns))),
                ("Action Clients", clean(get_action_client_names_and_types_by_node(node, name, ns))),
            ]

        # endpoints are discovered after the participant: wait until the answer is stable
        sections = settle(snapshot, max(args.timeout, 3.0), quiet_s=1.5, min_s=2.0)
    print(format_node_info(fqn, sections))
    return 0
