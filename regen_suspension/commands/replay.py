"""``regen-suspension replay BAG``: republish a bag with its recorded timing (and /clock)."""

from __future__ import annotations

import argparse
import sys
import time

from regen_suspension.commands.args import add_dashboard_argument, bounded_float

_RATE = bounded_float(1e-6, 1e6)
_SECONDS = bounded_float(0.0, 86400.0)
_HZ = bounded_float(0.0, 10000.0, lo_inclusive=False)

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "replay",
        help="republish a bag with the recorded timing (and /clock), e.g. to drive live corner controllers",
        description="Republish the recorded messages of a bag at their recorded times (scaled by --rate). "
        "With --clock, /clock carries the bag's sim time (the last /clock recorded by then; the log time for "
        "a bag without /clock) and the recorded /clock is not replayed, so nodes on use_sim_time follow the "
        "recording on its time base. /parameter_events and /rosout are not replayed unless named with "
        "--topics (recorded parameter changes would reach live nodes as changes made now). Replay only "
        "the excitation topics to drive live corner controllers running another damping law "
        "(hardware-in-the-loop style).",
    )
    p.add_argument("bag", help="bag directory or .mcap file")
    p.add_argument("--rate", type=_RATE, default=1.0, help="playback speed factor, 1e-6..1e6 (default 1.0)")
    p.add_argument(
        "--topics",
        nargs="+",
        metavar="TOPIC",
        help="replay only these topics (default: all but /parameter_events and /rosout)",
    )
    p.add_argument("--exclude", nargs="+", default=[], metavar="TOPIC", help="never replay these topics")
    p.add_argument("--loop", action="store_true", help="start again at the end (until Ctrl-C)")
    p.add_argument(
        "--clock",
        nargs="?",
        const=100.0,
        type=_HZ,
        metavar="HZ",
        help="publish /clock with the bag's sim time at HZ (default 100 Hz when given)",
    )
    p.add_argument(
        "--delay", type=_SECONDS, default=0.5, metavar="S", help="wait S s for discovery first (default 0.5)"
    )
    p.add_argument(
        "--wait-for-subscribers",
        type=_SECONDS,
        default=0.0,
        metavar="S",
        help="wait up to S s until every topic has a subscriber",
    )
    add_dashboard_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import rclpy

    from regen_suspension.bags.msgdefs import MessageDefinitionError, installed_interface
    from regen_suspension.bags.reader import Bag, BagError
    from regen_suspension.bags.replay import replay_topics

    with Bag(args.bag) as bag:
        # clear errors for unknown topics and types before ROS starts
        chosen = replay_topics(bag.topics, args.topics, exclude=args.exclude, clock=bool(args.clock))
        for t in chosen.topics:
            try:  # bags are data: a type name is checked against the ament index, nothing is imported
                installed_interface(bag.topic(t).type)
            except MessageDefinitionError as exc:
                raise BagError(f"{args.bag}: topic {t}: cannot replay it: {exc}") from None
        rclpy.init(args=[])
        node = None
        dashboard = None
        try:
            if getattr(args, "dashboard", None) is not None:
                from regen_suspension.nodes.dashboard import start_dashboard

                dashboard = start_dashboard(args.dashboard)
            from regen_suspension.nodes.bag_player import BagPlayerNode

            node = BagPlayerNode(bag, args.topics, exclude=args.exclude, clock_hz=args.clock or 0.0)
            if args.wait_for_subscribers:
                node.wait_for_subscribers(args.wait_for_subscribers)
            end = time.monotonic() + args.delay
            while rclpy.ok() and time.monotonic() < end:  # a signal during discovery stops at once
                time.sleep(min(0.05, max(0.0, end - time.monotonic())))
            print(f"replaying {len(node.topics)} topics from {args.bag} at rate {args.rate:g}", flush=True)
            if node.left_out:
                print(f"not replayed: {', '.join(node.left_out)} (name them with --topics to replay them)", flush=True)
            t0 = time.perf_counter()
            try:
                n = node.play(rate=args.rate, loop=args.loop, ok=rclpy.ok)
            except KeyboardInterrupt:
                n = node.published
            time.sleep(0.2)  # let reliable delivery of the last messages finish
            print(f"replayed {n} messages in {time.perf_counter() - t0:.2f} s", flush=True)
        except KeyboardInterrupt:
            print("replay interrupted", file=sys.stderr)
        finally:
            if node is not None:
                node.destroy_node()
            if dashboard is not None:
                dashboard.stop()
            rclpy.try_shutdown()
    return 0
