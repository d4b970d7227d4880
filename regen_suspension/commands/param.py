"""``regen-suspension param list|get|set|describe NODE [NAME] [VALUE]`` (the ``ros2 param`` of this repo).

Talks to the standard parameter services of a running node; ``ROS_DOMAIN_ID``
must be the one the vehicle runs on (``regen-suspension up`` prints it).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

__all__ = ["parse_value", "register", "run"]

_TYPE_NAMES = {
    0: "not set",
    1: "bool",
    2: "integer",
    3: "double",
    4: "string",
    5: "byte array",
    6: "bool array",
    7: "integer array",
    8: "double array",
    9: "string array",
}


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "param",
        help="list/get/set/describe node parameters (like ros2 param), e.g. param set fl damping.ceq 30.0",
        description="List, get, set or describe parameters of a running node through its standard parameter "
        "services. NODE is a fully qualified name (/fl/corner_controller) or a short one (fl, front, "
        "road_vehicle). VALUE is parsed as YAML (30.0, 30, true, constant_ceq); an integer for a double "
        "parameter is converted. Needs the vehicle's ROS_DOMAIN_ID in the environment.",
    )
    p.add_argument("action", choices=("list", "get", "set", "describe"))
    p.add_argument("node", metavar="NODE")
    p.add_argument("name", nargs="?", metavar="NAME")
    p.add_argument("value", nargs="?", metavar="VALUE")
    p.add_argument("--timeout", type=float, default=5.0, metavar="S", help="wait for the node this long (default 5)")
    p.set_defaults(func=run)


def parse_value(text: str) -> Any:
    """A parameter value from the command line (YAML scalar or list)."""
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def _value_of(pv: Any) -> Any:
    from rclpy.parameter import parameter_value_to_python

    return parameter_value_to_python(pv)


def run(args: argparse.Namespace) -> int:
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    from regen_suspension.commands._graph import resolve_node, temporary_node, wait_future, wait_ready
    from regen_suspension.errors import UserError

    fqn = resolve_node(args.node)
    if args.action in ("get", "set", "describe") and not args.name:
        raise UserError(f"param {args.action}: NAME is required")
    if args.action == "set" and args.value is None:
        raise UserError("param set: VALUE is required")
    with temporary_node("regen_param") as node:
        client = AsyncParameterClient(node, fqn)
        wait_ready(node, client.services_are_ready, args.timeout, f"parameter services of {fqn}")
        if args.action == "list":
            res = wait_future(node, client.list_parameters(), args.timeout, "list_parameters")
            for name in sorted(res.result.names):
                print(name)
            return 0
        if args.action == "get":
            res = wait_future(node, client.get_parameters([args.name]), args.timeout, "get_parameters")
            types = wait_future(node, client.get_parameter_types([args.name]), args.timeout, "get_parameter_types")
            if not res.values or types.types[0] == 0:
                raise UserError(f"{fqn} has no parameter {args.name!r}")
            print(f"{args.name}: {_value_of(res.values[0])!r} ({_TYPE_NAMES.get(types.types[0], '?')})")
            return 0
        if args.action == "describe":
            res = wait_future(node, client.describe_parameters([args.name]), args.timeout, "describe_parameters")
            types = wait_future(node, client.get_parameter_types([args.name]), args.timeout, "get_parameter_types")
            if not res.descriptors or types.types[0] == 0:
                raise UserError(f"{fqn} has no parameter {args.name!r}")
            d = res.descriptors[0]
            print(f"Parameter name: {args.name}")
            print(f"  Type: {_TYPE_NAMES.get(d.type, '?')}")
            print(f"  Description: {d.description}")
            if d.additional_constraints:
                print(f"  Constraints: {d.additional_constraints}")
            for r in d.floating_point_range:
                print(f"  Range: {r.from_value:g} .. {r.to_value:g}")
            for r in d.integer_range:
                print(f"  Range: {r.from_value} .. {r.to_value}")
            print(f"  Read only: {d.read_only}")
            return 0
        value = parse_value(args.value)
        types = wait_future(node, client.get_parameter_types([args.name]), args.timeout, "get_parameter_types")
        if types.types and types.types[0] == 3 and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if types.types and types.types[0] == 4 and not isinstance(value, str):
            value = args.value
        res = wait_future(node, client.set_parameters([Parameter(args.name, value=value)]), args.timeout, "set")
        r = res.results[0]
        if r.successful:
            print("Set parameter successful")
            return 0
        print(f"Setting parameter failed: {r.reason}", file=sys.stderr)
        return 1
