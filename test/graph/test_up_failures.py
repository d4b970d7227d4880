"""``up`` tells the truth about nodes that die: a SIGKILLed bag logger fails the run (issue 10, item 4)."""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

import pytest

from test.conftest import Processes, child_pids, process_cmdline

CLI = str(Path(sys.executable).parent / "regen-suspension")
pytestmark = [pytest.mark.graph, pytest.mark.slow]


def test_a_killed_bag_logger_makes_up_fail_and_the_summary_says_so(procs: Processes, tmp_path: Path) -> None:
    out = tmp_path / "s.json"
    # the vehicle stops waiting for a silent logger after recorder_timeout (default 10 s wall): 2 s here
    cfg = tmp_path / "nodes.yaml"
    cfg.write_text("/road_vehicle:\n  ros__parameters:\n    recorder_timeout: 2.0\n")
    argv = [CLI, "up", "--config", str(cfg), "--duration", "8", "--pace", "1", "--bag", str(tmp_path / "bag")]
    up = procs.start([*argv, "--json", str(out), "--quiet"])
    logger = None
    deadline = time.monotonic() + 90
    while logger is None and time.monotonic() < deadline:
        time.sleep(0.5)
        logger = next(
            (c for c in child_pids(up.pid) if "regen_suspension.nodes.bag_logger " in process_cmdline(c)), None
        )
    assert logger is not None, "no bag_logger child found"
    # recording is under way once the logger has written its first chunk (1 MiB of messages: the car
    # steps); a fixed sleep killed it before the first step on a loaded machine (then up's error is
    # "before the first step", exit 2)
    while time.monotonic() < deadline and not any(
        f.stat().st_size > 100_000 for f in (tmp_path / "bag").glob("*.mcap")
    ):
        time.sleep(0.2)
    time.sleep(1.0)
    os.kill(logger, signal.SIGKILL)
    _, err = up.communicate(timeout=120)
    assert up.returncode == 1, err[-2000:]
    s = json.loads(out.read_text())
    assert s["extra"]["complete"]  # the vehicle itself finished its run
    dead = s["extra"]["dead_nodes"]
    assert [d["node"] for d in dead] == ["bag_logger"] and dead[0]["exit_status"] == -signal.SIGKILL, dead
    assert "bag_logger died during the run" in err
    assert s["extra"]["log_dir"]  # the logs are kept
