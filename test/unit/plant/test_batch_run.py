"""The batched run loop gives each variant the Summary run_batch gives its config."""

from __future__ import annotations

import numpy as np
import pytest

from regen_suspension.plant.batch_run import run_batched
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
    # the batched vehicle model sums its matrix products in another order than the single
    # car's: rounding differences, grown over the closed loop, stay below 1e-8
    for cfg, g in zip(cfgs, got, strict=True):
        _same(run_batch(cfg), g, rtol=1e-8)
    # the variants differ: the batch does not mix them up
    assert len({round(g.total_energy_dc_J, 9) for g in got}) == 3


def test_batch_rejects_mixed_lengths() -> None:
    with pytest.raises(ValueError, match="variants"):
        run_batched([RunConfig(duration_s=0.2), RunConfig(duration_s=0.4)])
