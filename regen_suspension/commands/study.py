"""``regen-suspension study``: the group of virtual studies, one sub-command per module.

Each module in :data:`STUDY_MODULES` exposes ``register(study_sub)`` that adds its
sub-parser to the group (``study_sub.add_parser(...)`` with ``set_defaults(func=run)``)
and imports heavy modules inside its handler. To add a study (e.g. Physics II's
``shunt`` and ``thermal``), write ``regen_suspension/commands/study_<name>.py`` and
append its module path to ``STUDY_MODULES`` (a one-line edit); nothing else here changes.
"""

from __future__ import annotations

import argparse
import importlib

__all__ = ["STUDY_MODULES", "register"]

# Order is the order in --help.
STUDY_MODULES: tuple[str, ...] = (
    "regen_suspension.commands.study_co2",
    "regen_suspension.commands.study_damper_power",
    "regen_suspension.commands.study_thermal",
    "regen_suspension.commands.study_shunt",
    "regen_suspension.commands.study_sweep",
    "regen_suspension.commands.study_sensitivity",
)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "study",
        help="virtual studies (CO2 saving, damper power, ...)",
        description="Virtual studies reproducing the thesis' analyses. Run 'study NAME --help'.",
    )
    study_sub = p.add_subparsers(dest="study", metavar="STUDY", parser_class=type(p))
    for name in STUDY_MODULES:
        importlib.import_module(name).register(study_sub)
    p.set_defaults(func=lambda args: _no_study(p))


def _no_study(p: argparse.ArgumentParser) -> int:
    p.print_help()
    return 2
