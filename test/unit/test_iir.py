"""physics/iir.py gives scipy.signal's numbers to the bit (the roads, the ISO 2631 weighting), and
importing the roads, the metrics and the run recorder no longer imports scipy.signal."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from scipy import signal

from regen_suspension.physics import iir
from regen_suspension.physics.metrics import ISO2631_DEN, ISO2631_NUM


def _same(x: object, y: object) -> None:
    xa, ya = np.asarray(x), np.asarray(y)
    assert xa.shape == ya.shape and xa.dtype == ya.dtype, (xa.shape, ya.shape, xa.dtype, ya.dtype)
    # the same memory layout too: numpy's pairwise sums (an RMS over the result) depend on it
    assert xa.flags.c_contiguous == ya.flags.c_contiguous and xa.strides == ya.strides, (xa.strides, ya.strides)
    assert np.ascontiguousarray(xa).tobytes() == np.ascontiguousarray(ya).tobytes(), (xa, ya)  # every bit


# the road generator's coherence filters over its range of (ω_c, f_s), and two others
_ANALOG = (
    [([wc], [1.0, wc], fs) for wc in (0.03, 1.7, 2.0 * math.pi * 0.5 / 1.5) for fs in (10.0, 20.0, 50.0)]
    + [
        ([1.0, math.sqrt(2.0) * wc, 0.0], [1.0, 2.0 * wc, wc * wc], fs)
        for wc in (0.03, 1.7, 2.0 * math.pi * 0.5 / 1.5)
        for fs in (10.0, 20.0, 50.0)
    ]
    + [([3.0, 0.0], [2.0, 5.0, 7.0], 100.0), ([0.0, 1e-3, 2.0], [1.0, 0.5], 8.0)]
)


@pytest.mark.parametrize(("b", "a", "fs"), _ANALOG)
def test_bilinear_and_lfilter_zi_are_scipys(b: list[float], a: list[float], fs: float) -> None:
    bd, ad = iir.bilinear(b, a, fs)
    sb, sa = signal.bilinear(b, a, fs)
    _same(bd, sb)
    _same(ad, sa)
    _same(iir.lfilter_zi(bd, ad), signal.lfilter_zi(sb, sa))


@pytest.mark.parametrize("fs", [50.0, 200.0, 500.0, 1000.0, 4000.0])
def test_the_iso_2631_design_is_scipys(fs: float) -> None:
    z, p, k = signal.tf2zpk(ISO2631_NUM, ISO2631_DEN)
    b, a = signal.zpk2tf(*signal.bilinear_zpk(z, p, k, fs))
    mine = iir.iso_bilinear_tf(ISO2631_NUM, ISO2631_DEN, fs)
    _same(mine[0], np.real(b))
    _same(mine[1], np.real(a))


def test_lfilter_is_scipys_with_and_without_a_state() -> None:
    rng = np.random.default_rng(7)
    x = rng.standard_normal(5000)
    cases = [
        ([1.0], [1.0, -0.97]),  # the road's OU recursion (b shorter than a)
        (*signal.bilinear([1.7], [1.0, 1.7], 20.0),),
        (*signal.bilinear([1.0, 2.4, 0.0], [1.0, 3.4, 2.89], 20.0),),
        (*iir.iso_bilinear_tf(ISO2631_NUM, ISO2631_DEN, 500.0),),
        ([0.5, 0.25, 0.125], [2.0, -0.4]),  # a[0] != 1 (normalised), b longer than a
        ([2.0], [4.0]),  # no recursion
    ]
    for b, a in cases:
        k = max(len(a), len(b)) - 1
        _same(iir.lfilter(b, a, x), signal.lfilter(b, a, x))
        zi = rng.standard_normal(k)
        y, zf = iir.lfilter(b, a, x, zi=zi)
        sy, szf = signal.lfilter(b, a, x, zi=zi)
        _same(y, sy)
        _same(zf, szf)
        # blocks carried on by their state are the whole signal's filter
        y1, z1 = iir.lfilter(b, a, x[:1234], zi=zi)
        y2, _ = iir.lfilter(b, a, x[1234:], zi=z1)
        _same(np.concatenate((y1, y2)), sy)


def test_lfilter_along_an_axis_of_a_2d_signal() -> None:
    rng = np.random.default_rng(3)
    x = rng.standard_normal((700, 4))
    b, a = iir.iso_bilinear_tf(ISO2631_NUM, ISO2631_DEN, 500.0)
    zi = rng.standard_normal((len(a) - 1, 4))
    y, zf = iir.lfilter(b, a, x, axis=0, zi=zi)
    sy, szf = signal.lfilter(b, a, x, axis=0, zi=zi)
    _same(y, sy)
    _same(zf, szf)
    _same(iir.lfilter(b, a, x.T), signal.lfilter(b, a, x.T))


def test_bad_filters_and_states_are_refused() -> None:
    with pytest.raises(ValueError, match="a\\[0\\] must be nonzero"):
        iir.lfilter([1.0], [0.0, 1.0], np.ones(3))
    with pytest.raises(ValueError, match="zi must have the shape"):
        iir.lfilter([1.0], [1.0, -0.5], np.ones(3), zi=np.zeros(2))
    with pytest.raises(ValueError, match="sample rate"):
        iir.bilinear([1.0], [1.0, 1.0], 0.0)


def test_the_roads_metrics_and_recorder_do_not_import_scipy_signal() -> None:
    code = (
        "import sys\n"
        "from regen_suspension.physics.road import VehicleRoad\n"
        "from regen_suspension.plant.run import RunConfig, run_batch\n"
        "run_batch(RunConfig(duration_s=0.05))\n"
        "print('scipy.signal' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    assert out.stdout.strip().splitlines()[-1] == "False", out.stderr[-2000:]
