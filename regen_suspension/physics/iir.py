"""Linear IIR filters for the roads and the ISO 2631 weighting, without ``scipy.signal``.

``import scipy.signal`` costs ≈ 1.1 s of CPU (scipy 1.17 imports ``scipy.stats`` with it), which every
road vehicle, ``up --batch``, ``simulate`` and study paid at start for four small filters. This module
gives the same numbers to the bit (``test/unit/test_iir.py`` compares them with scipy's):

* :func:`bilinear`, :func:`lfilter_zi` and :func:`iso_bilinear_tf` follow scipy 1.17's
  ``bilinear``, ``lfilter_zi`` and ``tf2zpk`` → ``bilinear_zpk`` → ``zpk2tf`` operation by operation
  with numpy (its ``Polynomial``, ``roots``, ``convolve`` and ``linalg.solve``, which scipy calls too);
* :func:`lfilter` runs the direct form II transposed recursion of scipy's C ``_linear_filter`` (the
  same products and sums in the same order, no fused multiply-add) compiled with numba
  (``cache=True``; the corner kernel's numba, already loaded in the node processes).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["bilinear", "iso_bilinear_tf", "lfilter", "lfilter_zi"]

FloatArray = npt.NDArray[np.float64]


def _fs(fs: float) -> float:
    fs = float(fs)
    if not (fs > 0.0 and math.isfinite(fs)):
        raise ValueError(f"fs: sample rate must be > 0 and finite, got {fs}")
    return fs


def _normalize(b: FloatArray, a: FloatArray) -> tuple[FloatArray, FloatArray]:
    """scipy's ``normalize`` for one numerator: a's leading zeros trimmed, both divided by a[0],
    b's leading near-zero (≤ 1e-14) coefficients trimmed (at least one kept)."""
    den = np.atleast_1d(np.asarray(a))
    num = np.atleast_1d(np.asarray(b))
    if den.ndim != 1 or num.ndim != 1:
        raise ValueError("filter coefficients must be 1-D")
    if np.all(den == 0):
        raise ValueError("the denominator needs a nonzero coefficient")
    den = np.trim_zeros(den, "f")
    num, den = num / den[0], den / den[0]
    lead = 0
    while lead < num.shape[0] - 1 and abs(num[lead]) <= 1e-14:
        lead += 1
    return num[lead:], den


def bilinear(
    b: Sequence[float] | FloatArray, a: Sequence[float] | FloatArray, fs: float
) -> tuple[FloatArray, FloatArray]:
    """Digital ``(b, a)`` of the analog ``b(s)/a(s)`` by the bilinear transform at ``fs`` [Hz] (no pre-warping):
    s = 2·f_s·(z − 1)/(z + 1), numerator and denominator multiplied by (z + 1)^N, N = max order."""
    bb = np.trim_zeros(np.atleast_1d(np.asarray(b, dtype=float)), "f")
    aa = np.trim_zeros(np.atleast_1d(np.asarray(a, dtype=float)), "f")
    fac = np.sqrt(_fs(fs) * 2)
    # the factor 2·f_s split between (z + 1) and (z − 1) (against overflow), as scipy does
    zp1 = np.polynomial.Polynomial((+1, 1)) / fac
    zm1 = np.polynomial.Polynomial((-1, 1)) * fac
    n = max(len(aa), len(bb)) - 1
    numerator = sum(b_ * zp1 ** (n - q) * zm1**q for q, b_ in enumerate(bb[::-1]))
    denominator = sum(a_ * zp1 ** (n - p) * zm1**p for p, a_ in enumerate(aa[::-1]))
    return _normalize(numerator.coef[::-1].copy(), denominator.coef[::-1].copy())


def lfilter_zi(b: Sequence[float] | FloatArray, a: Sequence[float] | FloatArray) -> FloatArray:
    """The state of :func:`lfilter` in the steady state of a unit step (scale it by the first input)."""
    bb = np.atleast_1d(np.asarray(b, dtype=float))
    aa = np.atleast_1d(np.asarray(a, dtype=float))
    while aa.shape[0] > 1 and aa[0] == 0.0:
        aa = aa[1:]
    if aa.shape[0] < 1:
        raise ValueError("the denominator needs a nonzero coefficient")
    if aa[0] != 1.0:
        bb = bb / aa[0]
        aa = aa / aa[0]
    n = max(aa.shape[0], bb.shape[0])
    if aa.shape[0] < n:
        aa = np.concatenate((aa, np.zeros(n - aa.shape[0])))
    elif bb.shape[0] < n:
        bb = np.concatenate((bb, np.zeros(n - bb.shape[0])))
    # the companion matrix of a (first row −a[1:]/a[0], ones below the diagonal), as scipy.linalg builds it
    companion = np.zeros((n - 1, n - 1))
    companion[0] = -aa[1:] / (1.0 * aa[0])
    companion[list(range(1, n - 1)), list(range(0, n - 2))] = 1
    # zi = A·zi + B in the steady state
    i_minus_a = np.eye(n - 1) - companion.T
    rhs = bb[1:] - aa[1:] * bb[0]
    return np.asarray(np.linalg.solve(i_minus_a, rhs), dtype=float)


def _poly(roots: npt.NDArray[Any]) -> npt.NDArray[Any]:
    """The monic polynomial of ``roots`` (real when they come in conjugate pairs), as scipy's ``poly``."""
    if roots.shape[0] == 0:
        return np.asarray(1.0)
    c = np.ones((1,), dtype=roots.dtype)
    one = np.ones_like(roots[0])
    for r in roots:
        c = np.convolve(c, np.stack((one, -r)), mode="full")
    if np.iscomplexobj(c):
        r128 = np.asarray(roots, dtype=np.complex128)
        if np.all(np.sort(np.imag(r128)) == np.sort(np.imag(np.conj(r128)))):
            c = np.asarray(np.real(c), copy=True)
    return c


def iso_bilinear_tf(num: Sequence[float], den: Sequence[float], fs: float) -> tuple[FloatArray, FloatArray]:
    """Digital ``(b, a)`` of ``num(s)/den(s)`` by the bilinear transform of its zeros, poles and gain
    (scipy's ``tf2zpk``, ``bilinear_zpk``, ``zpk2tf``; the ISO 2631 weighting of ``physics.metrics``)."""
    fs = _fs(fs)
    b, a = _normalize(np.asarray(num, dtype=float), np.asarray(den, dtype=float))
    k = b[0]
    b = b / b[0]
    z = np.roots(b)
    p = np.roots(a)
    degree = len(p) - len(z)
    if degree < 0:
        raise ValueError("the filter must have at least as many poles as zeros")
    fs2 = 2.0 * fs
    z_z = np.concatenate(((fs2 + z) / (fs2 - z), -np.ones(degree)))
    p_z = (fs2 + p) / (fs2 - p)
    k_z = k * np.real(np.prod(fs2 - z) / np.prod(fs2 - p))
    bd = np.multiply(np.asarray(k_z, dtype=np.result_type(np.real(z_z), np.real(p_z), k_z)), _poly(z_z))
    ad = np.atleast_1d(_poly(p_z))
    return np.asarray(np.real(bd), dtype=float), np.asarray(np.real(ad), dtype=float)


_KERNEL: Any = None


def _kernel() -> Any:
    """The compiled recursion (numba's on-disk cache; compiled in memory where none is writable)."""
    global _KERNEL
    if _KERNEL is None:
        import numba

        def run(b: FloatArray, a: FloatArray, x: FloatArray, z: FloatArray, y: FloatArray) -> None:  # pragma: no cover
            # rows of x filtered independently; z (rows × K−1) holds each row's state, updated in place
            kk = b.shape[0]
            for r in range(x.shape[0]):
                for k in range(x.shape[1]):
                    xn = x[r, k]
                    if kk > 1:
                        # direct form II transposed: y = z_0 + b_0·x; z_m = z_{m+1} + b_{m+1}·x − a_{m+1}·y
                        yn = z[r, 0] + b[0] * xn
                        for m in range(kk - 2):
                            z[r, m] = z[r, m + 1] + xn * b[m + 1] - yn * a[m + 1]
                        z[r, kk - 2] = xn * b[kk - 1] - yn * a[kk - 1]
                    else:
                        yn = xn * b[0]
                    y[r, k] = yn

        try:
            _KERNEL = numba.njit(cache=True)(run)
        except RuntimeError:  # "cannot cache function ...: no locator available"
            _KERNEL = numba.njit(run)
    return _KERNEL


def lfilter(
    b: Sequence[float] | FloatArray,
    a: Sequence[float] | FloatArray,
    x: npt.ArrayLike,
    axis: int = -1,
    zi: npt.ArrayLike | None = None,
) -> Any:
    """``b(z)/a(z)`` applied to ``x`` along ``axis`` (``a[0] != 0``); with ``zi`` (the state, shape of
    ``x`` with ``axis`` of length max(len(a), len(b)) − 1) returns ``(y, zf)``, else ``y``."""
    bb = np.atleast_1d(np.asarray(b, dtype=float))
    aa = np.atleast_1d(np.asarray(a, dtype=float))
    if bb.ndim != 1 or aa.ndim != 1 or aa.shape[0] < 1 or bb.shape[0] < 1:
        raise ValueError("lfilter: b and a must be non-empty 1-D coefficient arrays")
    if aa[0] == 0.0:
        raise ValueError("lfilter: a[0] must be nonzero")
    kk = max(aa.shape[0], bb.shape[0])
    bb = np.concatenate((bb, np.zeros(kk - bb.shape[0])))
    aa = np.concatenate((aa, np.zeros(kk - aa.shape[0])))
    a0 = aa[0]
    bb, aa = bb / a0, aa / a0  # normalised once, as the C filter does
    xx = np.asarray(x, dtype=float)
    xm = np.moveaxis(xx, axis, -1)
    shape = xm.shape
    rows = np.ascontiguousarray(xm.reshape(-1, shape[-1]))
    if zi is None:
        z = np.zeros((rows.shape[0], max(kk - 1, 1)))
    else:
        want = list(xx.shape)
        want[axis] = kk - 1
        zz = np.moveaxis(np.asarray(zi, dtype=float), axis, -1)
        if zz.shape != (*shape[:-1], kk - 1):
            raise ValueError(f"lfilter: zi must have the shape {tuple(want)} (x's, axis {axis} of length {kk - 1})")
        z = np.array(zz.reshape(rows.shape[0], kk - 1), dtype=float) if kk > 1 else np.zeros((rows.shape[0], 1))
    y = np.empty_like(rows)
    _kernel()(bb, aa, rows, z, y)
    # C-ordered in the shape of x, as scipy returns them (numpy's pairwise sums over them then round alike)
    out = np.ascontiguousarray(np.moveaxis(y.reshape(shape), -1, axis))
    if zi is None:
        return out
    zf = np.ascontiguousarray(np.moveaxis(z[:, : kk - 1].reshape((*shape[:-1], kk - 1)), -1, axis))
    return out, zf
