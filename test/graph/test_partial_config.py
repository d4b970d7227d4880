"""``up --config`` with a partial parameter file: the vehicle still runs on the lockstep's sim time.

A file with only a ``/road_vehicle`` section has no ``/**: use_sim_time: true``; the in-process vehicle then
waited for ever at step 5 ("wrote no summary"). ``up`` now always sets sim time for the vehicle's nodes.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

CLI = str(Path(sys.executable).parent / "regen-suspension")
pytestmark = [pytest.mark.graph]


def test_single_process_up_with_a_partial_config_finishes(ros_env: dict[str, str], tmp_path: Path) -> None:
    cfg = tmp_path / "partial.yaml"
    cfg.write_text("/road_vehicle:\n  ros__parameters:\n    speed_kmh: 40.0\n")
    out = tmp_path / "s.json"
    r = subprocess.run(
        [CLI, "up", "--single-process", "--config", str(cfg), "--duration", "1", "--quiet", "--json", str(out)],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads(out.read_text())
    assert s["steps"] == 500 and s["extra"]["deadline_misses"] == 0
