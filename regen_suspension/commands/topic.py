"""``regen-suspension topic list|info|echo|hz`` (the ``ros2 topic`` of this repo).

Works on any ROS 2 graph of the current ``ROS_DOMAIN_ID`` (local discovery by
default, :mod:`regen_suspension.ros_env`). Message types come from the graph and
are checked against the installed interface packages (ament index) before
anything is imported (:func:`regen_suspension.bags.msgdefs.import_message_type`).
"""

from __future__ import annotations

import argparse
import struct
import sys
import time
from typing import Any

from regen_suspension.commands.args import positive_float, positive_int

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "topic",
        help="topics of the graph: list [-t], info TOPIC [-v], echo TOPIC [--field a.b] [--once] [--csv], "
        "hz TOPIC [--window N] (like ros2 topic)",
        description="Look at the topics of any ROS 2 graph on this ROS_DOMAIN_ID (like ros2 topic): list them, "
        "show type, publishers, subscribers and QoS, print messages of any installed type, measure rates "
        "(on sim time when /clock is published, and on wall time).",
    )
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True, parser_class=type(p))

    def common(q: argparse.ArgumentParser, timeout: float = 5.0) -> None:
        q.add_argument(
            "--timeout",
            type=positive_float,
            default=timeout,
            metavar="S",
            help=f"wall time to wait for discovery [s] (default {timeout:g})",
        )

    q = verbs.add_parser("list", help="topic names (-t: with types)", description="Topic names on the graph, sorted.")
    q.add_argument("-t", "--show-types", action="store_true", help="also show each topic's type(s)")
    q.add_argument("-c", "--count-topics", action="store_true", help="only print the number of topics")
    q.add_argument(
        "--spin-time",
        type=positive_float,
        default=5.0,
        metavar="S",
        help="longest wait for discovery to settle (no change for 1.5 s) [s] (default 5)",
    )
    q.set_defaults(func=run_list)

    q = verbs.add_parser(
        "info", help="type, publisher and subscriber counts (-v: each endpoint with its QoS)", description=""
    )
    q.add_argument("topic", metavar="TOPIC")
    q.add_argument("-v", "--verbose", action="store_true", help="every endpoint: node, type hash, GID, QoS")
    common(q)
    q.set_defaults(func=run_info)

    q = verbs.add_parser(
        "echo",
        help="print messages of a topic (YAML, or --csv), any installed type",
        description="Print the messages of TOPIC as YAML documents separated by '---' (or one CSV row each with "
        "--csv, no header, as ros2 topic echo --csv). The type comes from the graph (or MSG_TYPE) and must be "
        "a message of an installed interface package. The subscription's QoS matches the publishers'.",
    )
    q.add_argument("topic", metavar="TOPIC")
    q.add_argument("msg_type", nargs="?", metavar="MSG_TYPE", help="pkg/msg/Type (default: from the graph)")
    q.add_argument("--field", metavar="a.b", help="print only this field (dotted path; array indices as numbers)")
    q.add_argument(
        "--once",
        action="store_true",
        help="print one message and exit (exit 2 if none comes within --timeout after discovery)",
    )
    q.add_argument("--csv", action="store_true", help="one comma-separated row per message")
    common(q)
    q.set_defaults(func=run_echo)

    q = verbs.add_parser(
        "hz",
        help="publishing rate of a topic, on sim time (with /clock) and wall time",
        description="Rate of TOPIC over the last --window messages, printed every second as ros2 topic hz "
        "does. With /clock on the graph the rate is given on sim time (the messages' header stamps, or the "
        "latest /clock at arrival for types without a header) and on wall time.",
    )
    q.add_argument("topic", metavar="TOPIC")
    q.add_argument("--window", "-w", type=positive_int, default=10000, metavar="N", help="messages (default 10000)")
    q.add_argument(
        "--duration",
        type=positive_float,
        default=None,
        metavar="S",
        help="stop S wall seconds after the first message (and fail if none comes within --timeout + S)",
    )
    common(q)
    q.set_defaults(func=run_hz)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:  # pragma: no cover - argparse requires a verb
    return 2


def _topic_name(text: str) -> str:
    from regen_suspension.errors import UserError

    name = text if text.startswith("/") else "/" + text
    if any(not part for part in name[1:].split("/")) or any(c.isspace() for c in name):
        raise UserError(f"topic {text!r} is not a valid topic name")
    return name.rstrip("/") or "/"


def run_list(args: argparse.Namespace) -> int:
    from regen_suspension.commands._graph import CLI_NODE_PREFIX, settle, temporary_node

    with temporary_node(CLI_NODE_PREFIX) as node:
        topics = settle(
            lambda: sorted((n, tuple(t)) for n, t in node.get_topic_names_and_types()),
            args.spin_time,
            quiet_s=1.5,
            min_s=2.0,
        )
    if args.count_topics:
        print(len(topics))
        return 0
    for name, types in topics:
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


def run_info(args: argparse.Namespace) -> int:
    from regen_suspension.commands._graph import CLI_NODE_PREFIX, settle, temporary_node, topic_types

    topic = _topic_name(args.topic)
    with temporary_node(CLI_NODE_PREFIX) as node:
        types = topic_types(node, topic, args.timeout)

        def snapshot() -> tuple[list[Any], list[Any]]:
            return node.get_publishers_info_by_topic(topic), node.get_subscriptions_info_by_topic(topic)

        def key(s: tuple[list[Any], list[Any]]) -> tuple[tuple[str, ...], ...]:
            return tuple(tuple(sorted(str(e) for e in side)) for side in s)

        settle(lambda: key(snapshot()), max(args.timeout, 3.0), quiet_s=1.5, min_s=2.0)
        pubs, subs = snapshot()
    # the CLI's own node never publishes or subscribes to a user topic
    print(f"Type: {', '.join(types)}")
    if not args.verbose:
        print(f"Publisher count: {len(pubs)}")
        print(f"Subscription count: {len(subs)}")
        return 0
    print()
    print(f"Publisher count: {len(pubs)}")
    print()
    for e in pubs:
        print(e)
        print()
    print(f"Subscription count: {len(subs)}")
    print()
    for e in subs:
        print(e)
        print()
    return 0


def _message_class(node: Any, topic: str, msg_type: str | None, timeout_s: float) -> tuple[Any, str]:
    from regen_suspension.bags.msgdefs import import_message_type
    from regen_suspension.commands._graph import topic_types
    from regen_suspension.errors import UserError

    if msg_type is None:
        types = topic_types(node, topic, timeout_s, need_publisher=True)
        if len(types) > 1:
            raise UserError(f"topic {topic} has several types ({', '.join(types)}); give MSG_TYPE")
        msg_type = types[0]
    try:
        # checked against the ament index of installed interface packages before any import
        return import_message_type(msg_type), msg_type
    except UserError as exc:
        raise UserError(f"topic {topic}: {exc}") from None


def _spin(node: Any, done: Any, until: float | None = None) -> bool:
    """Spin ``node`` until ``done()`` or the wall time ``until``; True if Ctrl-C ended it (quietly)."""
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=node.context)
    ex.add_node(node)
    try:
        while not done() and (until is None or time.monotonic() < until):
            ex.spin_once(timeout_sec=max(0.0, min(0.1, (until or float("inf")) - time.monotonic())))
    except KeyboardInterrupt:
        return True
    finally:
        ex.remove_node(node)
        ex.shutdown()
    return False


def run_echo(args: argparse.Namespace) -> int:
    from regen_suspension.commands._graph import (
        CLI_NODE_PREFIX,
        check_field,
        csv_values,
        field_path,
        format_yaml,
        get_field,
        subscription_qos,
        temporary_node,
    )
    from regen_suspension.errors import UserError

    topic = _topic_name(args.topic)
    path = field_path(args.field) if args.field is not None else None
    state = {"count": 0, "done": False}
    with temporary_node(CLI_NODE_PREFIX) as node:
        cls, _type_name = _message_class(node, topic, args.msg_type, args.timeout)
        if path:
            check_field(cls, path, topic)
        qos = subscription_qos(node.get_publishers_info_by_topic(topic))

        def on_msg(msg: Any) -> None:
            if state["done"]:
                return
            value = msg
            if path:
                try:
                    value = get_field(msg, path)
                except (IndexError, ValueError):
                    print(f"{topic}: --field {args.field}: index out of range in this message", file=sys.stderr)
                    return
            if args.csv:
                print(",".join(csv_values(value)), flush=True)
            else:
                print(format_yaml(value), "---", sep="\n", flush=True)
            state["count"] += 1
            if args.once:
                state["done"] = True

        node.create_subscription(cls, topic, on_msg, qos)
        # --once gives up --timeout after discovery (a publisher that stopped publishing must not
        # keep it waiting for ever); without --once it echoes until Ctrl-C, as ros2 topic echo does
        until = time.monotonic() + args.timeout if args.once else None
        _spin(node, lambda: state["done"], until)
        if args.once and not state["done"]:
            raise UserError(f"topic {topic}: no message within --timeout {args.timeout:g} s")
    return 0


def run_hz(args: argparse.Namespace) -> int:
    from rosgraph_msgs.msg import Clock

    from regen_suspension.commands._graph import (
        CLI_NODE_PREFIX,
        RateWindow,
        subscription_qos,
        temporary_node,
    )
    from regen_suspension.errors import UserError
    from regen_suspension.topics import CLOCK

    topic = _topic_name(args.topic)
    wall = RateWindow(args.window)
    sim = RateWindow(args.window)
    clock: dict[str, float | None] = {"t": None}
    with temporary_node(CLI_NODE_PREFIX) as node:
        cls, _ = _message_class(node, topic, None, args.timeout)
        qos = subscription_qos(node.get_publishers_info_by_topic(topic))
        has_clock = bool(node.get_publishers_info_by_topic(CLOCK)) and topic != CLOCK
        # sim time of a message: its header stamp (publishers on sim time stamp with it), else the
        # latest /clock received; the arrival of /clock lags behind under load, header stamps do not
        stamped = cls.get_fields_and_field_types().get("header") == "std_msgs/Header"

        def on_msg(msg: Any) -> None:
            wall.add(time.monotonic())
            if topic == CLOCK:
                sim.add(msg.clock.sec + 1e-9 * msg.clock.nanosec)
            elif has_clock and stamped:
                # raw CDR: a std_msgs/Header first field puts the stamp right after the 4-byte
                # encapsulation header (int32 sec, uint32 nanosec); no deserialisation per message,
                # so the CLI keeps up with a 100 Hz VehicleState on a loaded machine
                little = msg[1] == 1
                sec, nsec = struct.unpack_from("<iI" if little else ">iI", msg, 4)
                sim.add(sec + 1e-9 * nsec)
            elif has_clock and clock["t"] is not None:
                sim.add(clock["t"])

        def on_clock(msg: Any) -> None:
            clock["t"] = msg.clock.sec + 1e-9 * msg.clock.nanosec

        # the topic is taken raw (no deserialisation): arrival times, and the header stamp read from the bytes
        node.create_subscription(cls, topic, on_msg, qos, raw=topic != CLOCK)
        if has_clock and not stamped:
            node.create_subscription(Clock, CLOCK, on_clock, subscription_qos(node.get_publishers_info_by_topic(CLOCK)))
        start = time.monotonic()
        next_print = start + 1.0
        end: float | None = None
        while True:
            if args.duration is not None and end is None:
                if wall.times:
                    end = wall.times[0] + args.duration
                elif time.monotonic() > start + args.timeout + args.duration:
                    raise UserError(f"topic {topic}: no message within {args.timeout + args.duration:g} s")
            stop_at = next_print if end is None else min(next_print, end)
            interrupted = _spin(node, lambda: False, stop_at)
            now = time.monotonic()
            finished = end is not None and now >= end
            if now >= next_print or finished:
                next_print += 1.0
                _print_rates(sim.stats(), wall.stats(), has_clock or topic == CLOCK)
            if interrupted or finished:
                break
    return 0


def _print_rates(sim: Any, wall: Any, sim_time: bool) -> None:
    from regen_suspension.commands._graph import format_rate

    if wall is None:
        print("waiting for messages ...", flush=True)
    elif sim_time:
        print(format_rate(sim, "sim time:  ") if sim is not None else "sim time:  (no /clock advance yet)")
        print(format_rate(wall, "wall time: "), flush=True)
    else:
        print(format_rate(wall), flush=True)
