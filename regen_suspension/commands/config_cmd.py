"""``regen-suspension config path [NAME]``: where the installed configuration lives."""

from __future__ import annotations

import argparse

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "config",
        help="config path [NAME]: where the installed config lives (e.g. config path nodes for --params-file)",
        description="Print the directory of the installed configuration (config/: nodes.yaml, vehicle.yaml, ...), "
        "or with NAME (nodes, nodes.yaml, vehicle, ...) the absolute path of that file, e.g. for "
        "'regen-suspension run corner_controller --ros-args --params-file $(regen-suspension config path nodes)'. "
        "$REGEN_SUSPENSION_CONFIG_DIR overrides the directory.",
    )
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True, parser_class=type(p))
    q = verbs.add_parser("path", help="directory of the installed config, or the path of one file")
    q.add_argument("name", nargs="?", metavar="NAME", help="a config file (nodes, vehicle.yaml, ...)")
    q.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from regen_suspension.config import config_dir, find_config
    from regen_suspension.errors import UserError

    if args.name is None:
        print(config_dir().resolve())
        return 0
    if "/" in args.name:
        raise UserError(f"config path: {args.name!r}: give a file name of the config directory (nodes, vehicle.yaml)")
    print(find_config(args.name).resolve())
    return 0
