"""Recording that loses nothing (issue 11, item 4).

* ``up --bag`` with the bag logger frozen (SIGSTOP) for 3 s mid-run: the vehicle waits for it
  (``recorder_window``), the bag holds every message each publisher sent (counted from the
  steps the run made) and ``up``'s ``--json`` reports 0 dropped on every topic.
* Outside ``up`` the logger cannot slow a foreign publisher down: frozen for 1 s next to one
  that publishes at 1 kHz with a 10-deep history, it loses messages and reports them
  exactly (recorded + dropped = published, per topic). Exact for losses between received
  messages; a stream whose first or last messages are lost is indistinguishable from a
  publisher that joined late or ended early, so the freeze is in the middle.

Without the back-pressure the first run lost ~1,100 messages on each lockstep topic
(measured with ``recorder_window`` 0, same 3 s freeze).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from regen_suspension import topics as T
from regen_suspension.bags.drops import dropped_messages
from regen_suspension.bags.reader import Bag
from regen_suspension.bringup import RECORDER_WINDOW_S
from test.conftest import Processes, descendant_pids
from test.graph.bag_checks import assert_bag_holds_every_message

CLI = str(Path(sys.executable).parent / "regen-suspension")
VENV_BIN = Path(sys.executable).parent
PEERS = Path(__file__).parent / "bag_peers"
pytestmark = [pytest.mark.graph, pytest.mark.slow]

#: bag size [bytes] that says the first full chunk is on disk (the logger is frozen then)
FIRST_CHUNK_BYTES = 300_000
#: how long the logger is frozen [s]
FREEZE_S = 3.0
#: margin [ns] for the vehicle to run into the recorder window (0.1 s sim, ~40 ms wall) and stop
RECORDER_REACT_NS = 500_000_000


def _logger_of(up: subprocess.Popen[str]) -> int:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        for c in descendant_pids(up.pid):
            try:
                if b"bag_logger" in Path(f"/proc/{c}/cmdline").read_bytes():
                    return c
            except OSError:
                continue
        time.sleep(0.2)
    raise AssertionError("no bag_logger process under up")


def test_up_bag_waits_for_a_frozen_logger_and_loses_nothing(procs: Processes, tmp_path: Path) -> None:
    bag, out = tmp_path / "bag", tmp_path / "up.json"
    up = procs.start([CLI, "up", "--duration", "6", "--bag", str(bag), "--json", str(out), "--quiet"])
    logger = _logger_of(up)
    deadline = time.monotonic() + 60
    # frozen once the first full chunk (1 MiB, ~700 kB compressed, ~1.5 s of sim) is on disk: the
    # definitions and the start-up's parameter events and logs flushed before the run are < 100 kB
    while sum(f.stat().st_size for f in bag.glob("*.mcap")) < FIRST_CHUNK_BYTES and time.monotonic() < deadline:
        time.sleep(0.02)
    stop_ns = time.time_ns()
    os.kill(logger, signal.SIGSTOP)
    time.sleep(FREEZE_S)
    os.kill(logger, signal.SIGCONT)
    cont_ns = time.time_ns()
    text, err = up.communicate(timeout=300)
    assert up.returncode == 0, err[-3000:]
    assert "dropped messages: none on" in text
    s = json.loads(out.read_text())
    extra = s["extra"]
    steps = s["steps"]
    assert extra["complete"] and steps == 3000
    assert_bag_holds_every_message(bag, s)
    # the vehicle's /clock (publish times, wall clock) around the freeze: it is inside the run, and the
    # vehicle stopped publishing within the recorder window (0.1 s sim) of it until the logger went on
    with Bag(bag) as b:
        published = np.array(sorted(pt for _, _, pt, _ in b.messages([T.CLOCK])), dtype=np.int64)
    before, after = int((published < stop_ns).sum()), int((published > cont_ns).sum())
    where = f"{before} /clock messages before the freeze, {after} after it; up's log: {err[-1500:]}"
    assert before > 1 and after > 1, f"the freeze missed the run: {where}"
    inside = published[(published > stop_ns + RECORDER_REACT_NS) & (published < cont_ns)]
    # (a loaded machine may hand the vehicle the logger's last acknowledgements late: a few steps
    # within the window can still follow; running on through the freeze would be ~1,000 steps a second)
    window_steps = round(RECORDER_WINDOW_S / extra["config"]["dt_s"])
    assert inside.size <= window_steps, f"{inside.size} steps published while the logger was frozen: {where}"
    # and the summary books the wait (the freeze less the window, plus the logger's catch-up)
    wait = extra["recorder_wait_s"]
    assert wait > FREEZE_S - 1.0, f"recorder_wait_s {wait} for a {FREEZE_S} s freeze: {where}"


def test_outside_up_losses_are_reported_exactly(procs: Processes, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    logger = procs.start([str(VENV_BIN / "bag_logger"), "--ros-args", "-p", f"output:={bag}"])
    procs.wait_line(logger, "recording to")
    pub = procs.python(PEERS / "vehicle_publisher.py", "4000", "--dt", "0.001", "--wait-subscribers")
    procs.wait_line(pub, "PUBLISHING", timeout=60)
    time.sleep(1.0)
    os.kill(logger.pid, signal.SIGSTOP)
    time.sleep(1.0)
    os.kill(logger.pid, signal.SIGCONT)
    stdout, stderr = pub.communicate(timeout=120)
    assert pub.returncode == 0, stderr
    published: dict[str, int] = json.loads(stdout.strip().splitlines()[-1])["counts"]
    logger.send_signal(signal.SIGINT)
    out, err = logger.communicate(timeout=30)
    assert logger.returncode == 0, err
    with Bag(bag) as b:
        drops = dropped_messages(b)
        assert drops is not None
        recorded = {name: t.count for name, t in b.topics.items()}
    assert sum(drops.values()) > 0, "the frozen logger next to a 10-deep publisher should have lost messages"
    assert f"LOST {sum(drops.values())} messages" in out
    for topic, n in published.items():
        assert recorded.get(topic, 0) + drops.get(topic, 0) == n, (topic, recorded.get(topic), drops.get(topic), n)


def test_up_reports_drops_and_keeps_the_logs_when_the_logger_lost_messages(procs: Processes, tmp_path: Path) -> None:
    """A logger with a 1-deep subscription queue (a user's parameter file) loses messages even while
    the vehicle waits for it: up's table and --json name the topics, and the node logs are kept."""
    from regen_suspension.config import find_config, load_yaml

    params = load_yaml(find_config("nodes.yaml"))
    params["/bag_logger"] = {"ros__parameters": {"queue_depth": 1}}
    # a dropped /clock is an acknowledgement that never comes: stop waiting for it after 1 s, not 10
    params["/road_vehicle"]["ros__parameters"]["recorder_timeout"] = 1.0
    cfg = tmp_path / "nodes.yaml"
    cfg.write_text(yaml.safe_dump(params))
    bag, out = tmp_path / "bag", tmp_path / "up.json"
    up = procs.start(
        [CLI, "up", "--config", str(cfg), "--duration", "3", "--bag", str(bag), "--json", str(out), "--quiet"]
    )
    logger = _logger_of(up)
    deadline = time.monotonic() + 60
    while sum(f.stat().st_size for f in bag.glob("*.mcap")) < 1000 and time.monotonic() < deadline:
        time.sleep(0.05)
    os.kill(logger, signal.SIGSTOP)  # the 50 steps in flight then meet a 1-deep queue
    time.sleep(1.0)
    os.kill(logger, signal.SIGCONT)
    text, err = up.communicate(timeout=300)
    assert up.returncode == 0, err[-3000:]
    extra = json.loads(out.read_text())["extra"]
    drops = extra["dropped_messages"]
    lost = {t: n for t, n in drops.items() if n}
    assert lost, drops
    with Bag(bag) as b:
        assert drops == dropped_messages(b)
    assert f"the bag lost {sum(lost.values())} messages" in err
    assert extra["log_dir"] and (Path(extra["log_dir"]) / f"{T.NODE_BAG_LOGGER}.log").is_file()
    assert "dropped messages: " in text and "none on" not in text
    shutil.rmtree(extra["log_dir"])  # kept for the user; a test leaves nothing behind
