"""argparse type helpers that turn bad values into one-line errors naming the value."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

__all__ = [
    "bounded_float",
    "existing_file",
    "finite_float",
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
