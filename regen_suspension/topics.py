"""Names of the ROS graph: nodes, namespaces, topics and services (one source of truth).

The names are contracts (ARCHITECTURE.md): tests, the bag analysis, the launch
file and users rely on them. Per-corner and per-axle names are relative and are
resolved in the node's namespace (``/fl/excitation``).

A whole vehicle can live under a namespace prefix (``up --namespace car1``): the
corners are then ``/car1/fl`` .. ``/car1/rr``, the ECUs ``/car1/front`` and
``/car1/rear``, the road vehicle ``/car1/road_vehicle``, and every absolute name
below moves with them (``/car1/clock``, ``/car1/vehicle/state``, ``/car1/fl/state``):
:func:`vehicle_prefix` splits a node's namespace, :func:`in_namespace` applies a
prefix. Two vehicles then share one graph without crosstalk.
"""

from __future__ import annotations

__all__ = [
    "AXLES",
    "AXLE_CORNERS",
    "AXLE_HARDWARE_ID",
    "AXLE_POWER",
    "CLOCK",
    "CLOCK_RECORD",
    "CLOCK_RECORD_BY_VEHICLE",
    "CORNERS",
    "CORNER_COMMAND",
    "CORNER_HARDWARE_ID",
    "CORNER_INJECT_FAULT",
    "CORNER_STATE",
    "DAMPER_FORCE",
    "DASHBOARD_PORT",
    "DIAGNOSTICS",
    "EXCITATION",
    "FAULTS",
    "LOCKSTEP_RECORD_KINDS",
    "NODE_AXLE_ECU",
    "NODE_BAG_LOGGER",
    "NODE_CORNER_CONTROLLER",
    "NODE_ROAD_VEHICLE",
    "PARAMETER_EVENTS",
    "RECORDED",
    "RECORDED_BY_LOGGER",
    "ROSOUT",
    "VEHICLE_BATTERY",
    "VEHICLE_HARDWARE_ID",
    "VEHICLE_RECORD_TOPICS",
    "VEHICLE_STATE",
    "corner_topic",
    "corner_topics",
    "in_namespace",
    "lockstep_record_topics",
    "record_topics",
    "vehicle_prefix",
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
#: where every node announces its parameter declarations and changes (rcl_interfaces/ParameterEvent)
PARAMETER_EVENTS = "/parameter_events"
#: every node's log lines (rcl_interfaces/Log)
ROSOUT = "/rosout"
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
# The road vehicle's /clock values for the bag logger of ``up --bag``, a few at a time
# (regen_suspension_msgs/ClockRecord, hidden): private to the vehicle (``~/_clock_record``); the
# logger subscribes to it by its name relative to the namespace and writes /clock from it.
CLOCK_RECORD = "_clock_record"
CLOCK_RECORD_BY_VEHICLE = f"{NODE_ROAD_VEHICLE}/{CLOCK_RECORD}"


#: the per-corner lockstep topics a ClockRecord can carry (``lockstep_record``), in the order of its topic
#: numbers t (ClockRecord.msg): t = kind's position * 4 + corner id, i.e. the four excitations, then the
#: four damper_force replies (:func:`lockstep_record_topics`)
LOCKSTEP_RECORD_KINDS = (EXCITATION, DAMPER_FORCE)


#: the road vehicle's own topics a ClockRecord can carry after the lockstep ones (topic numbers 8, ...):
#: it builds their bytes anyway; the logger then needs no subscription of its own (:func:`record_topics`)
VEHICLE_RECORD_TOPICS = (VEHICLE_STATE,)


def record_topics(prefix: str = "") -> tuple[str, ...]:
    """Every topic a ClockRecord can carry, by topic number t (ClockRecord.msg): the eight lockstep topics
    (:func:`lockstep_record_topics`), then ``/vehicle/state`` (t = 8), under a vehicle namespace prefix."""
    return lockstep_record_topics(prefix) + tuple(in_namespace(prefix, t) for t in VEHICLE_RECORD_TOPICS)


def lockstep_record_topics(prefix: str = "") -> tuple[str, ...]:
    """The absolute names of the lockstep topics of a ClockRecord under a vehicle namespace prefix, by
    topic number t: ``/fl/excitation`` .. ``/rr/excitation``, ``/fl/damper_force`` .. ``/rr/damper_force``."""
    return tuple(t for kind in LOCKSTEP_RECORD_KINDS for t in corner_topics(kind, prefix))


def corner_topics(name: str, prefix: str = "") -> tuple[str, ...]:
    """The four corners' absolute names of a per-corner topic under a vehicle namespace prefix, in
    corner id order: ``corner_topics(EXCITATION)`` is ``/fl/excitation`` .. ``/rr/excitation``."""
    return tuple(in_namespace(prefix, corner_topic(c, name)) for c in CORNERS)


def corner_topic(corner: str, name: str) -> str:
    """Absolute name of a per-corner topic or service, e.g. ``corner_topic("fl", EXCITATION)``."""
    if corner not in CORNERS:
        raise ValueError(f"unknown corner {corner!r}; expected one of {', '.join(CORNERS)}")
    return f"/{corner}/{name}"


# /diagnostics hardware_id of a corner controller: CORNER_HARDWARE_ID + corner name ("regen_damper_fl")
CORNER_HARDWARE_ID = "regen_damper_"
# ... of an axle ECU: AXLE_HARDWARE_ID + axle name ("axle_ecu_front"), and of the road vehicle
AXLE_HARDWARE_ID = "axle_ecu_"
VEHICLE_HARDWARE_ID = "vehicle"

# TCP port of the road-test console (the dashboard node's default ``port``)
DASHBOARD_PORT = 8048


def in_namespace(prefix: str, name: str) -> str:
    """An absolute name of the vehicle under a namespace prefix: ``in_namespace("/car1", CLOCK)`` is
    ``/car1/clock``; the root ("" or "/") leaves it as it is."""
    prefix = prefix.strip("/")
    return f"/{prefix}{name}" if prefix else name


def vehicle_prefix(namespace: str, leaves: tuple[str, ...]) -> tuple[str, str]:
    """``("/car1", "fl")`` for a node namespace ``/car1/fl`` whose last part is one of ``leaves``.

    The prefix is "" for a vehicle at the root (``/fl``). Raises ValueError if the last part
    is not one of ``leaves``.
    """
    parts = [p for p in namespace.strip("/").split("/") if p]
    if not parts or parts[-1] not in leaves:
        raise ValueError(
            f"the namespace must end in one of {', '.join(leaves)} (e.g. /{leaves[0]} or /car1/{leaves[0]})"
        )
    return ("/" + "/".join(parts[:-1]) if len(parts) > 1 else ""), parts[-1]
