"""The example specs of ``config/sweeps/`` (issue 15, item 5) and the optimum they share with the studies.

Validation, not calibration: nothing here is fitted; the sweep and ``study shunt`` are two
ways of running the same plant, so the R_ext of the harvested-power maximum must agree.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from regen_suspension.config import load_yaml
from regen_suspension.studies.optimum import peak_of
from regen_suspension.studies.shunt import run_shunt_study
from regen_suspension.studies.sweep import chunk_path, prepare_out, read_results, run_sweep
from regen_suspension.studies.sweep_spec import load_spec, parse_spec

SWEEPS = Path(__file__).resolve().parents[2] / "config" / "sweeps"


@pytest.mark.parametrize(
    ("name", "n_variants", "model"),
    [("fig2_14_shunt", 21, "quarter"), ("ceq_full_car", 90, "full"), ("laws_full_car", 20, "full")],
)
def test_the_example_specs_load_as_documented(name: str, n_variants: int, model: str) -> None:
    spec = load_spec(str(SWEEPS / f"{name}.yaml"))
    assert len(spec.variants) == n_variants
    assert spec.model == model


def test_fig_2_14_through_the_sweep_has_the_optimum_of_study_shunt(tmp_path: Path) -> None:
    """The shipped Fig. 2.14 spec, shortened to 8 s, against ``study shunt`` on the same road."""
    data = load_yaml(str(SWEEPS / "fig2_14_shunt.yaml"))
    data["duration_s"] = 8.0
    spec = parse_spec(data, source="fig2_14_shunt.yaml (8 s)")
    run_sweep(spec, tmp_path / "sweep")
    rows = read_results(tmp_path / "sweep" / "results.parquet")
    r = [row["shunt_resistance_ohm"] for row in rows]
    p_g = [row["harvested_power_W"] for row in rows]
    study = run_shunt_study(
        sorted(r), calibration="design", road_class="C", speed_kmh=35.0, duration_s=8.0, settle_s=3.0, seed=1
    ).summary
    r_sweep = peak_of(r, p_g, log=True)
    assert 0.05 < study["rext_opt_ohm"] < 0.5  # an interior optimum, not an end of the grid
    assert r_sweep == pytest.approx(study["rext_opt_ohm"], rel=0.02)
    assert max(p_g) == pytest.approx(study["harvested_power_max_W"], rel=0.02)


def test_peak_of_finds_the_vertex_of_a_sampled_parabola() -> None:
    x = np.geomspace(0.01, 1.0, 21)
    y = 5.0 - (np.log(x) - math.log(0.17)) ** 2  # a parabola in log x, vertex at 0.17
    assert peak_of(x, y) == pytest.approx(0.17, rel=1e-9)  # log chosen: x spans 100x
    lin = np.linspace(0.0, 4.0, 9)
    assert peak_of(lin, -((lin - 1.3) ** 2)) == pytest.approx(1.3, rel=1e-9)
    assert peak_of(lin[::-1], -((lin[::-1] - 1.3) ** 2)) == pytest.approx(1.3, rel=1e-9)  # any order
    assert peak_of(lin, lin) == 4.0  # the maximum at an end of the grid: that sample
    # a lopsided peak (2.0 best, 1.5 half as high, 2.5 zero): the vertex leans to 1.5 and stays between neighbours
    skew = peak_of(lin, np.where(lin == 2.0, 1.0, 0.0) + 0.5 * (lin == 1.5))
    assert 1.5 <= skew < 2.0


def test_point_labels_of_the_pareto_plots_do_not_overlap() -> None:
    """Five designs on one point (the laws sweep has near-ties): their labels end up apart."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from regen_suspension.studies.sweep_report import _declutter

    fig, ax = plt.subplots()
    ax.scatter([1.0, 1.0, 1.0, 1.001, 2.0], [5.0, 5.0, 5.0, 5.001, 1.0])
    notes = [
        ax.annotate(f"design {k}", (x, y), textcoords="offset points", xytext=(6, 4), fontsize=7)
        for k, (x, y) in enumerate([(1.0, 5.0), (1.0, 5.0), (1.0, 5.0), (1.001, 5.001), (2.0, 1.0)])
    ]
    _declutter(fig, ax, notes)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]  # Agg's canvas
    shown = [t for t in ax.texts if t.get_text().startswith("design")]
    assert sorted(t.get_text() for t in shown) == [f"design {k}" for k in range(5)]
    boxes = [t.get_window_extent(renderer) for t in shown]
    assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1 :])
    plt.close(fig)


def test_dry_run_prints_the_plan_and_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from regen_suspension.cli import main

    out = tmp_path / "ceq"
    assert main(["study", "sweep", str(SWEEPS / "ceq_full_car.yaml"), "--dry-run", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "90 variants, 270 s of sim time" in text, text
    assert "factor ceq_mA_per_rpm: 5 values (2, 4, 6, 10, 20)" in text, text
    assert "chunks: 15 of up to 6 variants" in text and "already done" not in text, text
    assert not out.exists()  # nothing written
    # a sweep half done: the plan names the chunks a run would skip
    data = load_yaml(str(SWEEPS / "fig2_14_shunt.yaml"))
    data["duration_s"], data["settle_s"] = 1.0, 0.2
    short = tmp_path / "short.yaml"
    short.write_text(yaml.safe_dump(data))
    spec = load_spec(str(short))
    done = tmp_path / "done"
    size = prepare_out(spec, done, 7).chunk
    run_sweep(spec, done, chunk=size)
    chunk_path(done, 1).unlink()  # as if killed before its second chunk was written
    assert main(["study", "sweep", str(short), "--dry-run", "--out", str(done)]) == 0
    assert "chunks: 3 of up to 7 variants; 2 of them already done" in capsys.readouterr().out
    # without --out and without --dry-run: one line naming the option, exit 2
    assert main(["study", "sweep", str(short)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out" in err[0], err


def test_a_crowded_front_labels_its_most_powerful_design() -> None:
    from regen_suspension.studies.sweep_report import _front_labels

    assert _front_labels([3, 1, 4], [0.0, 1.0, 0.0, 2.0, 5.0]) == [3, 1, 4]  # a short front: all of it
    front = list(range(0, 60, 2))
    gain = [-((x - 31) ** 2) for x in range(60)]
    picked = _front_labels(front, gain)
    assert len(picked) <= 12 and set(picked) <= set(front)
    assert max(front, key=lambda i: gain[i]) in picked and picked[0] == 0 and picked[-1] == 58
