"""``regen-suspension figures``: every gallery figure is written (the timeline also without faults)."""

from __future__ import annotations

from pathlib import Path

import pytest

from regen_suspension.cli import main
from regen_suspension.studies.gallery import FIGURES, gallery_markdown, plot_timeline, record_road_run

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow  # ~10 s alone, ~20 s on the shared 2 cores: a road run, both benches, the sensitivity
def test_figures_quick_writes_every_png_and_the_page(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, page = tmp_path / "fig", tmp_path / "gallery.md"
    assert main(["figures", "--out", str(out), "--markdown", str(page), "--quick", "--quiet"]) == 0
    for name in FIGURES:
        assert (out / name).read_bytes()[:8] == PNG, name
    assert sorted(p.name for p in out.iterdir()) == sorted(FIGURES)  # no temporary left
    text = page.read_text()
    assert all(f"(fig/{name})" in text for name in FIGURES)


def test_timeline_is_written_without_faults(tmp_path: Path) -> None:
    run = record_road_run(duration_s=0.5, inject=())
    assert run.faults == [] and set(run.state.ravel().tolist()) == {2.0}
    plot_timeline(run, tmp_path / "timeline.png")
    assert (tmp_path / "timeline.png").read_bytes()[:8] == PNG


def test_injected_fault_is_on_the_timeline() -> None:
    run = record_road_run(duration_s=1.0, inject=("rr:overcurrent@0.4+0.2",))
    assert [(i, name) for _t, i, name in run.faults] == [(3, "OVERCURRENT")]
    assert run.faults[0][0] == pytest.approx(0.4, abs=0.01)
    assert run.state[-1, 3] == 3  # S3 FAULT until a reset


def test_docs_gallery_md_is_the_commands_output() -> None:
    docs = Path(__file__).resolve().parents[2] / "docs"
    cmd = "regen-suspension figures --out docs/figures/gallery --markdown docs/gallery.md"
    assert (docs / "gallery.md").read_text() == gallery_markdown("figures/gallery", cmd) + "\n"
    for name in FIGURES:
        assert (docs / "figures" / "gallery" / name).read_bytes()[:8] == PNG


def test_unwritable_out_is_one_line_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["figures", "--out", "/proc/nope/fig", "--quick", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out" in err[0]


def test_analyze_report_always_has_its_fault_timeline(tmp_path: Path) -> None:
    """issue 12: faults.png was missing when there were no faults, though the report lists it."""
    from regen_suspension.bags.analysis import analyze_bag
    from regen_suspension.bags.reader import Bag
    from regen_suspension.bags.report import write_report
    from regen_suspension.bags.synthetic import SyntheticRun, write_synthetic_bag

    bag = tmp_path / "bag"
    write_synthetic_bag(bag, SyntheticRun(duration_s=12.0, seed=2))
    with Bag(bag) as b:
        res = analyze_bag(b, skip_s=0.0)
    res.faults = []
    report = write_report(res, tmp_path / "r", None, plots=True)
    for name in ("powers.png", "one_dof_model.png", "faults.png"):
        assert (tmp_path / "r" / name).read_bytes()[:8] == PNG, name
    text = report.read_text()
    assert "No faults recorded." in text and "![faults](faults.png)" in text
