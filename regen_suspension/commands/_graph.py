"""Helpers of the graph commands (``param``, ``command``, ``topic``, ``node``): a short-lived node,
name resolution, discovery waits, messages as plain data, rate windows and parameter-file keys."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from regen_suspension.errors import UserError

__all__ = [
    "CLI_NODE_PREFIX",
    "RateWindow",
    "ask",
    "check_field",
    "csv_values",
    "domain_text",
    "field_path",
    "flatten_parameters",
    "format_rate",
    "format_yaml",
    "get_field",
    "graph_nodes",
    "is_hidden_node",
    "is_message",
    "join_fqn",
    "nest_parameters",
    "node_pattern_matches",
    "resolve_graph_node",
    "resolve_node",
    "settle",
    "split_fqn",
    "subscription_qos",
    "temporary_node",
    "to_plain",
    "topic_types",
    "wait_future",
    "wait_ready",
    "wait_until",
]


def resolve_node(name: str) -> str:
    """Fully qualified node name from ``/fl/corner_controller``, ``fl``, ``front`` or ``road_vehicle``."""
    from regen_suspension.bringup import NODE_TABLE

    if name.startswith("/"):
        return name.rstrip("/")
    for n in NODE_TABLE:
        if name in (n.label, n.fqn.lstrip("/"), n.name if not n.namespace else ""):
            return n.fqn
    known = ", ".join(n.label for n in NODE_TABLE)
    raise UserError(f"unknown node {name!r}: give a fully qualified name (/fl/corner_controller) or one of {known}")


@contextmanager
def temporary_node(prefix: str) -> Iterator[Any]:
    """An rclpy node in its own context (ROS_DOMAIN_ID from the environment)."""
    import os

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"{prefix}_{os.getpid()}", context=ctx, start_parameter_services=False)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def wait_future(node: Any, future: Any, timeout_s: float, what: str) -> Any:
    """Spin ``node`` until ``future`` is done; UserError after ``timeout_s``."""
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=node.context)
    ex.add_node(node)
    end = time.monotonic() + timeout_s
    try:
        while not future.done():
            if time.monotonic() > end:
                raise UserError(f"{what}: no answer within {timeout_s:g} s")
            ex.spin_once(timeout_sec=0.05)
    finally:
        ex.remove_node(node)
        ex.shutdown()
    return future.result()


def ask(node: Any, request: Callable[[], Any], timeout_s: float, what: str, resend_s: float = 3.0) -> Any:
    """:func:`wait_future` for a read-only query, sent again every ``resend_s`` without an answer.

    ``request()`` sends the query and returns its future. A reply can be lost when the service's
    reply writer has not matched this client's reader yet (seen once in a CI run: ``param dump``
    waited 30 s while the same query from another client was answered); asking again is safe for
    queries (list / get / describe parameters and their types). UserError after ``timeout_s``.
    """
    end = time.monotonic() + timeout_s
    while True:
        left = end - time.monotonic()
        try:
            return wait_future(node, request(), max(0.0, min(resend_s, left)), what)
        except UserError:
            if time.monotonic() >= end:
                raise UserError(f"{what}: no answer within {timeout_s:g} s") from None


def wait_ready(node: Any, ready: Any, timeout_s: float, what: str) -> None:
    """Spin until ``ready()`` is true (service discovery); UserError naming ROS_DOMAIN_ID otherwise."""
    import os

    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=node.context)
    ex.add_node(node)
    end = time.monotonic() + timeout_s
    try:
        while not ready():
            if time.monotonic() > end:
                dom = os.environ.get("ROS_DOMAIN_ID", "0 (unset)")
                raise UserError(
                    f"{what} not found within {timeout_s:g} s on ROS_DOMAIN_ID={dom} "
                    "(is the vehicle up? 'regen-suspension up' prints its domain id; export ROS_DOMAIN_ID=...)"
                )
            ex.spin_once(timeout_sec=0.05)
    finally:
        ex.remove_node(node)
        ex.shutdown()


# ---------------------------------------------------------------------------------------------
# Graph introspection (topic, node, interface, param dump/load): any ROS 2 graph, not only the vehicle.

# The CLI's own participant: a leading underscore hides it from `node list` (as ros2cli does).
CLI_NODE_PREFIX = "_regen_cli"


def domain_text() -> str:
    """``ROS_DOMAIN_ID=<id>`` as in force here, for error messages."""
    import os

    return f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0 (unset)')}"


def settle(
    snapshot: Callable[[], Any], timeout_s: float, quiet_s: float = 1.0, min_s: float = 1.0, empty_settles: bool = True
) -> Any:
    """Poll ``snapshot()`` until it has not changed for ``quiet_s`` (after at least ``min_s``); the last value.

    Stops at ``timeout_s`` in any case. Discovery needs no spinning (the RMW fills the
    graph cache in its own threads); on a loaded machine the nodes of a graph arrive
    over a second or two, so a graph that stays the same for ``quiet_s`` is taken as discovered.
    With ``empty_settles`` False an empty snapshot is never taken as settled: nothing
    found yet is waited out to ``timeout_s`` (a loaded machine can take longer than
    ``min_s`` to discover the first participant).
    """
    start = time.monotonic()
    last = snapshot()
    since = start
    while True:
        now = time.monotonic()
        quiet = now - since >= quiet_s and now - start >= min_s and (empty_settles or bool(last))
        if now - start >= timeout_s or quiet:
            return last
        time.sleep(0.05)
        cur = snapshot()
        if cur != last:
            last, since = cur, time.monotonic()


def wait_until(predicate: Callable[[], Any], timeout_s: float) -> Any:
    """Poll ``predicate()`` every 50 ms until it returns something truthy; that value, or None at the timeout."""
    end = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value or time.monotonic() >= end:
            return value or None
        time.sleep(0.05)


def split_fqn(fqn: str) -> tuple[str, str]:
    """``/fl/corner_controller`` -> ``("corner_controller", "/fl")``; ``/road_vehicle`` -> ``("road_vehicle", "/")``."""
    ns, _, name = fqn.rstrip("/").rpartition("/")
    return name, ns or "/"


def join_fqn(name: str, namespace: str) -> str:
    """Fully qualified node name from a name and a namespace (``/`` or ``/fl``)."""
    return f"{namespace.rstrip('/')}/{name}"


def is_hidden_node(fqn: str) -> bool:
    """Hidden node (a name starting with ``_``, as ros2cli hides them)."""
    return split_fqn(fqn)[0].startswith("_")


def graph_nodes(node: Any, include_hidden: bool = False) -> list[str]:
    """Fully qualified names of the nodes on the graph, sorted (hidden ones only if asked)."""
    names = {join_fqn(n, ns) for n, ns in node.get_node_names_and_namespaces()}
    return sorted(n for n in names if include_hidden or not is_hidden_node(n))


def resolve_graph_node(node: Any, name: str, timeout_s: float) -> str:
    """A node of the graph by full name, vehicle label (``fl``, ``front``) or bare name (``talker``).

    Waits up to ``timeout_s`` for it to be discovered.

    Raises
    ------
    UserError
        Not on the graph (naming the node and the domain), or a bare name several namespaces share.
    """
    from regen_suspension.bringup import NODE_TABLE

    candidates: list[str] = []
    if name.startswith("/"):
        candidates = [name.rstrip("/")]
    else:
        candidates = [n.fqn for n in NODE_TABLE if name in (n.label, n.fqn.lstrip("/"))] or ["/" + name]

    def found() -> list[str]:
        have = graph_nodes(node, include_hidden=True)
        hit = [c for c in candidates if c in have]
        if hit or name.startswith("/"):
            return hit
        return [n for n in have if split_fqn(n)[0] == name]

    hits = wait_until(found, timeout_s) or []
    if len(hits) == 1:
        return str(hits[0])
    if len(hits) > 1:
        raise UserError(f"node {name!r} is ambiguous: {', '.join(hits)}; give the full name")
    raise UserError(f"node {candidates[0]} not found on the graph within {timeout_s:g} s ({domain_text()})")


def topic_types(node: Any, topic: str, timeout_s: float, *, need_publisher: bool = False) -> list[str]:
    """Types of ``topic`` on the graph; waits up to ``timeout_s`` for it (and for a publisher if asked).

    Raises
    ------
    UserError
        The topic is not on the graph (naming it and the domain).
    """
    if not topic.startswith("/"):
        topic = "/" + topic

    def types() -> list[str]:
        if need_publisher and not node.get_publishers_info_by_topic(topic):
            return []
        return next((list(t) for n, t in node.get_topic_names_and_types() if n == topic), [])

    got = wait_until(types, timeout_s)
    if not got:
        what = "has no publisher" if need_publisher else "not found on the graph"
        raise UserError(f"topic {topic} {what} within {timeout_s:g} s ({domain_text()})")
    return list(got)


def subscription_qos(publishers: list[Any]) -> Any:
    """QoS that matches every publisher (as ``ros2 topic echo`` picks it).

    Reliable only if every publisher is reliable, transient-local only if every one is;
    keep-last 100.
    """
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    rel = [p.qos_profile.reliability for p in publishers]
    dur = [p.qos_profile.durability for p in publishers]
    reliable = bool(rel) and all(r == ReliabilityPolicy.RELIABLE for r in rel)
    transient = bool(dur) and all(d == DurabilityPolicy.TRANSIENT_LOCAL for d in dur)
    return QoSProfile(
        depth=100,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE,
    )


# -- messages as plain data --------------------------------------------------------------------


def is_message(obj: Any) -> bool:
    """True for a generated ROS message instance."""
    return hasattr(type(obj), "get_fields_and_field_types") and not isinstance(obj, type)


def to_plain(value: Any) -> Any:
    """A message (or field value) as dicts, lists and scalars, fields in declaration order."""
    if is_message(value):
        return {name: to_plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return value.tolist()
    if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
        return [to_plain(v) for v in value]
    return value


def field_path(text: str) -> list[str]:
    """``--field a.b.0`` as its components; UserError for an empty component."""
    parts = text.split(".")
    if not text or any(not p for p in parts):
        raise UserError(f"--field: {text!r} is not a field path (a.b.c)")
    return parts


def check_field(cls: Any, path: list[str], topic: str) -> None:
    """Refuse, before subscribing, a ``--field`` path the message type does not have (UserError naming it)."""
    obj = cls()
    walked: list[str] = []
    for part in path:
        if is_message(obj):
            fields = list(obj.get_fields_and_field_types())
            if part not in fields:
                where = ".".join(walked) or cls.__name__
                raise UserError(
                    f"--field {'.'.join(path)}: {topic} ({where}) has no field {part!r} (fields: {', '.join(fields)})"
                )
            obj = getattr(obj, part)
        elif not isinstance(obj, str) and (isinstance(obj, (list, tuple, bytes)) or hasattr(obj, "__len__")):
            if not part.isdigit():
                raise UserError(f"--field {'.'.join(path)}: {'.'.join(walked)} is an array; {part!r} is not an index")
            if int(part) >= len(obj):
                return  # a sequence: its length is known only per message
            obj = obj[int(part)]
        else:
            raise UserError(f"--field {'.'.join(path)}: {'.'.join(walked)} is a {type(obj).__name__}, not a message")
        walked.append(part)


def get_field(msg: Any, path: list[str]) -> Any:
    """The value at ``path`` in ``msg`` (indices for arrays); IndexError if a sequence is too short."""
    obj = msg
    for part in path:
        obj = getattr(obj, part) if is_message(obj) else obj[int(part)]
    return obj


def csv_values(value: Any) -> list[str]:
    """Flattened values of a message or field for one CSV row (as ``ros2 topic echo --csv``)."""
    plain = to_plain(value)
    out: list[str] = []

    def walk(v: Any) -> None:
        if isinstance(v, dict):
            for x in v.values():
                walk(x)
        elif isinstance(v, list):
            for x in v:
                walk(x)
        elif isinstance(v, bool):
            out.append("True" if v else "False")
        else:
            out.append(str(v))

    walk(plain)
    return out


def format_yaml(value: Any) -> str:
    """A message or field value in the YAML form ``ros2 topic echo`` prints."""
    import yaml

    plain = to_plain(value)
    if not isinstance(plain, (dict, list)):
        return yaml.safe_dump(plain, default_flow_style=False, width=10**6).removesuffix("\n...\n").rstrip("\n")
    return yaml.safe_dump(plain, sort_keys=False, default_flow_style=False, width=10**6).rstrip("\n")


# -- rates -------------------------------------------------------------------------------------


class RateWindow:
    """Arrival times of the last ``window`` messages and their rate (``ros2 topic hz`` statistics).

    Parameters
    ----------
    window
        Number of arrival times kept [messages].
    """

    def __init__(self, window: int) -> None:
        from collections import deque

        self.window = int(window)
        self.times: deque[float] = deque(maxlen=self.window)

    def add(self, t_s: float) -> None:
        """One arrival at ``t_s`` [s] (wall or sim time)."""
        self.times.append(float(t_s))

    def stats(self) -> tuple[float, float, float, float, int] | None:
        """``(rate [Hz], min, max, std dev of the periods [s], samples)`` or None below two samples or no time span."""
        if len(self.times) < 2:
            return None
        t = list(self.times)
        periods = [b - a for a, b in itertools.pairwise(t)]
        span = t[-1] - t[0]
        if span <= 0:
            return None
        mean = span / len(periods)
        std = (sum((p - mean) ** 2 for p in periods) / len(periods)) ** 0.5
        return 1.0 / mean, min(periods), max(periods), std, len(t)


def format_rate(stats: tuple[float, float, float, float, int], label: str = "") -> str:
    """Two lines as ``ros2 topic hz`` prints them (``label`` e.g. ``"sim time: "`` in front)."""
    rate, lo, hi, std, n = stats
    return f"{label}average rate: {rate:.3f}\n\tmin: {lo:.3f}s max: {hi:.3f}s std dev: {std:.5f}s window: {n}"


# -- parameter files ---------------------------------------------------------------------------


def node_pattern_matches(pattern: str, fqn: str) -> bool:
    """Whether a parameter-file node key (``/**``, ``/**/corner_controller``, ``/fl/*``, ``talker``) applies to ``fqn``.

    ``**`` matches any number of namespace levels, ``*`` one name; a key without a
    leading slash is taken from the root, as rcl does.
    """
    import re

    key = pattern if pattern.startswith("/") else "/" + pattern
    rx = ""
    i = 0
    while i < len(key):
        if key.startswith("/**", i):
            rx += "(/[^/]+)*"
            i += 3
        elif key[i] == "*":
            rx += "[^/]*"
            i += 1
        else:
            rx += re.escape(key[i])
            i += 1
    return re.fullmatch(rx, fqn) is not None


def flatten_parameters(values: Any, prefix: str = "") -> dict[str, Any]:
    """``{"damping": {"ceq": 20.0}}`` -> ``{"damping.ceq": 20.0}`` (the ``ros__parameters`` nesting)."""
    out: dict[str, Any] = {}
    for k, v in (values or {}).items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten_parameters(v, name + "."))
        else:
            out[name] = v
    return out


def nest_parameters(flat: dict[str, Any]) -> dict[str, Any]:
    """``{"damping.ceq": 20.0}`` -> ``{"damping": {"ceq": 20.0}}``, sorted (as ``ros2 param dump`` writes).

    A name that is also the prefix of another stays flat (``a`` and ``a.b``).
    """
    out: dict[str, Any] = {}
    names = sorted(flat)
    prefixes = {n.rsplit(".", 1)[0] for n in names if "." in n}
    for name in names:
        if name in prefixes:
            out[name] = flat[name]
            continue
        parts = name.split(".")
        d = out
        ok = True
        for p in parts[:-1]:
            nxt = d.setdefault(p, {})
            if not isinstance(nxt, dict):
                ok = False
                break
            d = nxt
        if ok:
            d[parts[-1]] = flat[name]
        else:
            out[name] = flat[name]
    return out
