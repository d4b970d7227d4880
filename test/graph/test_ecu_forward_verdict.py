"""An axle ECU answers a forwarded command or damping change with the corner's own verdict (issue 10, item 12).

``/front/axle_ecu`` and ``/fl/corner_controller`` as separate processes (no vehicle:
the corner sits in its start state). ``fl.command enable`` used to be reported a
success through the ECU while the corner rejected it (the verdict only reached the
ECU's log); now the ECU's set-parameters service answers once the corner has, with
the corner's reason, and keeps its old value on a rejection.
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
pytestmark = [pytest.mark.graph, pytest.mark.slow]  # ~30 s: a vehicle (or two nodes) brought up


def _cli(procs: Processes, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([CLI, *args], env=procs.env, capture_output=True, text=True, timeout=60)


def _wait_ok(procs: Processes, *args: str, timeout: float = 40.0) -> subprocess.CompletedProcess[str]:
    end = time.monotonic() + timeout
    r = _cli(procs, *args)
    while r.returncode != 0 and time.monotonic() < end:
        time.sleep(0.5)
        r = _cli(procs, *args)
    assert r.returncode == 0, (args, r.stdout, r.stderr)
    return r


def test_ecu_reports_the_corners_verdict_and_reason(procs: Processes) -> None:
    corner = procs.start([CLI, "run", "corner_controller", "--ros-args", "-r", "__ns:=/fl"])
    ecu = procs.start([CLI, "run", "axle_ecu", "--ros-args", "-r", "__ns:=/front"])
    _wait_ok(procs, "param", "get", "fl", "damping.ceq")
    _wait_ok(procs, "param", "get", "front", "fl.command")
    # the ECU must see the corner's services before it forwards (else: "not running")
    end = time.monotonic() + 30
    r = _cli(procs, "param", "set", "front", "fl.command", "idle")
    while "not available" in r.stderr + r.stdout and time.monotonic() < end:
        time.sleep(0.5)
        r = _cli(procs, "param", "set", "front", "fl.command", "idle")
    first = r
    # whatever the start state, one of idle / enable is a wrong-state command: both in a row, then the same again
    second = _cli(procs, "param", "set", "front", "fl.command", "idle")  # idle while idle: the corner refuses
    assert second.returncode == 1, (first.stdout, first.stderr, second.stdout, second.stderr)
    assert "rejected idle" in second.stderr and "/fl/corner_controller" in second.stderr, second.stderr
    held = _cli(procs, "param", "get", "front", "fl.command")
    ok = _cli(procs, "param", "set", "front", "fl.command", "enable")  # a: READY -> EXECUTING
    assert ok.returncode == 0, (ok.stdout, ok.stderr)
    assert "enable" in _cli(procs, "param", "get", "front", "fl.command").stdout
    again = _cli(procs, "param", "set", "front", "fl.command", "enable")  # enable while EXECUTING
    assert again.returncode == 1 and "rejected enable" in again.stderr, (again.stdout, again.stderr)
    # the corner's own reason (its state machine's message) comes through, one line
    assert again.stderr.strip().count("\n") == 0, again.stderr
    reset = _cli(procs, "param", "set", "front", "fl.command", "reset")  # no fault to reset
    assert reset.returncode == 1 and "rejected reset" in reset.stderr, (reset.stdout, reset.stderr)
    assert "enable" in _cli(procs, "param", "get", "front", "fl.command").stdout  # the old value stays
    # a forwarded damping change comes back with the corner's acceptance, and the corner has it
    set_ceq = _cli(procs, "param", "set", "front", "fl.damping.ceq", "41.5")
    assert set_ceq.returncode == 0, (set_ceq.stdout, set_ceq.stderr)
    assert "41.5" in _cli(procs, "param", "get", "fl", "damping.ceq").stdout
    assert held.returncode == 0
    for p in (ecu, corner):
        p.send_signal(signal.SIGINT)
        p.communicate(timeout=30)
