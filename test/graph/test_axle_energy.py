"""A 20 s ``up --bag`` (distributed and ``--single-process``): the axle ECUs' energies equal the sums of their corners (issue 9, item 6).

``/front/power`` and ``/rear/power`` carry the ECU's energy book; the corners' own
``CornerState.energy_dc`` is the reference. ``analyze``'s axle table must equal the
sum of its corners too. In its own module so that no other bring-up competes for the CPU.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from regen_suspension import topics as T
from regen_suspension.bags.reader import Bag
from test.conftest import Processes

CLI = str(Path(sys.executable).parent / "regen-suspension")
pytestmark = [pytest.mark.graph, pytest.mark.slow]


@pytest.mark.parametrize("mode", [[], ["--single-process"]], ids=["distributed", "single_process"])
def test_axle_energies_equal_the_sums_of_their_corners(procs: Processes, tmp_path: Path, mode: list[str]) -> None:
    # single process: the ECUs read their corners' states by direct calls, not over DDS
    bag = tmp_path / "run"
    argv = [CLI, "up", *mode, "--duration", "20", "--bag", str(bag), "--json", str(tmp_path / "up.json"), "--quiet"]
    up = procs.start(argv)
    _, err = up.communicate(timeout=300)
    assert up.returncode == 0, err[-2000:]
    with Bag(bag) as b:
        for axle in T.AXLES:
            power = b.read_fields(f"/{axle}/{T.AXLE_POWER}", ["energy_sum", "energy_damper_sum"])
            corners_dc = corners_d = 0.0
            for c in T.AXLE_CORNERS[axle]:
                st = b.read_fields(T.corner_topic(c, T.CORNER_STATE), ["energy_dc", "energy_damper"])
                corners_dc += float(st["energy_dc"][-1])
                corners_d += float(st["energy_damper"][-1])
            # the ECU's last window closes at most one power period (20 ms) before the corners' last state
            assert power["energy_sum"][-1] == pytest.approx(corners_dc, rel=5e-3, abs=0.05), axle
            assert power["energy_damper_sum"][-1] == pytest.approx(corners_d, rel=5e-3), axle
    r = procs.start([CLI, "analyze", str(bag), "--out", str(tmp_path / "a"), "--json", str(tmp_path / "a.json")])
    _, err = r.communicate(timeout=180)
    assert r.returncode == 0, err
    doc = json.loads((tmp_path / "a.json").read_text())
    for axle in T.AXLES:
        members = T.AXLE_CORNERS[axle]
        for key in ("power_regen_mean_W", "power_suspension_mean_W"):
            total = sum(doc["corners"][c][key] for c in members)
            assert doc["axles"][axle][key] == pytest.approx(total, rel=5e-3, abs=0.05), (axle, key)
