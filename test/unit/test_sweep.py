"""study sweep: identical rows whatever the chunking and worker count, resume after SIGKILL, outputs."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import psutil
import pytest
import yaml

from regen_suspension.cli import main
from regen_suspension.studies.sweep import chunk_path, read_results, run_sweep
from regen_suspension.studies.sweep_report import best_compromise, pareto_front
from regen_suspension.studies.sweep_spec import parse_spec

TINY = {
    "model": "quarter",
    "corner": "front",
    "duration_s": 0.6,
    "settle_s": 0.2,
    "sampling": "grid",
    "factors": {"law": ["constant_ceq:5", "skyhook:2000"], "road_class": ["C", "D"], "calibration": ["design"]},
}
REQUIRED = ("harvested_power_W", "damper_power_W", "eta_g", "comfort_aw_rms_mps2", "road_holding_rms")


def _strip(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


def _same(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> None:
    assert len(a) == len(b)
    for ra, rb in zip(_strip(a), _strip(b), strict=True):
        assert ra.keys() == rb.keys()
        for k in ra:
            va, vb = ra[k], rb[k]
            assert va == vb or (isinstance(va, float) and math.isnan(va) and math.isnan(vb)), (k, va, vb)


def _worker_processes() -> list[psutil.Process]:
    # multiprocessing's resource tracker is a per-interpreter helper that ends with this process
    return [
        p
        for p in psutil.Process().children(recursive=True)
        if p.is_running() and "resource_tracker" not in " ".join(p.cmdline())
    ]


def test_in_process_rows_and_chunking_invariance(tmp_path: Path) -> None:
    spec = parse_spec(TINY)
    a = run_sweep(spec, tmp_path / "a", workers=0, chunk=1)
    b = run_sweep(spec, tmp_path / "b", workers=0, chunk=3)
    assert (a.n_chunks, b.n_chunks) == (4, 2)
    rows = read_results(a.results_path)
    assert [r["variant"] for r in rows] == [0, 1, 2, 3]
    assert [(r["law"], r["road_class"]) for r in rows] == [
        ("constant_ceq:5", "C"),
        ("constant_ceq:5", "D"),
        ("skyhook:2000", "C"),
        ("skyhook:2000", "D"),
    ]
    for r in rows:
        assert all(math.isfinite(r[k]) for k in REQUIRED)
        assert 0 < r["eta_g"] < 1 and r["harvested_power_W"] < r["damper_power_W"]
        assert r["calibration"] == "design" and r["duration_s"] == 0.6
    # rougher road, more power (Eq. 2.43: P_d ~ G_r, class D = 4x class C)
    assert rows[1]["damper_power_W"] > 2 * rows[0]["damper_power_W"]
    _same(rows, read_results(b.results_path))
    # a second run skips every chunk and rewrites the same results
    again = run_sweep(spec, tmp_path / "a", workers=0)
    assert again.computed == [] and again.skipped == [0, 1, 2, 3]
    _same(rows, read_results(again.results_path))


@pytest.mark.slow
def test_local_cluster_two_workers_equals_in_process(tmp_path: Path) -> None:
    """A real LocalCluster (2 worker processes) gives the rows of the in-process run; no process is left."""
    spec = parse_spec(TINY)
    before = {p.pid for p in _worker_processes()}
    ref = run_sweep(spec, tmp_path / "ref", workers=0, chunk=4)
    seen: list[str | None] = []
    res = run_sweep(spec, tmp_path / "dask", workers=2, chunk=1, on_dashboard=seen.append)
    assert res.workers == 2 and sorted(res.computed) == [0, 1, 2, 3]
    assert seen and seen[0] is not None and seen[0].startswith("http://127.0.0.1:")
    _same(read_results(ref.results_path), read_results(res.results_path))
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and {p.pid for p in _worker_processes()} - before:
        time.sleep(0.2)
    left = [p for p in _worker_processes() if p.pid not in before]
    assert not left, [p.cmdline() for p in left]


@pytest.mark.slow
def test_killed_sweep_resumes_without_recomputing(tmp_path: Path) -> None:
    spec_path = tmp_path / "spec.yaml"
    spec_path.write_text(yaml.safe_dump({**TINY, "duration_s": 1.5}))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "regen_suspension.cli", "study", "sweep", str(spec_path), "--out", str(out)]
    proc = subprocess.Popen([*cmd, "--chunk", "1", "--no-plots", "--quiet"], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not chunk_path(out, 1).exists():
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            time.sleep(0.05)
        assert chunk_path(out, 1).exists()
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(30)
    assert not (out / "results.parquet").exists()
    done = sorted(p.name for p in (out / "chunks").glob("chunk-*.parquet"))
    assert 2 <= len(done) < 4, done
    stamps = {n: os.stat(out / "chunks" / n).st_mtime_ns for n in done}
    r = subprocess.run([*cmd, "--no-plots"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"{len(done)} already done (skipped)" in r.stderr
    for n, t in stamps.items():
        assert os.stat(out / "chunks" / n).st_mtime_ns == t  # nothing computed twice
    log = (out / "sweep.log").read_text().splitlines()
    computed = sorted(int(line.split("chunk ")[1].split()[0]) for line in log)
    assert computed == [0, 1, 2, 3]  # each chunk computed exactly once over both runs
    rows = read_results(out / "results.parquet")
    assert [row["variant"] for row in rows] == [0, 1, 2, 3]
    assert not list((out / "chunks").glob(".*tmp*"))


def test_resume_with_another_spec_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a = tmp_path / "a.yaml"
    a.write_text(yaml.safe_dump({**TINY, "factors": {"law": ["constant_ceq:5"]}, "duration_s": 0.4}))
    b = tmp_path / "b.yaml"
    b.write_text(yaml.safe_dump({**TINY, "factors": {"law": ["constant_ceq:6"]}, "duration_s": 0.4}))
    out = tmp_path / "out"
    assert main(["study", "sweep", str(a), "--out", str(out), "--quiet"]) == 0
    summary = (out / "summary.md").read_text()
    assert "best compromise" in summary and "ISO 8608 class C" in summary
    assert (out / "plots" / "pareto_C.png").stat().st_size > 10_000
    capsys.readouterr()
    assert main(["study", "sweep", str(b), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "another spec" in err[0]


def test_pareto_front_and_compromise() -> None:
    gain = [1.0, 2.0, 3.0, 2.5, 0.5]
    cost = [1.0, 1.5, 3.0, 1.4, 0.9]
    assert pareto_front(gain, cost) == [4, 0, 3, 2]
    pts = [{"harvested_power_W": g, "comfort_aw_rms_mps2": c} for g, c in zip(gain, cost, strict=True)]
    assert best_compromise(pts) == 3


def test_default_chunk_gives_about_16_chunks_of_4_to_64_variants() -> None:
    from regen_suspension.studies.sweep import default_chunk

    assert [default_chunk(n) for n in (1, 16, 64, 65, 200, 1000, 100_000)] == [4, 4, 4, 5, 13, 63, 64]
