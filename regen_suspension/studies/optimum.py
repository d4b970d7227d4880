"""The optimum of a sampled curve: the best sample refined by a parabola through its neighbours.

One implementation for every study that reports an optimum over a grid (``study shunt``'s
R_ext of Fig. 2.14, ``study sweep``'s maximum over one number factor).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["peak_of"]


def peak_of(
    x: Sequence[float] | NDArray[np.float64], y: Sequence[float] | NDArray[np.float64], *, log: bool | None = None
) -> float:
    """x of the maximum of y, refined by a parabola through the best sample and its two neighbours.

    Parameters
    ----------
    x, y
        The samples (any order; NaNs in ``y`` are skipped for the best sample).
    log
        Fit the parabola in log x (a log-spaced grid such as R_ext); None: when all x are
        positive and span a factor of 20 or more.

    Returns
    -------
    float
        The vertex of the parabola, clipped to the neighbours' interval; the best sample
        itself at either end of the grid or where the three points do not bend down.
    """
    xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    order = np.argsort(xa)
    xa, ya = xa[order], ya[order]
    if log is None:
        log = bool(xa[0] > 0 and xa[-1] / xa[0] >= 20)
    u = np.log(xa) if log else xa
    i = int(np.nanargmax(ya))
    if 0 < i < xa.size - 1:
        x0, x1, x2 = u[i - 1], u[i], u[i + 1]
        y0, y1, y2 = ya[i - 1], ya[i], ya[i + 1]
        den = (x0 - x1) * (x0 - x2) * (x1 - x2)
        a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den
        b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / den
        best = float(min(max(-b / (2.0 * a), x0), x2)) if a < 0 else float(x1)
    else:
        best = float(u[i])
    return float(math.exp(best)) if log else best
