"""How a node process ends: ``exit_process`` (after ``main()``) and the shutdown watchdog.

Each case runs in a child Python, as ``up`` runs the nodes: the point is what the process does on
its way out (exit status, what reaches its files and pipes, how long it takes).
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from regen_suspension.process import SHUTDOWN_WATCHDOG_SIGNAL

pytestmark = pytest.mark.timeout(120)


def _run(code: str, tmp_path: Path, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    script = tmp_path / "child.py"
    script.write_text(code)
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=timeout)


def test_exit_process_runs_the_exit_handlers_flushes_and_keeps_the_status(tmp_path: Path) -> None:
    done = tmp_path / "atexit.txt"
    code = f"""
import atexit, sys
from regen_suspension.process import exit_process
atexit.register(lambda: open({str(done)!r}, "w").write("ran"))
sys.stdout.write("summary without a newline")  # buffered: lost unless flushed before os._exit
sys.stderr.write("a last warning")
exit_process(3)
print("not reached")
"""
    r = _run(code, tmp_path)
    assert r.returncode == 3
    assert r.stdout == "summary without a newline"
    assert r.stderr.endswith("a last warning")
    assert done.read_text() == "ran"


def test_exit_process_skips_the_interpreters_finalisation(tmp_path: Path) -> None:
    # what the interpreter does after main(): here, waiting for a thread a library left running (the
    # node processes' teardown of numba's LLVM and the modules took ~0.55 s instead); skipped
    code = """
import threading, time
from regen_suspension.process import exit_process

threading.Thread(target=time.sleep, args=(4.0,)).start()  # not a daemon: a normal exit waits for it
exit_process(0)
"""
    t0 = time.monotonic()
    r = _run(code, tmp_path)
    fast = time.monotonic() - t0
    assert r.returncode == 0, r.stderr
    # the control: the same process ending normally waits the thread out
    t0 = time.monotonic()
    r = _run(code.replace("exit_process(0)", "raise SystemExit(0)"), tmp_path)
    normal = time.monotonic() - t0
    assert r.returncode == 0, r.stderr
    assert normal >= 4.0
    assert fast < normal - 2.0


@pytest.mark.parametrize("holds_gil", [False, True])
def test_shutdown_watchdog_ends_a_process_that_hangs_and_says_where(tmp_path: Path, holds_gil: bool) -> None:
    """The watchdog ends a block that hangs, with its own signal (up tells it from a failure), after the
    stacks; also when the hang holds the GIL (a C call that never returns, as rcl's node destruction)."""
    hang = "ctypes.PyDLL(None).sleep(60)" if holds_gil else "time.sleep(60)"
    code = f"""
import ctypes, time
from regen_suspension.nodes._runtime import shutdown_watchdog

def stuck_in_destroy_node():
    {hang}

with shutdown_watchdog(0.5):
    stuck_in_destroy_node()
print("not reached")
"""
    t0 = time.monotonic()
    r = _run(code, tmp_path)
    took = time.monotonic() - t0
    assert r.returncode == -SHUTDOWN_WATCHDOG_SIGNAL, (r.returncode, r.stderr)
    assert "not reached" not in r.stdout
    assert "stuck_in_destroy_node" in r.stderr  # the stack, for the log
    assert took < 30.0


def test_shutdown_watchdog_is_off_once_the_block_is_done(tmp_path: Path) -> None:
    code = """
import time
from regen_suspension.nodes._runtime import shutdown_watchdog

with shutdown_watchdog(0.5):
    pass
time.sleep(1.5)  # past the watchdog's time: it must not fire
print("still here")
"""
    r = _run(code, tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "still here"


def test_shutdown_watchdog_gives_an_outer_timer_back(tmp_path: Path) -> None:
    """A process's own SIGALRM timer (pytest-timeout's signal method, an embedding program) still fires
    after the block, with its own handler."""
    code = """
import signal, time
from regen_suspension.nodes._runtime import shutdown_watchdog

signal.signal(signal.SIGALRM, lambda *a: print("outer fired", flush=True))
signal.setitimer(signal.ITIMER_REAL, 1.5)
with shutdown_watchdog(0.5):
    pass
time.sleep(3.0)
print("done")
"""
    r = _run(code, tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["outer", "fired", "done"], r.stdout
