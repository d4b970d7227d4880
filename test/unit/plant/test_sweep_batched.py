"""A sweep chunk through the batched run loop gives the rows of the per-variant path."""

from __future__ import annotations

import math
from typing import Any

import pytest

from regen_suspension.studies.sweep_run import run_chunk, run_variant

_BASE = {"power_stage": "inverter", "road_class": "C", "speed_kmh": 50.0, "seed": 1, "duration_s": 0.8}


def _check_rows(settings: dict[str, Any], variants: list[dict[str, Any]], rtol: float) -> None:
    rows = run_chunk(settings, list(enumerate(variants)))
    assert [r["variant"] for r in rows] == list(range(len(variants)))
    for (i, values), row in zip(enumerate(variants), rows, strict=True):
        ref = {"variant": i, **values, **run_variant(settings, values)}
        assert set(row) == set(ref)
        for key, want in ref.items():
            if key == "wall_time_s":
                continue
            got = row[key]
            if isinstance(want, float):
                if math.isnan(want):
                    assert math.isnan(got), key
                else:
                    assert got == pytest.approx(want, rel=rtol, abs=1e-12), key
            else:
                assert got == want, key


def test_quarter_car_chunk_equals_per_variant_rows() -> None:
    settings = {"model": "quarter", "corner": "front", "settle_s": 0.3, "dt_s": 0.002, "fidelity": "fast"}
    variants = [
        {**_BASE, "calibration": "prototype", "law": "constant_ceq:5"},
        {**_BASE, "calibration": "design", "law": "skyhook:2000", "road_class": "D", "seed": 2},
        {**_BASE, "calibration": "design", "law": "shunt:0.14", "power_stage": "shunt", "shunt_resistance_ohm": 0.3},
    ]
    _check_rows(settings, variants, 1e-8)


def test_full_car_chunk_equals_per_variant_rows() -> None:
    settings = {"model": "full", "corner": "front", "settle_s": 0.2, "dt_s": 0.002, "fidelity": "fast"}
    variants = [
        {**_BASE, "calibration": "prototype", "law": "constant_ceq:20", "duration_s": 0.5},
        {**_BASE, "calibration": "design", "law": "groundhook:2500", "speed_kmh": 80.0, "duration_s": 0.5},
    ]
    _check_rows(settings, variants, 1e-8)
