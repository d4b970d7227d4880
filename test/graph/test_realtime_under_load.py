"""Real time that holds: ``up --pace 1`` next to two CPU hogs misses no deadline (issue 14).

The hogs (``while 1: pass``, one per core of the 2-core machines) are started and
killed by the test. The run must close every step with the corners' own replies:
zero deadline misses, zero fail-safe substitutions, no NODE_LOST; ``up`` reports
the misses and the worst step in its summary and JSON. 20 s of sim time at pace 1
(the issue's 60 s run is the same check, three times as long; ``benchmark
ros.vehicle_paced_under_load`` runs it). The run records a bag: recording under the
two hogs loses nothing either (every message of every topic, counted from the steps).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from regen_suspension.ros_env import ros_child_env
from test.conftest import REPO
from test.graph.bag_checks import assert_bag_holds_every_message

pytestmark = [pytest.mark.graph, pytest.mark.slow]
CLI = [sys.executable, "-m", "regen_suspension.cli"]


def test_pace_1_with_two_cpu_hogs_misses_no_deadline(ros_domain: int, tmp_path: Path) -> None:
    env = ros_child_env(ros_domain)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    out, bag = tmp_path / "run.json", tmp_path / "bag"
    hogs = [subprocess.Popen([sys.executable, "-c", "while 1: pass"]) for _ in range(2)]
    try:
        p = subprocess.run(
            [
                *CLI,
                "up",
                "--json",
                str(out),
                "--domain-id",
                str(ros_domain),
                "--pace",
                "1",
                "--duration",
                "20",
                "--bag",
                str(bag),
            ],
            env=env,
            cwd=str(REPO),
            capture_output=True,
            text=True,
            timeout=180,
        )
    finally:
        for h in hogs:
            h.kill()
        for h in hogs:
            h.wait()
    assert p.returncode == 0, p.stderr[-3000:]
    s = json.loads(out.read_text())
    extra = s["extra"]
    assert extra["complete"], extra
    report = (
        f"misses {extra['deadline_misses']}, worst step {extra['worst_step_wall_s'] * 1e3:.1f} ms "
        f"at {extra['worst_step']}, fail-safe {s['failsafe_steps']}, rtf {extra['real_time_factor']:.3f}"
    )
    assert extra["deadline_misses"] == 0, report
    assert s["failsafe_steps"] == [0, 0, 0, 0], report
    assert extra["node_lost_events"] == 0, report
    assert 0.0 < extra["worst_step_wall_s"] < 0.5, report  # 0.5 s = the default deadline
    assert "NODE_LOST" not in (s.get("faults") or {}), report
    # the summary names both
    assert "lockstep: 0 deadline misses, worst step" in p.stdout, p.stdout[-2000:]
    assert_bag_holds_every_message(bag, s)
