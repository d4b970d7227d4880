"""Metrics of §2.3.2: ISO 2631 weighting, road holding, damper power, CO₂ (Table 2.3), road identification."""

import numpy as np
import pytest

from regen_suspension.physics import metrics, road
from regen_suspension.studies.co2 import THESIS_TABLE_2_3, co2_table


def _eq_2_45(f):
    s = 2j * np.pi * f
    return abs((80.03 * s**2 + 989 * s + 0.02108) / (s**3 + 78.92 * s**2 + 2412 * s + 5614))


@pytest.mark.parametrize("f", [1.0, 5.0, 20.0])
def test_weighting_filter_gain_against_eq_2_45(f):
    fs = 500.0
    t = np.arange(0.0, 20.0, 1.0 / fs)
    a = np.sin(2 * np.pi * f * t)
    gain = float(metrics.weighted_rms(a, fs, settle_s=10.0)) * np.sqrt(2.0)
    assert gain == pytest.approx(_eq_2_45(f), rel=0.01)
    assert float(metrics.iso2631_gain(f)) == pytest.approx(_eq_2_45(f), rel=1e-12)


def test_weighted_rms_keeps_batch_axes():
    a = np.random.default_rng(0).standard_normal((5000, 3, 4))
    out = metrics.weighted_rms(a, 500.0)
    assert out.shape == (3, 4)


def test_table_2_3_to_two_significant_figures():
    rows = {r["road_class"]: r["co2_saving_g_per_km"] for r in co2_table(0.54)}
    for cls, thesis in THESIS_TABLE_2_3.items():
        assert float(f"{rows[cls]:.2g}") == pytest.approx(thesis), cls
    # Eq. 2.48 is independent of speed: Eq. 2.47 with P_g = η_g·π²·G_r·v·Σk_u gives the same at any v
    G_r = road.iso_class("C").G_r
    k_u = [226e3, 226e3, 206e3, 206e3]
    for v in (5.0, 30.0):
        P_g = 0.54 * float(np.sum(metrics.damper_power_estimate(G_r, v, np.array(k_u))))
        assert float(metrics.co2_saving(P_g, v)) == pytest.approx(rows["C"])


def test_damper_power_estimate_and_road_identification():
    v = 35 / 3.6
    P = float(metrics.damper_power_estimate(2.56e-6, v, 226e3))
    assert P == pytest.approx(55.5, abs=0.05)  # MODEL.md §3
    assert float(metrics.damper_power_estimate(2.56e-6, v, 206e3)) == pytest.approx(50.6, abs=0.05)
    G_r, cls = metrics.identify_road(P, v, 226e3)
    assert G_r == pytest.approx(2.56e-6) and cls == "C"
    assert metrics.identify_road(P * 4, v, 226e3)[1] == "D"
    with pytest.raises(ValueError, match="speed_mps"):
        metrics.identify_road(P, 0.0, 226e3)
    np.testing.assert_allclose(metrics.damper_power([1.0, -2.0], [3.0, -1.0]), [3.0, 2.0])
    assert float(metrics.conversion_efficiency([1.0, 2.0], [2.0, 4.0])) == pytest.approx(0.5)


def test_road_holding_index_and_lift_off():
    ms, mu, ku, g = 416.5, 40.0, 226e3, 9.81
    static = (ms + mu) * g / ku
    z_u = np.array([0.0, 0.5 * static, 1.5 * static])
    eta = metrics.road_holding(z_u, 0.0, ku, ms, mu, g)
    np.testing.assert_allclose(eta, [0.0, 0.5, 1.5])
    assert float(metrics.lift_off_fraction(eta)) == pytest.approx(1 / 3)
    assert float(metrics.road_holding_rms(eta)) == pytest.approx(np.sqrt((0.25 + 2.25) / 3))
    rms, peak = metrics.suspension_working_space(np.array([0.01, -0.03, 0.02]))
    assert float(peak) == pytest.approx(0.03)
    assert float(rms) == pytest.approx(np.sqrt((1 + 9 + 4) / 3) * 0.01)
