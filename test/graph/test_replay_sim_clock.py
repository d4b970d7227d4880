"""``replay --clock`` publishes the bag's sim time (issue 11, item 6): a corner controller driven by a
replayed road run stamps its state with sim time, and the /clock it hears is the recorded one."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from regen_suspension import topics as T
from regen_suspension.bags.reader import Bag
from regen_suspension.bags.synthetic import SyntheticRun, write_synthetic_bag
from test.conftest import Processes

CLI = str(Path(sys.executable).parent / "regen-suspension")
VENV_BIN = Path(sys.executable).parent
pytestmark = pytest.mark.graph


def test_replay_clock_drives_a_corner_on_the_bags_sim_time(procs: Processes, tmp_path: Path) -> None:
    src = tmp_path / "road"
    write_synthetic_bag(src, SyntheticRun(duration_s=2.0, full=True))  # log times in 2023, sim 0..2 s
    exc, state = T.corner_topic("fl", T.EXCITATION), T.corner_topic("fl", T.CORNER_STATE)
    ctl = procs.start([CLI, "run", "corner_controller", "--ros-args", "-r", "__ns:=/fl", "-p", "use_sim_time:=true"])
    rec = tmp_path / "rec"
    logger = procs.start(
        [str(VENV_BIN / "bag_logger"), "--ros-args", "-p", f"output:={rec}", "-p", f"topics:=[{state},{T.CLOCK}]"]
    )
    procs.wait_line(logger, "recording to")
    # the logger subscribes to a topic once it has discovered it: replay only after it hears the corner's state
    # (on a loaded machine the corner and then the logger's discovery can take seconds)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        r = subprocess.run([CLI, "topic", "info", state], env=procs.env, capture_output=True, text=True, timeout=60)
        if "Subscription count: 0" not in r.stdout and "Subscription count:" in r.stdout:
            break
        time.sleep(0.5)
    else:
        raise AssertionError(f"the logger never subscribed to {state}: {r.stdout} {r.stderr}")
    rp = procs.start([CLI, "replay", str(src), "--topics", exc, "--clock", "--wait-for-subscribers", "20"])
    _, err = rp.communicate(timeout=120)
    assert rp.returncode == 0, err
    logger.send_signal(signal.SIGINT)
    logger.communicate(timeout=30)
    ctl.send_signal(signal.SIGINT)
    ctl.communicate(timeout=30)
    with Bag(rec) as b:
        clock = b.read_fields(T.CLOCK, ["clock.sec", "clock.nanosec"])
        st = b.read_fields(state, ["header.stamp.sec", "header.stamp.nanosec"])
    t_clock = clock["clock.sec"] + 1e-9 * clock["clock.nanosec"]
    t_state = st["header.stamp.sec"] + 1e-9 * st["header.stamp.nanosec"]
    assert t_clock.size > 50 and np.all(np.diff(t_clock) >= 0)
    assert 0.0 <= t_clock.min() and t_clock.max() <= 2.0 + 1e-9  # the recorded sim time, not 2023's log time
    assert t_clock.max() > 1.9
    assert t_state.size > 150  # 100 Hz of sim time over ~2 s
    assert 0.0 < t_state.min() and t_state.max() <= 2.0 + 1e-9
