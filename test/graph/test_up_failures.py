"""``up`` tells the truth about nodes that die: a SIGKILLed bag logger fails the run (issue 10, item 4)."""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

import pytest

from test.conftest import Processes, descendant_pids, process_cmdline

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
            (c for c in descendant_pids(up.pid) if "regen_suspension.nodes.bag_logger " in process_cmdline(c)), None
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


def test_a_teardown_that_hangs_after_the_work_is_ended_and_reported_not_failed(
    procs: Processes, tmp_path: Path
) -> None:
    """The front ECU's destroy_node never returns (a C call holding the GIL, as rcl's node destruction in
    ~1 of 160 runs): its shutdown watchdog ends it with its own signal after its stacks; up notes it, lists
    it in teardown_hangs, keeps the logs, and the run stays clean and complete (exit 0)."""
    out = tmp_path / "s.json"
    site = Path(__file__).parent / "peers" / "hung_teardown"
    env = {**procs.env, "PYTHONPATH": os.pathsep.join(p for p in (str(site), procs.env.get("PYTHONPATH", "")) if p)}
    up = procs.start([CLI, "up", "--duration", "1", "--json", str(out), "--quiet"], env=env)
    _, err = up.communicate(timeout=120)
    assert up.returncode == 0, err[-2000:]
    extra = json.loads(out.read_text())["extra"]
    # ended by its watchdog (no SIGKILL after up's SIGINT and SIGTERM: killed_nodes is empty), not failed
    assert extra["teardown_hangs"] == ["front"] and extra["failed_stops"] == [] and extra["killed_nodes"] == []
    assert extra["clean_shutdown"] and extra["complete"]
    assert "front's teardown hung" in err, err[-2000:]
    log = (Path(extra["log_dir"]) / "front.log").read_text()
    assert "Timeout (0:00:05)" in log and "in hang" in log, log[-2000:]  # its stacks, where it hung
