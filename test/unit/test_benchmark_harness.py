"""The benchmark harness: registry, ratio, checks, JSON and table."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from regen_suspension.benchmarks import harness
from regen_suspension.benchmarks.harness import Check, Measurement, benchmark, format_table, run_benchmarks


@pytest.fixture()
def scratch_registry(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(harness, "REGISTRY", {})
    monkeypatch.setattr(harness, "load_all", lambda: harness.REGISTRY)


def test_ratio_and_checks(scratch_registry: None, tmp_path: Path) -> None:
    @benchmark("t.fast", description="rate", target_ratio=2.0)
    def fast(quick: bool) -> Measurement:
        return Measurement(300.0, 100.0, "steps/s", "ref", extra_checks=[Check("abs", 300.0, ">=", 500.0)])

    @benchmark("t.time", description="time", target_ratio=1.0)
    def slow(quick: bool) -> Measurement:
        return Measurement(2.0, 4.0, "s", "ref", higher_is_better=False)

    @benchmark("t.broken", description="raises")
    def broken(quick: bool) -> Measurement:
        raise RuntimeError("boom")

    results = {r.name: r for r in run_benchmarks(["t.*"], quick=True)}
    assert results["t.fast"].measurement is not None
    assert results["t.fast"].measurement.ratio == pytest.approx(3.0)
    assert [c.passed for c in results["t.fast"].checks] == [True, False]
    assert not results["t.fast"].passed
    assert results["t.time"].measurement is not None
    assert results["t.time"].measurement.ratio == pytest.approx(2.0)
    assert results["t.time"].passed
    assert results["t.broken"].error == "RuntimeError: boom"

    machine = harness.machine_info()
    out = tmp_path / "b.json"
    harness.write_json(list(results.values()), out, machine)
    data = json.loads(out.read_text())
    assert data["machine"]["cores"] >= 1
    by_name = {b["name"]: b for b in data["benchmarks"]}
    assert by_name["t.fast"]["ratio"] == pytest.approx(3.0)
    assert by_name["t.broken"]["passed"] is False
    table = format_table(list(results.values()), machine)
    assert "3.00x" in table and "ERROR RuntimeError: boom" in table and "1/3 benchmarks met" in table


def test_duplicate_names_rejected(scratch_registry: None) -> None:
    benchmark("t.dup", description="a")(lambda q: Measurement(1, 1, "x", "r"))
    with pytest.raises(ValueError, match="registered twice"):
        benchmark("t.dup", description="b")(lambda q: Measurement(1, 1, "x", "r"))


def test_registered_modules_import() -> None:
    reg = harness.load_all()
    assert "interfaces.corner_state_roundtrip" in reg


def test_ros_benchmarks_name_the_runs_that_killed_a_node() -> None:
    """A run whose shutdown had to kill a node is listed with the nodes and where their logs are kept."""
    from regen_suspension.benchmarks.ros_vehicle import _killed

    runs: list[dict[str, Any]] = [
        {"extra": {"killed_nodes": [], "log_dir": None}},
        {"extra": {"killed_nodes": ["front"], "log_dir": "/tmp/kept"}},
        {"extra": {}},
    ]
    assert _killed(runs) == [{"run": 1, "nodes": ["front"], "logs": "/tmp/kept"}]
