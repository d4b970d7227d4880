"""argparse type helpers that turn bad values into one-line errors naming the value."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from regen_suspension.errors import UserError

__all__ = [
    "add_dashboard_argument",
    "atomic_output",
    "bounded_float",
    "bounded_int",
    "check_output_dir",
    "check_output_file",
    "existing_file",
    "fault_schedule_arg",
    "finite_float",
    "law_arg",
    "non_negative_float",
    "positive_float",
    "positive_int",
]


def finite_float(text: str) -> float:
    """A finite float."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def _bounded(check: Callable[[float], bool], what: str) -> Callable[[str], float]:
    def parse(text: str) -> float:
        value = finite_float(text)
        if not check(value):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
        return value

    parse.__name__ = f"{what.replace(' ', '_')}_float"
    return parse


positive_float = _bounded(lambda v: v > 0.0, "> 0")
non_negative_float = _bounded(lambda v: v >= 0.0, ">= 0")


def bounded_float(lo: float, hi: float, *, lo_inclusive: bool = True) -> Callable[[str], float]:
    """A finite float in ``[lo, hi]`` (``(lo, hi]`` without ``lo_inclusive``): huge or tiny values are refused."""
    op = ">=" if lo_inclusive else ">"
    return _bounded(lambda v: (v >= lo if lo_inclusive else v > lo) and v <= hi, f"{op} {lo:g} and <= {hi:g}")


def positive_int(text: str) -> int:
    """An integer > 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def existing_file(text: str) -> str:
    """A path to a readable file."""
    try:
        with open(text, "rb"):
            pass
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"cannot read {text!r}: {exc.strerror}") from None
    return text


def bounded_int(lo: int, hi: int) -> Callable[[str], int]:
    """An integer in ``[lo, hi]``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be in {lo}..{hi}, got {text!r}")
        return value

    parse.__name__ = "bounded_int"
    return parse


def _probe_dir(d: Path, flag: str, what: str) -> None:
    if not d.is_dir():
        raise UserError(f"{flag}: cannot write {what}: {d} is not a directory")
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=d)
    except OSError as exc:
        raise UserError(f"{flag}: cannot write {what}: {exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(probe)


def check_output_file(path: str | os.PathLike[str], flag: str) -> Path:
    """Refuse, before any work, an output file that cannot be written (its directory must exist)."""
    p = Path(path)
    if p.is_dir():
        raise UserError(f"{flag}: {p} is a directory, not a file")
    if p.exists() and not p.is_file():
        raise UserError(f"{flag}: {p} is not a regular file; not replacing it")
    if p.exists() and not os.access(p, os.W_OK):
        raise UserError(f"{flag}: cannot write {p}: permission denied")
    parent = p.parent if str(p.parent) else Path(".")
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    _probe_dir(parent, flag, str(p))
    return p


def check_output_dir(path: str | os.PathLike[str], flag: str) -> Path:
    """Refuse, before any work, an output directory that cannot be created or written."""
    p = Path(path)
    if p.exists():
        _probe_dir(p, flag, str(p))
        return p
    parent = p.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    _probe_dir(parent, flag, str(p))
    return p


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str], flag: str) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; renamed onto it only if the block succeeds.

    A full or unwritable disk leaves neither a half-written file nor the temporary one;
    an ``OSError`` becomes a one-line :class:`UserError` naming ``flag``.
    """
    p = Path(path)
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent if str(p.parent) else ".")
    except OSError as exc:
        raise UserError(f"{flag}: cannot write {p}: {exc.strerror or exc}") from None
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.replace(tmp, p)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise UserError(f"{flag}: cannot write {p}: {exc.strerror or exc}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def law_arg(text: str) -> str:
    """``MODE[:VALUE]`` of a damping law (``constant_ceq:5``, ``skyhook:2000``, ``short_circuit``)."""
    from regen_suspension.plant.corner_unit import parse_law

    try:
        parse_law(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def fault_schedule_arg(text: str) -> str:
    """``CORNER:FAULT@T_S[+DURATION_S]`` of a fault to inject at a sim time."""
    from regen_suspension.plant.corner_unit import parse_fault_schedule

    try:
        parse_fault_schedule(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def add_dashboard_argument(p: argparse.ArgumentParser) -> None:
    """``--dashboard [PORT]`` of ``up`` and ``replay``: also serve the road-test console."""
    from regen_suspension.topics import DASHBOARD_PORT

    p.add_argument(
        "--dashboard",
        nargs="?",
        const=DASHBOARD_PORT,
        default=None,
        type=int,
        metavar="PORT",
        help=f"also serve the road-test console on http://127.0.0.1:PORT/ (default {DASHBOARD_PORT}; docs/dashboard.md)",
    )
