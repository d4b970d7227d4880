"""The thesis road generated block by block: the same process, any length, no seams.

Validation (not calibration): the left track against the exact discretisation of
Eq. 2.39 written out sample by sample, the left/right coherence measured against
the model γ(n), the block decomposition against another block size.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy.signal import csd, welch

from regen_suspension.physics import road
from regen_suspension.physics.road import _ThesisStream

__all__: list[str] = []


def test_left_track_is_the_exact_discretisation_of_eq_2_39() -> None:
    cfg = road.load_road_config()
    G_r, ds, lam0 = road.iso_class("C").G_r, cfg.ds_m, cfg.lambda0_m
    n = 3000
    xi = np.random.default_rng(11).standard_normal(n)  # the seed's own stream drives the left track
    phi = math.exp(-2.0 * math.pi / lam0 * ds)
    var = math.pi * G_r * lam0 / 2.0
    ref = np.empty(n)
    ref[0] = math.sqrt(var) * xi[0]
    for k in range(1, n):
        # z_{k+1} = φ·z_k + sqrt(var·(1-φ²))·ξ_k
        ref[k] = phi * ref[k - 1] + math.sqrt(var * (1.0 - phi * phi)) * xi[k]
    left = road.generate_profile("C", n * ds, seed=11, method="thesis").left_m
    assert np.allclose(left, ref, rtol=0, atol=1e-15)


def test_a_longer_road_starts_with_the_shorter_one_and_reads_back_to_the_same_bits() -> None:
    short = road.generate_profile("D", 3000.0, seed=5, method="thesis")
    stream = road.stream_profile("D", 5)
    far_l, far_r = stream.samples(900_000, 900_500)  # 18 km ahead: many blocks generated and evicted
    left, right = stream.samples(0, short.left_m.shape[0])  # back to the start: regenerated
    assert np.array_equal(left, short.left_m) and np.array_equal(right, short.right_m)
    again = road.stream_profile("D", 5).samples(900_000, 900_500)
    assert np.array_equal(again[0], far_l) and np.array_equal(again[1], far_r)
    other = road.stream_profile("D", 6).samples(0, 1000)
    assert not np.allclose(other[0], left[:1000])


def test_the_next_blocks_lookahead_alone_gives_the_same_bits() -> None:
    """A road read from its start generates only the look-ahead of the next block (not all of it) for the
    right track's backward pass: the same bits as with that block generated whole, whichever is read first."""
    cfg = road.load_road_config()
    args = (road.iso_class("D").G_r, cfg.ds_m, cfg.lambda0_m, 1.55, cfg.coherence_rho, 8)
    lean = _ThesisStream(*args)
    first = lean.samples(0, 1000)
    assert 1 not in lean._base  # only the look-ahead of block 1 was generated
    whole = _ThesisStream(*args)
    whole.samples(lean.block, lean.block + 10)  # block 1 (and its own look-ahead into block 2) first
    assert 1 in whole._base
    for a, b in zip(first, whole.samples(0, 1000), strict=True):
        assert np.array_equal(a, b)
    across = lean.samples(lean.block - 500, lean.block + 500)  # now block 1 whole: still one road
    ref = whole.samples(lean.block - 500, lean.block + 500)
    assert np.array_equal(across[0], ref[0]) and np.array_equal(across[1], ref[1])


def test_a_copied_generator_draws_what_the_original_draws() -> None:
    rng = np.random.default_rng(4)
    child = rng.spawn(1)[0]
    for g in (rng, child):
        ahead = road._copy_rng(g).standard_normal(500)
        assert np.array_equal(ahead, g.standard_normal(500))  # and g itself was not advanced by the copy


def test_the_four_wheels_come_from_one_read_of_the_road() -> None:
    """``StreamProfile.wheel_heights`` reads both tracks once over the span of all four wheels: each block
    of a span wider than the cache is generated once (four reads of one track each, the generic way,
    generate the evicted blocks again), with the heights of :meth:`heights` per wheel to the bit."""
    cfg = road.load_road_config()

    def profile() -> tuple[road.StreamProfile, list[int]]:
        stream = _ThesisStream(road.iso_class("C").G_r, cfg.ds_m, cfg.lambda0_m, 1.55, cfg.coherence_rho, 2, block=1024)
        calls: list[int] = []
        generate = stream._generate

        def counted(state: Any) -> Any:
            calls.append(1)
            return generate(state)

        stream._generate = counted  # type: ignore[method-assign]
        return road.StreamProfile(stream, cfg.ds_m, -3.0, 1.0, "test"), calls

    d = np.linspace(0.0, 30 * 1024 * cfg.ds_m, 40_001)  # 30 blocks, more than the 16 kept
    one, calls_one = profile()
    four, calls_four = profile()
    got = one.wheel_heights(d, 2.57)
    ref = road._WheelHeights.wheel_heights(four, d, 2.57)  # a track per wheel, read four times
    assert np.array_equal(got, ref)
    # the blocks the span touches (start -3 m: the rear wheels' first sample is in block 0), each once
    touched = int((d[-1] + 3.0) / cfg.ds_m) // 1024 + 1
    assert len(calls_one) == touched < len(calls_four), (touched, len(calls_one), len(calls_four))


def test_block_boundaries_leave_no_seam() -> None:
    """Blocks of 4096 and of 65536 samples give the same road (to rounding of the backward pass)."""
    cfg = road.load_road_config()
    args = (road.iso_class("C").G_r, cfg.ds_m, cfg.lambda0_m, 1.55, cfg.coherence_rho, 3)
    small = _ThesisStream(*args, block=4096).samples(0, 200_000)
    big = _ThesisStream(*args, block=65536).samples(0, 200_000)
    assert np.array_equal(small[0], big[0])
    assert np.allclose(small[1], big[1], rtol=0, atol=1e-15)


def test_measured_coherence_and_psd_of_the_right_track_follow_the_model() -> None:
    ds = road.load_road_config().ds_m
    left, right = road.stream_profile("C", 3, track_m=1.55).samples(0, 2_000_000)  # 40 km
    n, p_ll = welch(left, fs=1.0 / ds, nperseg=4096)
    _, p_rr = welch(right, fs=1.0 / ds, nperseg=4096)
    _, p_lr = csd(left, right, fs=1.0 / ds, nperseg=4096)
    coh = np.abs(p_lr) / np.sqrt(p_ll * p_rr)
    for f in (0.1, 0.2, 0.5, 1.0):
        band = (n > f / 1.25) & (n < f * 1.25)
        model = float(np.mean(road.coherence(n[band], 1.55)))
        assert float(np.mean(coh[band])) == pytest.approx(model, abs=0.03), f
        # |γ|² + |B|² = 1: the right track has the left track's PSD
        assert float(np.mean(p_rr[band]) / np.mean(p_ll[band])) == pytest.approx(1.0, abs=0.12), f
    same = road.stream_profile("C", 3, track_m=0.0).samples(0, 5000)
    assert np.array_equal(same[0], same[1])


def test_stream_profile_heights_match_the_whole_profile() -> None:
    prof = road.generate_profile("C", 400.0, seed=2, start_m=-7.57)
    stream = road.stream_profile("C", 2, start_m=-7.57)
    d = np.linspace(-4.9, 390.0, 5001)  # rear wheels from -7.47 m: inside both
    assert np.array_equal(stream.wheel_heights(d, 2.57), prof.wheel_heights(d, 2.57))
    assert stream.heights(-100.0) == stream.heights(-7.57)  # before the start the first sample holds
    with pytest.raises(ValueError, match="distance_m"):
        stream.heights(np.nan)
