"""Virtual benches (coarse grids): JSON contract keys, cavitation onset, efficiency ranges."""

from __future__ import annotations

import math

from regen_suspension.studies.bench_dynamic import run_dynamic_bench, triangle_cycle
from regen_suspension.studies.bench_static import run_static_bench


def test_triangle_covers_the_stroke() -> None:
    x, v = triangle_cycle(0.5, 0.045, 30.0, 5e-4)
    assert min(x) > -0.0451 and max(x) < 0.0451
    assert max(x) - min(x) > 0.089
    assert max(v) <= 0.5 + 1e-12


def test_static_bench_keys_and_ranges() -> None:
    r = run_static_bench("prototype", [0.3, 0.55, 0.8], n_ceq=16, settle_s=0.03)
    d = r.to_json()
    for k in ("eta_t_max", "eta_v_at_max", "eta_hm_at_max", "eta_e_at_max"):
        assert math.isfinite(d[k])
    assert set(d["mean"]) == {"eta_v", "eta_hm", "eta_e", "eta_t"}
    assert 30.0 < d["eta_t_max"] < 60.0
    assert 70.0 < d["mean"]["eta_v"] < 100.0
    assert abs(d["eta_t_max"] - d["eta_v_at_max"] * d["eta_hm_at_max"] * d["eta_e_at_max"] / 1e4) < 2.0


def test_dynamic_bench_cavitation_onset() -> None:
    r = run_dynamic_bench("prototype", (600, 800), (8.0,), keep_loops=False)
    d = r.to_json()
    assert d["cavitation_by_speed_mmps"] == {"600": False, "800": True}
    assert 25.0 < d["eta_t_best"] < 40.0
