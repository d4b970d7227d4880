"""``regen-suspension demo``: the full vehicle on the built-in default, then its summary (``make demo``).

``up`` with its defaults: ISO class C road at 50 km/h for 60 s of sim time,
prototype calibration, constant damping (c_eq from config/nodes.yaml), every
node in its own process, as fast as possible.
"""

from __future__ import annotations

import argparse

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from regen_suspension.commands.up import add_up_arguments

    p = sub.add_parser(
        "demo",
        help="bring up the full vehicle on the default case (class C, 50 km/h, 60 s) and print the summary",
        description="The main job on built-in defaults: 'regen-suspension up' with class C road, 50 km/h, "
        "60 s sim time, prototype calibration, constant damping; prints energy and mean power per corner "
        "and axle, eta_g, comfort, road holding and faults.",
    )
    add_up_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from regen_suspension.commands.up import run as run_up

    return run_up(args)
