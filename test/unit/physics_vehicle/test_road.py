"""ISO 8608 road generation (thesis §2.3.2): PSD, determinism, tracks, delays, events."""

import itertools
import math

import numpy as np
import pytest

from regen_suspension.physics import road


def _band_ratios(z, ds, G_r, lo=0.05, hi=5.0, bands=20):
    n, G = road.estimate_psd(z, ds, segment_m=160.0)
    edges = np.logspace(math.log10(lo), math.log10(hi), bands + 1)
    out = []
    for a, b in itertools.pairwise(edges):
        sel = (n >= a) & (n < b)
        # G_d(n) = G_r·n⁻²  →  G_d·n²/G_r = 1
        out.append(np.mean(G[sel] * n[sel] ** 2) / G_r)
    return np.array(out)


@pytest.mark.parametrize("method", road.GENERATORS)
def test_psd_within_15_percent_of_iso_line(method):
    p = road.generate_profile("C", 20_000.0, seed=3, method=method)
    assert p.G_r == pytest.approx(2.56e-6)
    for z in (p.left_m, p.right_m):
        ratios = _band_ratios(z, p.ds_m, p.G_r)
        assert np.all(np.abs(ratios - 1.0) < 0.15), ratios
        G_r, cls = road.estimate_road_class(z, p.ds_m)
        assert cls == "C"
        assert G_r == pytest.approx(2.56e-6, rel=0.1)


def test_class_table_and_classification():
    classes = road.iso_classes()
    assert list(classes) == list("ABCDEFGH")
    assert classes["A"].G_r == pytest.approx(1.6e-7)
    assert classes["E"].G_r == pytest.approx(4.096e-5)
    for name, rc in classes.items():
        assert road.classify_G_r(rc.G_r) == name
        assert road.classify_G_r(rc.G_r * 1.9) == name
    with pytest.raises(ValueError, match="road_class"):
        road.iso_class("Z")
    with pytest.raises(ValueError, match="length_m"):
        road.generate_profile("C", -1.0)


def test_deterministic_with_seed_and_different_otherwise():
    a = road.generate_profile("B", 500.0, seed=7)
    b = road.generate_profile("B", 500.0, seed=7)
    c = road.generate_profile("B", 500.0, seed=8)
    assert np.array_equal(a.left_m, b.left_m) and np.array_equal(a.right_m, b.right_m)
    assert not np.allclose(a.left_m, c.left_m)


def test_left_right_coherence_model():
    p = road.generate_profile("C", 5000.0, seed=1, method="harmonic", track_m=1.55)
    same = road.generate_profile("C", 5000.0, seed=1, method="harmonic", track_m=0.0)
    assert np.allclose(same.left_m, same.right_m)
    rho = np.corrcoef(p.left_m, p.right_m)[0, 1]
    assert 0.5 < rho < 0.999  # long waves shared, short waves independent
    assert float(road.coherence(0.0, 1.55)) == 1.0
    assert float(road.coherence(10.0, 1.55)) < 0.01


def test_rear_wheels_see_front_track_delayed_by_wheelbase_over_speed():
    dt, L = 0.002, 2.57
    v = L / (100 * dt)  # delay of exactly 100 steps
    vr = road.VehicleRoad.iso("C", v, 5.0, seed=2, wheelbase_m=L, dt_s=dt)
    h = vr.heights(2000)
    assert h.shape == (2001, 4)
    np.testing.assert_allclose(h[100:, 2], h[:-100, 0], atol=1e-12)
    np.testing.assert_allclose(h[100:, 3], h[:-100, 1], atol=1e-12)
    for k in (0, 5, 1234):
        np.testing.assert_array_equal(vr.heights_at_step(k), h[k])


def test_varying_speed_distance_and_heights():
    dt = 0.002
    prof = road.generate_profile("C", 500.0, seed=1)
    vr = road.VehicleRoad(prof, lambda t: 5.0 + 2.0 * t, wheelbase_m=2.57, dt_s=dt)
    d = vr.distance(5000)
    # ∫ (5 + 2t) dt over 10 s = 150 m (trapezoid exact for a linear speed)
    assert d[-1] == pytest.approx(150.0)
    assert np.all(np.diff(d) > 0)
    np.testing.assert_allclose(vr.heights_at_step(4000), vr.heights(5000)[4000])
    np.testing.assert_allclose(road.distance_travelled([0.0, 1.0, 2.0], 3.0), [0.0, 3.0, 6.0])


@pytest.mark.parametrize("kind", road.EVENT_KINDS)
def test_events_are_deterministic_and_bounded(kind):
    p = road.event_profile(kind, amplitude_m=0.04, length_m=0.5, start_m=5.0, total_length_m=30.0)
    q = road.event_profile(kind, amplitude_m=0.04, length_m=0.5, start_m=5.0, total_length_m=30.0)
    assert np.array_equal(p.left_m, q.left_m)
    assert np.max(np.abs(p.left_m)) == pytest.approx(0.04, rel=0.02)
    assert p.heights(4.9) == 0.0  # nothing before the event
    if kind == "bump":
        assert p.heights(5.25) == pytest.approx(0.04, rel=0.01)
        assert p.heights(6.0) == 0.0
    if kind == "step":
        assert p.heights(100.0) == pytest.approx(0.04)  # holds after the end
    one = road.event_profile(kind, side="left")
    assert np.all(one.right_m == 0.0)
    with pytest.raises(ValueError, match="kind"):
        road.event_profile("ramp")
