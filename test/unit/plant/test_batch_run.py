"""The batched run loop gives each variant the Summary run_batch gives its config."""

from __future__ import annotations

import numpy as np
import pytest

from regen_suspension.physics.vehicle import LinearVehicle, VehicleState, load_full_car, load_quarter_car
from regen_suspension.plant.batch_run import CarVariant, _Group, run_batched
from regen_suspension.plant.corner_unit import ScheduledFault
from regen_suspension.plant.run import RunConfig, Summary, run_batch


def _same(a: Summary, b: Summary, rtol: float = 1e-10) -> None:
    va, vb = a.physics_vector(), b.physics_vector()
    assert va.shape == vb.shape
    np.testing.assert_allclose(vb, va, rtol=rtol, atol=1e-12)
    assert a.faults == b.faults
    assert a.steps == b.steps and a.failsafe_steps == b.failsafe_steps
    np.testing.assert_allclose(b.mean_power_dc_W, a.mean_power_dc_W, rtol=rtol, atol=1e-12)
    np.testing.assert_allclose(b.comfort_rms_mps2, a.comfort_rms_mps2, rtol=rtol)


def test_b1_equals_run_batch_with_a_fault_and_per_corner_laws() -> None:
    cfg = RunConfig(
        road_class="D",
        speed_kmh=70.0,
        duration_s=1.0,
        seed=4,
        damping={"damping.mode": "skyhook", "damping.skyhook_gain": 2500.0},
        corner_damping={"rl": {"damping.mode": "shunt"}, "rr": {"damping.mode": "linear"}},
        faults=(ScheduledFault("fr", 0, 0.3, 0.05),),
    )
    ref = run_batch(cfg)
    got = run_batched([cfg])[0]
    _same(ref, got)
    assert ref.faults.get("OVERCURRENT") == 1
    assert ref.total_energy_dc_J != 0.0


def test_mixed_batch_each_variant_equals_its_run_batch() -> None:
    cfgs = [
        RunConfig(road_class="C", speed_kmh=50.0, duration_s=0.6, seed=1),
        RunConfig(road_class="D", speed_kmh=90.0, duration_s=0.6, seed=2, calibration="design"),
        RunConfig(
            road_class="B",
            speed_kmh=30.0,
            duration_s=0.6,
            seed=3,
            damping={"damping.mode": "groundhook"},
            battery=RunConfig().battery.__class__(initial_soc=0.99),
        ),
    ]
    got = run_batched(cfgs)
    # the compiled vehicle step sums its products in another order than numpy's: rounding
    # differences, grown over the closed loop, stay below 1e-8
    for cfg, g in zip(cfgs, got, strict=True):
        _same(run_batch(cfg), g, rtol=1e-8)
    # the variants differ: the batch does not mix them up
    assert len({round(g.total_energy_dc_J, 9) for g in got}) == 3
    # a car's numbers do not depend on the rest of the batch (the sweep's chunking relies on it)
    alone = run_batched(cfgs[1:2])[0]
    np.testing.assert_array_equal(alone.physics_vector(), got[1].physics_vector())


@pytest.mark.parametrize("vehicle", [load_full_car(), load_quarter_car("front")], ids=["full", "quarter"])
def test_compiled_vehicle_step_equals_linear_vehicle(vehicle: LinearVehicle) -> None:
    """The batch loop's compiled corner_kinematics/advance against the numpy model, car by car, on
    random states with tyres in and out of contact and forces with and without a slope."""
    rng = np.random.default_rng(7)
    n_cars, m, dt = 24, vehicle.n_corners, 0.002
    road = rng.normal(0.0, 0.01, (3, n_cars, m))
    road[:, :6] += 0.04 * np.sign(rng.normal(size=(1, 6, m)))  # some tyres lifted or pressed
    road[:, 6:9] -= 0.2  # wheels in the air
    cfg = RunConfig(duration_s=0.01)
    g = _Group(vehicle, list(range(n_cars)), [CarVariant(cfg, vehicle, road[:, i]) for i in range(n_cars)], 2, dt)
    # random states about the equilibrium on a flat road (so the offsets above lift or press the
    # tyres), random forces acting at the start
    g.x[:] = vehicle.initial_state(np.zeros(m)).x + rng.normal(0.0, 0.01, g.x.shape)
    g.force[:] = rng.normal(0.0, 300.0, g.force.shape)
    for k in range(2):
        force = rng.normal(0.0, 500.0, n_cars * m)
        slope = rng.uniform(300.0, 3000.0, n_cars * m)
        slope[: 2 * m] = np.tile(vehicle.reference_damping, 2)  # explicit steps: dF/dv = c_ref
        exc = tuple(np.empty(n_cars * m) for _ in range(6))
        g.excitation(k, exc)
        x0, f0 = g.x.copy(), g.force.copy()
        assert g.advance(k, force, slope, dt) >= 3  # the wheels in the air at least
        for i in range(n_cars):
            sl = slice(i * m, (i + 1) * m)
            st = VehicleState(x0[i], f0[i])
            e = vehicle.corner_kinematics(st, road[k, i])
            want = (e.stroke_m, e.stroke_velocity_mps, e.body_accel_mps2, e.hub_accel_mps2, e.z_hub_m, e.road_m)
            for got_c, want_c in zip(exc, want, strict=True):
                np.testing.assert_allclose(got_c[sl], want_c, rtol=1e-12, atol=1e-12 * np.max(np.abs(want_c)))
            nxt = vehicle.advance(st, road[k, i], road[k + 1, i], force[sl], slope[sl], dt)
            np.testing.assert_allclose(g.x[i], nxt.x, rtol=0, atol=1e-12 * np.max(np.abs(nxt.x)))
            np.testing.assert_allclose(g.force[i], nxt.force_N, rtol=0, atol=1e-12 * np.max(np.abs(nxt.force_N)))


def test_batch_rejects_mixed_lengths() -> None:
    with pytest.raises(ValueError, match="variants"):
        run_batched([RunConfig(duration_s=0.2), RunConfig(duration_s=0.4)])
