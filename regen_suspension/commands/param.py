"""``regen-suspension param list|get|set|describe|dump|load NODE ...`` (the ``ros2 param`` of this repo).

Talks to the standard parameter services of a running node; ``ROS_DOMAIN_ID``
must be the one the vehicle runs on (``regen-suspension up`` prints it).
``dump`` writes the ``ros__parameters`` YAML of a node (nested by the dots of the
names, as ``ros2 param dump``); ``load`` sets the values of a parameter file's
sections that apply to the node (``/**``, ``/**/name``, the full name, in file
order), skipping values that are already in force.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

__all__ = ["dump_document", "load_values", "parse_value", "register", "run"]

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
        help="list/get/set/describe/dump/load node parameters (like ros2 param), e.g. param set fl damping.ceq 30.0",
        description="List, get, set or describe parameters of a running node through its standard parameter "
        "services; 'dump NODE [--output FILE]' writes them as a ros__parameters YAML, 'load NODE FILE' sets "
        "those of a parameter file (its sections for the node: /**, /**/NAME, the full name; values already "
        "in force are skipped, read-only ones reported). NODE is a fully qualified name (/fl/corner_controller) "
        "or a short one (fl, front, road_vehicle). VALUE is parsed as YAML (30.0, 30, true, constant_ceq); an "
        "integer for a double parameter is converted. Needs the vehicle's ROS_DOMAIN_ID in the environment.",
    )
    p.add_argument("action", choices=("list", "get", "set", "describe", "dump", "load"))
    p.add_argument("node", metavar="NODE")
    p.add_argument("name", nargs="?", metavar="NAME|FILE", help="parameter name (get, set, describe) or file (load)")
    p.add_argument("value", nargs="?", metavar="VALUE")
    p.add_argument("--output", "-o", default=None, metavar="FILE", help="dump: write the YAML here (default stdout)")
    p.add_argument("--timeout", type=float, default=5.0, metavar="S", help="wait for the node this long (default 5)")
    p.set_defaults(func=run)


def parse_value(text: str) -> Any:
    """A parameter value from the command line, as ``ros2 param set`` reads it.

    Decimal integers are integers, anything Python reads as a float is a double
    (``2.5e3`` too, which YAML 1.1 would leave a string), ``true``/``false`` are
    booleans, ``[...]`` is a YAML list; everything else is a string (``0x10`` stays
    the text ``"0x10"``, it is not silently taken as 16).
    """
    import re

    import yaml

    t = text.strip()
    if re.fullmatch(r"[+-]?\d+", t):
        return int(t)
    if re.fullmatch(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|[+-]?(inf|nan|infinity)", t, flags=re.IGNORECASE):
        return float(t)
    if t.lower() in ("true", "false"):
        return t.lower() == "true"
    if t.startswith("["):
        try:
            value = yaml.safe_load(t)
        except yaml.YAMLError:
            return text
        return value
    return text


def _value_of(pv: Any) -> Any:
    from rclpy.parameter import parameter_value_to_python

    return parameter_value_to_python(pv)


def run(args: argparse.Namespace) -> int:
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    from regen_suspension.commands._graph import (
        CLI_NODE_PREFIX,
        ask,
        resolve_node,
        temporary_node,
        wait_future,
        wait_ready,
    )
    from regen_suspension.errors import UserError

    fqn = resolve_node(args.node)
    if args.action == "load" and not args.name:
        raise UserError("param load: FILE is required")
    if args.action == "dump" and args.name:
        raise UserError(f"param dump: unexpected argument {args.name!r} (write to a file with --output FILE)")
    if args.output is not None and args.action != "dump":
        raise UserError("--output: only for param dump")
    load_plan = load_values(args.name, fqn) if args.action == "load" else None
    if args.output is not None:
        from regen_suspension.commands.args import check_output_file

        check_output_file(args.output, "--output")
    if args.action in ("get", "set", "describe") and not args.name:
        raise UserError(f"param {args.action}: NAME is required")
    if args.action == "set" and args.value is None:
        raise UserError("param set: VALUE is required")
    with temporary_node(f"{CLI_NODE_PREFIX}_param") as node:
        client = AsyncParameterClient(node, fqn)
        wait_ready(node, client.services_are_ready, args.timeout, f"parameter services of {fqn}")
        if args.action == "dump":
            return _dump(node, client, fqn, args)
        if load_plan is not None:
            return _load(node, client, fqn, load_plan, args)
        if args.action == "list":
            res = ask(node, client.list_parameters, args.timeout, "list_parameters")
            for name in sorted(res.result.names):
                print(name)
            return 0
        if args.action == "get":
            res = ask(node, lambda: client.get_parameters([args.name]), args.timeout, "get_parameters")
            types = ask(node, lambda: client.get_parameter_types([args.name]), args.timeout, "get_parameter_types")
            if not res.values or types.types[0] == 0:
                raise UserError(f"{fqn} has no parameter {args.name!r}")
            print(f"{args.name}: {_value_of(res.values[0])!r} ({_TYPE_NAMES.get(types.types[0], '?')})")
            return 0
        if args.action == "describe":
            res = ask(node, lambda: client.describe_parameters([args.name]), args.timeout, "describe_parameters")
            types = ask(node, lambda: client.get_parameter_types([args.name]), args.timeout, "get_parameter_types")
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
        types = ask(node, lambda: client.get_parameter_types([args.name]), args.timeout, "get_parameter_types")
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


def _current(node: Any, client: Any, names: list[str], timeout_s: float) -> tuple[list[Any], list[int]]:
    """Values (Python) and type codes of ``names`` (type 0 = not declared)."""
    from regen_suspension.commands._graph import ask

    if not names:
        return [], []
    res = ask(node, lambda: client.get_parameters(names), timeout_s, "get_parameters")
    types = ask(node, lambda: client.get_parameter_types(names), timeout_s, "get_parameter_types")
    return [_value_of(v) for v in res.values], list(types.types)


def _plain(value: Any) -> Any:
    """A parameter value as YAML can write it (arrays as lists)."""
    if isinstance(value, (list, tuple)) or type(value).__name__ == "array" or hasattr(value, "tolist"):
        return [_plain(v) for v in (value.tolist() if hasattr(value, "tolist") else value)]
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    return value


def dump_document(fqn: str, values: dict[str, Any]) -> str:
    """The ``ros2 param dump`` YAML of one node: ``{fqn: {ros__parameters: nested values}}``."""
    import yaml

    from regen_suspension.commands._graph import nest_parameters

    doc = {fqn: {"ros__parameters": nest_parameters({k: _plain(v) for k, v in values.items()})}}
    return str(yaml.safe_dump(doc, sort_keys=False, default_flow_style=False, width=10**6))


def _dump(node: Any, client: Any, fqn: str, args: argparse.Namespace) -> int:
    from regen_suspension.commands._graph import ask

    res = ask(node, client.list_parameters, args.timeout, "list_parameters")
    names = sorted(res.result.names)
    values, _types = _current(node, client, names, args.timeout)
    text = dump_document(fqn, dict(zip(names, values, strict=True)))
    if args.output is None:
        sys.stdout.write(text)
        return 0
    from regen_suspension.commands.args import atomic_output

    with atomic_output(args.output, "--output") as tmp:
        tmp.write_text(text)
    print(f"wrote {args.output}", file=sys.stderr)
    return 0


def load_values(path: str, fqn: str) -> dict[str, Any]:
    """Parameter values a ``ros__parameters`` file gives node ``fqn``: its matching sections, in file order.

    Raises
    ------
    UserError
        The file cannot be read or parsed, has no section for the node, or a section has no
        ``ros__parameters`` mapping (each naming the file).
    """
    from regen_suspension.commands._graph import flatten_parameters, node_pattern_matches
    from regen_suspension.config import load_yaml
    from regen_suspension.errors import UserError

    if not os.path.isfile(path):
        raise UserError(f"param load: {path}: no such file")
    data = load_yaml(path)
    if not isinstance(data, dict):
        raise UserError(f"param load: {path}: not a parameter file (a mapping of node names)")
    values: dict[str, Any] = {}
    matched = []
    for key, section in data.items():
        if not node_pattern_matches(str(key), fqn):
            continue
        params = section.get("ros__parameters") if isinstance(section, dict) else None
        if not isinstance(params, dict):
            raise UserError(f"param load: {path}: {key}: expected a 'ros__parameters' mapping")
        matched.append(str(key))
        values.update(flatten_parameters(params))
    if not matched:
        keys = ", ".join(map(str, data)) or "none"
        raise UserError(f"param load: {path}: no section for {fqn} (sections: {keys})")
    return values


def _same(a: Any, b: Any) -> bool:
    a, b = _plain(a), _plain(b)
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    return bool(a == b)


def _load(node: Any, client: Any, fqn: str, plan: dict[str, Any], args: argparse.Namespace) -> int:
    from rclpy.parameter import Parameter

    from regen_suspension.commands._graph import wait_future

    names = list(plan)
    current, types = _current(node, client, names, args.timeout)
    to_set: list[Any] = []
    failed = unchanged = done = 0
    for name, now, kind in zip(names, current, types, strict=True):
        value = plan[name]
        if kind == 0:
            print(f"Set parameter {name} failed: {fqn} does not declare it", file=sys.stderr)
            failed += 1
            continue
        if kind == 3 and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if kind == 8 and isinstance(value, list):
            value = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in value]
        if _same(now, value):
            unchanged += 1
            continue
        to_set.append(Parameter(name, value=value))
    if to_set:
        res = wait_future(node, client.set_parameters(to_set), args.timeout, "set_parameters")
        for prm, r in zip(to_set, res.results, strict=True):
            if r.successful:
                done += 1
                print(f"Set parameter {prm.name} successful")
            else:
                print(f"Set parameter {prm.name} failed: {r.reason}", file=sys.stderr)
                failed += 1
    print(f"param load {fqn}: {done} set, {unchanged} unchanged, {failed} failed", file=sys.stderr)
    return 1 if failed else 0
