"""``regen-suspension bag info|recover|export|lockstep``: inspect, repair and export MCAP bags, time the lockstep."""

from __future__ import annotations

import argparse
import json
from typing import Any

__all__ = ["register", "run_export", "run_info", "run_lockstep", "run_recover"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "bag",
        help="inspect (info), repair (recover), export (CSV/Parquet) MCAP bags and time the lockstep in them (lockstep)",
        description="Work with rosbag2 MCAP bags (a bag directory with metadata.yaml, or a bare .mcap). "
        "Record them with the bag_logger node or 'regen-suspension up --bag'.",
    )
    bsub = p.add_subparsers(dest="bag_command", metavar="SUBCOMMAND", parser_class=type(p))
    info = bsub.add_parser(
        "info", help="topics, types, counts, duration and rates of a bag, drops and parameters changed while recording"
    )
    info.add_argument("bag", help="bag directory or .mcap file")
    info.add_argument("--json", action="store_true", help="print the summary as JSON")
    info.set_defaults(func=run_info)

    rec = bsub.add_parser(
        "recover",
        help="rewrite a bag whose writer was killed into a valid bag (keeps every complete chunk)",
        description="Scan a bag left by a killed writer, keep every complete chunk, salvage what the "
        "unfinished chunk still decodes, write a new valid bag and report what was lost.",
    )
    rec.add_argument("bag", help="bag directory or .mcap file")
    rec.add_argument("-o", "--output", help="new bag directory (default: <bag>-recovered)")
    rec.set_defaults(func=run_recover)

    exp = bsub.add_parser(
        "export",
        help="export chosen topics/fields to CSV or Parquet (one file per topic)",
        description="Decode topics of a bag and write one table per topic: log_time_ns, t_s (s since the "
        "bag start) and one column per field; fixed arrays become name[0], name[1], ...",
    )
    exp.add_argument("bag", help="bag directory or .mcap file")
    exp.add_argument(
        "-t",
        "--topics",
        nargs="+",
        required=True,
        action=_TopicGroup,
        metavar="TOPIC",
        help="topics to export; repeat -t for another group with its own -f",
    )
    exp.add_argument(
        "-f",
        "--fields",
        nargs="+",
        action=_FieldsForGroup,
        metavar="FIELD",
        help="dotted field paths (space or comma separated, e.g. force,stroke_velocity header.stamp.sec "
        "stroke[2]) of the topics of the -t before it; every name is checked before any file is written",
    )
    exp.add_argument("--format", choices=("csv", "parquet"), default="csv", help="output format (default csv)")
    exp.add_argument("-o", "--out", default="export", help="output directory (default ./export)")
    exp.set_defaults(func=run_export)

    lock = bsub.add_parser(
        "lockstep",
        help="where a lockstep step's wall time goes: excitations, corners, vehicle, each corner's round trip",
        description="Time the vehicle's lockstep from a bag that holds its eight lockstep topics "
        "(/fl/excitation ... /rr/damper_force): per step, the wall time to the next step, the spread of the "
        "four excitations, the corners' phase (first excitation to last reply), the vehicle's phase (last reply "
        "to the next excitations) and each corner's round trip, as median, p90, p99 and max in microseconds. "
        "With 'up --bag' the times are the road vehicle's own send and receive times; with a logger that "
        "subscribed to the topics itself, its receive times. The first start-up steps are left out.",
    )
    lock.add_argument("bag", help="bag directory or .mcap file")
    lock.add_argument("--namespace", metavar="NAME", help="the vehicle's namespace (needed when the bag holds several)")
    lock.add_argument("--json", action="store_true", help="print the figures as JSON")
    lock.set_defaults(func=run_lockstep)

    def usage(_: argparse.Namespace) -> int:
        p.print_help()
        return 2

    p.set_defaults(func=usage)


class _TopicGroup(argparse.Action):
    """``-t A B``: a new group of topics (the next ``-f`` gives their fields)."""

    def __call__(self, parser: argparse.ArgumentParser, ns: argparse.Namespace, values: Any, opt: Any = None) -> None:
        groups = list(getattr(ns, "export_groups", None) or [])
        groups.append((list(values), None))
        ns.export_groups = groups
        ns.topics = [t for g, _ in groups for t in g]


class _FieldsForGroup(argparse.Action):
    """``-f x,y z``: the fields of the topics of the preceding ``-t`` group."""

    def __call__(self, parser: argparse.ArgumentParser, ns: argparse.Namespace, values: Any, opt: Any = None) -> None:
        groups = list(getattr(ns, "export_groups", None) or [])
        fields = [f for v in values for f in str(v).split(",") if f]
        if not groups:
            raise argparse.ArgumentError(self, "give -t TOPIC before -f FIELD")
        topics, old = groups[-1]
        if old is not None:
            raise argparse.ArgumentError(self, f"the topics {' '.join(topics)} already have fields (one -f per -t)")
        groups[-1] = (topics, fields)
        ns.export_groups = groups


def run_info(args: argparse.Namespace) -> int:
    from regen_suspension.bags.export import bag_info, format_info
    from regen_suspension.bags.reader import Bag

    with Bag(args.bag) as bag:
        info = bag_info(bag)
    if args.json:
        print(json.dumps(info, indent=2, default=str))
    else:
        print(format_info(info))
    return 0


def run_lockstep(args: argparse.Namespace) -> int:
    from regen_suspension.bags.lockstep_timing import format_lockstep_timing, lockstep_timing
    from regen_suspension.bags.reader import Bag, BagError
    from regen_suspension.errors import UserError
    from regen_suspension.plant.lockstep import STARTUP_STEPS

    with Bag(args.bag) as bag:
        try:
            timing = lockstep_timing(bag, args.namespace, skip_steps=STARTUP_STEPS)
        except BagError as exc:
            raise UserError(f"{args.bag}: {exc}") from None
    if timing.steps == 0:
        raise UserError(f"{args.bag}: no step with all four excitations and replies after the start-up steps")
    if args.json:
        print(json.dumps(timing.as_dict(), indent=2))
    else:
        print(format_lockstep_timing(timing))
    return 0


def run_recover(args: argparse.Namespace) -> int:
    from regen_suspension.bags.recover import recover_bag

    report = recover_bag(args.bag, args.output)
    print(report.summary())
    return 0


def run_export(args: argparse.Namespace) -> int:
    from regen_suspension.bags.export import export_topics
    from regen_suspension.bags.reader import Bag
    from regen_suspension.commands.args import check_output_dir
    from regen_suspension.errors import UserError

    with Bag(args.bag) as bag:
        for t in args.topics:
            bag.topic(t)
        check_output_dir(args.out, "-o/--out")
        per_topic = {t: f for topics, f in (getattr(args, "export_groups", None) or []) for t in topics if f}
        try:
            paths = export_topics(bag, args.topics, args.out, fields=per_topic or None, fmt=args.format)
        except OSError as exc:
            raise UserError(f"-o/--out: cannot write {args.out}: {exc.strerror or exc}") from None
    for p in paths:
        print(p)
    return 0
