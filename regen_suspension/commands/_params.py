"""The check of a ``ros__parameters`` file against the vehicle nodes' parameter tables (``up --config``)."""

from __future__ import annotations

import difflib
from typing import Any

from regen_suspension import topics
from regen_suspension.bringup import DASHBOARD

__all__ = ["check_params_file", "node_parameter_names"]


#: parameters rclpy declares on every node (plus ``qos_overrides.*``)
_ROS_PARAMETERS = frozenset(("use_sim_time", "start_type_description_service"))


def node_parameter_names() -> dict[str, frozenset[str]]:
    """Node name -> the parameters it declares (from each node's table), ROS's own included."""
    from regen_suspension.nodes._tables import CORNER_PARAMETERS
    from regen_suspension.nodes.axle_ecu import ECU_PARAMETERS
    from regen_suspension.nodes.bag_logger import BAG_LOGGER_PARAMETERS
    from regen_suspension.nodes.dashboard import DASHBOARD_PARAMETERS
    from regen_suspension.nodes.road_vehicle import ROAD_VEHICLE_PARAMETERS

    tables: dict[str, frozenset[str]] = {
        topics.NODE_CORNER_CONTROLLER: frozenset(p.name for p in CORNER_PARAMETERS),
        topics.NODE_AXLE_ECU: frozenset(p.name for p in ECU_PARAMETERS),
        topics.NODE_ROAD_VEHICLE: frozenset(p.name for p in ROAD_VEHICLE_PARAMETERS),
        topics.NODE_BAG_LOGGER: frozenset(BAG_LOGGER_PARAMETERS),
        DASHBOARD.name: frozenset(p.name for p in DASHBOARD_PARAMETERS),
    }
    return {n: names | _ROS_PARAMETERS for n, names in tables.items()}


def check_params_file(params: Any, path: str) -> None:
    """Refuse a parameter file whose sections or names no node of the vehicle knows.

    rcl silently ignores a value for a parameter a node does not declare, so a typo
    (``sped_kmh``) would run with the default. A section is a node (``/road_vehicle``,
    ``/fl/corner_controller``, ``/car1/**/axle_ecu``, ...) or a wildcard (``/**``: its names
    must be known to at least one node). Raises UserError naming the file, section and key.
    """
    from regen_suspension.errors import UserError

    if not isinstance(params, dict):
        raise UserError(f"{path}: expected node sections (/node_name: {{ros__parameters: ...}}), got {params!r}")
    known = node_parameter_names()
    every = frozenset().union(*known.values())
    for section, body in params.items():
        node = str(section).rstrip("/").rsplit("/", 1)[-1]
        if node != "**" and node not in known:
            raise UserError(
                f"{path}: section {section!r}: no node {node!r} in the vehicle (known: {', '.join(sorted(known))})"
            )
        values = body.get("ros__parameters") if isinstance(body, dict) else None
        if not isinstance(values, dict):
            raise UserError(f"{path}: section {section!r}: expected a ros__parameters mapping")
        names = every if node == "**" else known[node]
        for name in _flat_names(values):
            if str(name) not in names and not str(name).startswith("qos_overrides."):
                close = difflib.get_close_matches(str(name), sorted(names), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise UserError(f"{path}: {section}: unknown parameter {name!r}{hint}")


def _flat_names(values: dict[Any, Any], prefix: str = "") -> list[str]:
    """Parameter names of a ros__parameters mapping; nested mappings are dotted names (``damping: {ceq: 5}``)."""
    out: list[str] = []
    for k, v in values.items():
        name = f"{prefix}{k}"
        out += _flat_names(v, name + ".") if isinstance(v, dict) else [name]
    return out
