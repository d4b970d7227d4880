"""An axle ECU never reports success for a change that cannot reach its corner (issue 10, item 12).

A lone ``/front/axle_ecu`` with no corner running: ``fr.damping.ceq`` and ``fr.command``
used to be accepted (the forward failed later, in the log only); now the parameter
service rejects them with the reason, and the value stays.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from test.conftest import Processes

CLI = str(Path(sys.executable).parent / "regen-suspension")
pytestmark = [pytest.mark.graph]


def _cli(procs: Processes, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([CLI, *args], env=procs.env, capture_output=True, text=True, timeout=60)


def test_ecu_rejects_changes_for_a_corner_that_is_not_running(procs: Processes) -> None:
    ecu = procs.start([CLI, "run", "axle_ecu", "--ros-args", "-r", "__ns:=/front"])
    deadline = time.monotonic() + 30
    before = None
    while time.monotonic() < deadline:
        before = _cli(procs, "param", "get", "front", "fr.damping.ceq")
        if before.returncode == 0:
            break
        time.sleep(0.5)
    assert before is not None and before.returncode == 0, before.stderr if before else ""
    r = _cli(procs, "param", "set", "front", "fr.damping.ceq", "55")
    assert r.returncode == 1 and "not running" in r.stderr, (r.stdout, r.stderr)
    r = _cli(procs, "param", "set", "front", "fr.command", "enable")
    assert r.returncode == 1 and "not available" in r.stderr, (r.stdout, r.stderr)
    r = _cli(procs, "param", "set", "front", "", "1")  # an empty name used to return success
    assert r.returncode != 0, (r.stdout, r.stderr)
    after = _cli(procs, "param", "get", "front", "fr.damping.ceq")
    assert after.stdout == before.stdout  # nothing changed
    ecu.send_signal(signal.SIGINT)
    ecu.communicate(timeout=30)
