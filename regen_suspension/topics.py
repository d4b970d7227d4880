"""Names of the ROS graph: nodes, namespaces, topics and services (one source of truth).

The names are contracts (ARCHITECTURE.md): tests, the bag analysis, the launch
file and users rely on them. Per-corner and per-axle names are relative and are
resolved in the node's namespace (``/fl/excitation``).
"""

from __future__ import annotations

__all__ = [
    "AXLES",
    "AXLE_CORNERS",
    "AXLE_POWER",
    "CLOCK",
    "CORNERS",
    "CORNER_COMMAND",
    "CORNER_INJECT_FAULT",
    "CORNER_STATE",
    "DAMPER_FORCE",
    "DASHBOARD_PORT",
    "DIAGNOSTICS",
    "EXCITATION",
    "FAULTS",
    "NODE_AXLE_ECU",
    "NODE_BAG_LOGGER",
    "NODE_CORNER_CONTROLLER",
    "NODE_ROAD_VEHICLE",
    "RECORDED",
    "RECORDED_BY_LOGGER",
    "VEHICLE_BATTERY",
    "VEHICLE_STATE",
    "corner_topic",
    "in_namespace",
]

# Namespaces, in CornerId order (FL=0, FR=1, RL=2, RR=3), the order of
# physics.vehicle.CORNER_NAMES (test_architecture checks both).
CORNERS: tuple[str, ...] = ("fl", "fr", "rl", "rr")
AXLES: tuple[str, ...] = ("front", "rear")
AXLE_CORNERS: dict[str, tuple[str, str]] = {"front": ("fl", "fr"), "rear": ("rl", "rr")}

# Node names (the namespace gives the corner or axle).
NODE_CORNER_CONTROLLER = "corner_controller"
NODE_AXLE_ECU = "axle_ecu"
NODE_ROAD_VEHICLE = "road_vehicle"
NODE_BAG_LOGGER = "bag_logger"

# Global topics.
CLOCK = "/clock"
FAULTS = "/faults"
DIAGNOSTICS = "/diagnostics"
VEHICLE_STATE = "/vehicle/state"
VEHICLE_BATTERY = "/vehicle/battery"

# Relative to a corner namespace.
EXCITATION = "excitation"
DAMPER_FORCE = "damper_force"
CORNER_STATE = "state"
CORNER_COMMAND = "command"
CORNER_INJECT_FAULT = "inject_fault"

# Relative to an axle namespace.
AXLE_POWER = "power"

# The bag logger's progress (rosgraph_msgs/Clock, transient local): the latest /clock it has
# written to the bag. Private to the logger (``~/recorded``); the road vehicle, which waits for
# the recorder with ``recorder_window``, subscribes to it by its name relative to the namespace.
RECORDED = "recorded"
RECORDED_BY_LOGGER = f"{NODE_BAG_LOGGER}/{RECORDED}"


def corner_topic(corner: str, name: str) -> str:
    """Absolute name of a per-corner topic or service, e.g. ``corner_topic("fl", EXCITATION)``."""
    if corner not in CORNERS:
        raise ValueError(f"unknown corner {corner!r}; expected one of {', '.join(CORNERS)}")
    return f"/{corner}/{name}"


# TCP port of the road-test console (the dashboard node's default ``port``)
DASHBOARD_PORT = 8048


def in_namespace(prefix: str, name: str) -> str:
    """An absolute name of the vehicle under a namespace prefix: ``in_namespace("/car1", CLOCK)`` is
    ``/car1/clock``; the root ("" or "/") leaves it as it is."""
    prefix = prefix.strip("/")
    return f"/{prefix}{name}" if prefix else name
