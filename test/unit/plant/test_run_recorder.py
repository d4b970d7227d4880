"""The one run recorder (plant.run.RunRecorder) of the runs and the studies: block folding, settling,
lanes and road holding against the one-shot metric functions (validation of the accumulation, not
of the physics)."""

from __future__ import annotations

import numpy as np
import pytest

from regen_suspension.physics.metrics import road_holding, weighted_rms
from regen_suspension.plant.run import RunRecorder


class _Vehicle:
    """What the recorder reads of a vehicle: k_u, the corner masses and g (a non-default g on purpose)."""

    k_u = np.array([2.0e5, 2.1e5, 2.2e5, 2.3e5])
    corner_sprung_mass_kg = np.array([400.0, 410.0, 350.0, 360.0])
    corner_unsprung_mass_kg = np.array([40.0, 41.0, 45.0, 46.0])
    gravity_mps2 = 9.7


def _signals(n: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(3)
    return {
        "a": rng.normal(0.0, 1.5, (n, 4)),
        "zh": rng.normal(0.0, 0.01, (n, 4)),
        "zr": rng.normal(0.0, 0.01, (n, 4)),
        "pd": rng.uniform(0.0, 80.0, (n, 4)),
        "pdc": rng.uniform(0.0, 20.0, (n, 4)),
        "x": rng.normal(0.0, 0.02, (n, 4)),
    }


@pytest.mark.parametrize(("block", "k_settle"), [(64, 0), (64, 150), (4096, 150), (64, 640)])
def test_recorder_sums_equal_the_one_shot_metrics(block: int, k_settle: int) -> None:
    n, dt = 700, 0.002
    s = _signals(n)
    rec = RunRecorder(n, 4, dt, _Vehicle(), block=block, k_settle=k_settle)
    for k in range(n):
        rec.record_values(s["a"][k], s["zh"][k], s["zr"][k], s["pd"][k], s["pdc"][k], stroke_m=s["x"][k])
    e_dc, e_d, e_load = rec.energies()
    sl = slice(k_settle, n)
    assert rec.k == n and rec.counted == n - k_settle
    np.testing.assert_allclose(e_dc, s["pdc"][sl].sum(axis=0) * dt, rtol=1e-12)
    np.testing.assert_allclose(e_d, s["pd"][sl].sum(axis=0) * dt, rtol=1e-12)
    assert not e_load.any()
    # a_w: the ISO 2631 filter runs from step 0, the RMS from k_settle on (Eq. 2.45)
    np.testing.assert_allclose(
        rec.comfort_rms_mps2(), weighted_rms(s["a"], 1.0 / dt, settle_s=k_settle * dt), rtol=1e-10
    )
    # η_rh with the vehicle's own g (Eq. 2.46)
    v = _Vehicle()
    eta = road_holding(s["zh"][sl], s["zr"][sl], v.k_u, v.corner_sprung_mass_kg, v.corner_unsprung_mass_kg, 9.7)
    np.testing.assert_allclose(rec.road_holding_rms(), np.sqrt(np.mean(eta**2, axis=0)), rtol=1e-12)
    eta_default_g = road_holding(s["zh"][sl], s["zr"][sl], v.k_u, v.corner_sprung_mass_kg, v.corner_unsprung_mass_kg)
    assert not np.allclose(rec.road_holding_rms(), np.sqrt(np.mean(eta_default_g**2, axis=0)), rtol=1e-6)
    np.testing.assert_allclose(rec.stroke_rms_m(), np.sqrt(np.mean(s["x"][sl] ** 2, axis=0)), rtol=1e-12)
    np.testing.assert_array_equal(rec.stroke_peak_m, np.abs(s["x"][sl]).max(axis=0))


def test_recorder_lanes_are_the_lanes_recorded_alone() -> None:
    """A variant's lanes of a batch recorder hold exactly the sums of those lanes recorded alone."""
    n, dt = 300, 0.002
    s = _signals(n)
    both = RunRecorder(n, 4, dt, _Vehicle(), block=64, k_settle=50)
    alone = RunRecorder(n, 2, dt, None, block=64, k_settle=50)
    v = _Vehicle()
    alone.road_holding_parameters = (v.k_u[2:], v.corner_sprung_mass_kg[2:], v.corner_unsprung_mass_kg[2:], 9.7)
    for k in range(n):
        both.record_values(s["a"][k], s["zh"][k], s["zr"][k], s["pd"][k], s["pdc"][k], stroke_m=s["x"][k])
        alone.record_values(*(s[c][k, 2:] for c in ("a", "zh", "zr", "pd", "pdc")), stroke_m=s["x"][k, 2:])
    part = both.lanes(slice(2, 4))
    alone.flush()
    assert (part.k, part.counted, part.k_settle) == (alone.k, alone.counted, alone.k_settle)
    for a, b in zip(part.energies(), alone.energies(), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(part.comfort_rms_mps2(), alone.comfort_rms_mps2())
    np.testing.assert_array_equal(part.road_holding_rms(), alone.road_holding_rms())
    np.testing.assert_array_equal(part.stroke_rms_m(), alone.stroke_rms_m())


def test_a_summary_counts_every_step() -> None:
    from regen_suspension.plant.run import summarize

    rec = RunRecorder(10, 4, 0.002, None, k_settle=2)
    with pytest.raises(ValueError, match="k_settle"):
        summarize(rec, None, 0.002)
