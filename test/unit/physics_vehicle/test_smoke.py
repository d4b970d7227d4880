"""Smoke tests of the Physics I modules: they load their config and step."""

import numpy as np

from regen_suspension.physics import metrics, road, vehicle


def test_quarter_and_full_car_step_on_iso_road():
    vr = road.VehicleRoad.iso("C", 35 / 3.6, 5.0, seed=1)
    r = vr.heights(1000)
    for veh, rr in ((vehicle.load_quarter_car("front"), r[:, :1]), (vehicle.load_full_car(), r)):
        res = vehicle.simulate(veh, vehicle.LinearDamper(1500.0), rr, 0.002)
        assert np.all(np.isfinite(res["a_body_mps2"]))
        assert res["damper_power_W"].shape == (1000, veh.n_corners)


def test_metrics_table_2_3_class_c():
    s = metrics.co2_saving_estimate(road.iso_class("C").G_r, [226e3, 226e3, 206e3, 206e3], 0.54)
    assert round(float(s), 1) == 2.6
