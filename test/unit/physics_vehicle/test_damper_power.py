"""Eq. 2.43: the mean damper power of a long class C run is π²·G_r·v·k_u, whatever the damping."""

import numpy as np
import pytest

from regen_suspension.physics import metrics, road, vehicle
from regen_suspension.physics.vehicle import LinearDamper, LinearVehicle, simulate


def _front_and_rear_pair() -> LinearVehicle:
    """Front and rear quarter cars of Table 2.2 as one two-corner vehicle (independent corners)."""
    f = vehicle.load_quarter_car("front").params
    r = vehicle.load_quarter_car("rear").params
    g = 9.81
    return LinearVehicle(
        mass=[f.m_s_kg, f.m_u_kg, r.m_s_kg, r.m_u_kg],
        body_map=[[1, 0, 0, 0], [0, 0, 1, 0]],
        hub_map=[[0, 1, 0, 0], [0, 0, 0, 1]],
        k_s=[f.k_s_Npm, r.k_s_Npm],
        k_u=[f.k_u_Npm, r.k_u_Npm],
        static_load_N=[(f.m_s_kg + f.m_u_kg) * g, (r.m_s_kg + r.m_u_kg) * g],
        corner_names=("front", "rear"),
    )


@pytest.mark.slow
def test_600_s_class_c_mean_damper_power_matches_eq_2_43_for_any_damping():
    dt, T, v = 0.002, 600.0, 35 / 3.6
    n = round(T / dt)
    pair = _front_and_rear_pair()
    vr = road.VehicleRoad.iso("C", v, T, seed=1, dt_s=dt)
    r = vr.heights(n)[:, [0, 2]][:, None, :]  # front-left and rear-left wheels
    c = np.array([500.0, 1000.0, 2000.0, 4000.0])[:, None] * np.ones(2)  # 4 variants × 2 corners
    res = simulate(pair, LinearDamper(c), r, dt, record=("damper_power_W",))
    P = res["damper_power_W"][int(5.0 / dt) :].mean(axis=0)  # (4, 2)
    est = metrics.damper_power_estimate(road.iso_class("C").G_r, v, pair.k_u)
    ratio = P / est
    assert np.all(np.abs(ratio - 1.0) < 0.07), ratio
    # independent of damping: an eight-fold change of c moves it by a few per cent at most
    assert np.ptp(ratio, axis=0).max() < 0.04
    assert est[0] == pytest.approx(55.5, abs=0.05)
