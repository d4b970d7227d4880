"""``up``'s CPU of each node process (``launcher.NodeCpuMeter``), on real child processes."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

from regen_suspension.launcher import NodeCpuMeter, VehicleProcesses

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="needs Linux /proc")

_BUSY = "import time\nend = time.monotonic() + 30\nwhile time.monotonic() < end:\n    pass\n"
_IDLE = "import time\ntime.sleep(30)\n"


def test_the_meter_counts_each_process_over_its_span_only(tmp_path: Path) -> None:
    """A process that spins uses about the span in CPU, one that sleeps about none; what a process
    used before ``start`` is not counted, and one that exits keeps its last sample."""
    vp = VehicleProcesses({"PATH": "/usr/bin:/bin"}, tmp_path)
    try:
        busy = vp.start("busy", [sys.executable, "-c", _BUSY])
        vp.start("idle", [sys.executable, "-c", _IDLE])
        time.sleep(1.0)  # CPU used before the span (the interpreter's start, the busy loop)
        before = vp.cpu_seconds()
        assert before["busy"] > 0.3 and set(before) == {"busy", "idle"}
        meter = NodeCpuMeter(vp)
        assert meter.report() is None and not meter.running
        meter.sample()  # before start: nothing
        assert meter.report() is None
        meter.start()
        for _ in range(8):
            time.sleep(0.25)
            meter.sample()
        busy.popen.kill()
        busy.popen.wait()
        time.sleep(0.3)
        meter.sample()  # busy has exited: its last sample stays
        r = meter.report()
        assert r is not None
        assert 1.9 < r.wall_s < 4.0, r
        # the spinning child had a core most of the span (two cores, nothing else of ours running);
        # its CPU before start is not in it
        assert 0.5 * (r.wall_s - 0.3) < r.cpu_s["busy"] <= r.wall_s + 0.05, r
        assert r.cpu_s["idle"] < 0.1, r
        assert r.cores >= 1 and 0.0 < r.share <= 1.0
    finally:
        vp.stop(sigint_s=1.0, sigterm_s=1.0)


def test_an_exited_process_is_left_out_of_a_first_reading(tmp_path: Path) -> None:
    vp = VehicleProcesses({"PATH": "/usr/bin:/bin"}, tmp_path)
    p = vp.start("gone", [sys.executable, "-c", "pass"])
    p.popen.wait()
    assert vp.cpu_seconds() == {}
    meter = NodeCpuMeter(vp)
    meter.start()
    assert meter.report() is None  # nothing to report on
