"""End to end: a distributed `up` run reports the loss-split band of P_g and η_g (issue 12), booked
from its bag's corner states with --bag and, without one, from the energies the corner nodes book
every step and report in /diagnostics; both agree with the batch run's exact booking."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from test.conftest import Processes

CLI = str(Path(sys.executable).parent / "regen-suspension")
pytestmark = [pytest.mark.graph]


def test_up_bag_band_equals_the_batch_band(procs: Processes, tmp_path: Path) -> None:
    runs = {
        "graph": ["up", "--duration", "2", "--bag", str(tmp_path / "bag"), "--json", str(tmp_path / "g.json")],
        "batch": ["up", "--batch", "--duration", "2", "--json", str(tmp_path / "b.json")],
        "plain": ["up", "--duration", "2", "--json", str(tmp_path / "p.json")],
    }
    for argv in runs.values():
        p = procs.start([CLI, *argv, "--quiet"])
        _, err = p.communicate(timeout=180)
        assert p.returncode == 0, err[-2000:]
    g = json.loads((tmp_path / "g.json").read_text())["extra"]["uncertainty"]
    b = json.loads((tmp_path / "b.json").read_text())["extra"]["uncertainty"]
    # the plant's own value is the same run; the speed end is sampled at 100 Hz in the bag, exact in the batch
    assert g["harvested_power_W"]["value"] == pytest.approx(b["harvested_power_W"]["value"], rel=1e-6)
    assert g["harvested_power_W"]["high"] == pytest.approx(b["harvested_power_W"]["high"], rel=0.01)
    assert g["eta_g"]["low"] < g["eta_g"]["high"]
    assert set(g["axles"]) == {"front", "rear"} and len(g["corners"]) == 4
    # without a bag: the energies the corner nodes booked every step, as the batch books them
    p = json.loads((tmp_path / "p.json").read_text())["extra"]["uncertainty"]
    assert "/diagnostics" in p["method"], p
    assert p["harvested_power_W"]["value"] == pytest.approx(b["harvested_power_W"]["value"], rel=1e-6)
    assert p["harvested_power_W"]["high"] == pytest.approx(b["harvested_power_W"]["high"], rel=1e-6)
    assert p["eta_g"]["high"] == pytest.approx(b["eta_g"]["high"], rel=1e-6)
    assert p["harvested_power_W"]["high"] != p["harvested_power_W"]["value"]
    assert set(p["axles"]) == {"front", "rear"} and len(p["corners"]) == 4
