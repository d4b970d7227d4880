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
    "VEHICLE_BATTERY",
    "VEHICLE_STATE",
    "corner_topic",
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


def corner_topic(corner: str, name: str) -> str:
    """Absolute name of a per-corner topic or service, e.g. ``corner_topic("fl", EXCITATION)``."""
    if corner not in CORNERS:
        raise ValueError(f"unknown corner {corner!r}; expected one of {', '.join(CORNERS)}")
    return f"/{corner}/{name}"


# TCP port of the road-test console (the dashboard node's default ``port``)
DASHBOARD_PORT = 8048
