"""The node fork server (nodes/_forkserver.py, launcher.ForkServer): a node process forked from it is
what ``python -m <module>`` would start (its own process group, log, title, exit status, death with
its parent), and a server that cannot import the nodes is an error that names its log."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from regen_suspension.launcher import ForkServer, ForkServerError

REPO = Path(__file__).resolve().parents[3]
CHILD = "test.unit.vehicle_ros.forked_child"


def _env(extra_path: str = "") -> dict[str, str]:
    path = os.pathsep.join(p for p in (extra_path, str(REPO), os.environ.get("PYTHONPATH", "")) if p)
    return {**os.environ, "PYTHONPATH": path}


@pytest.fixture
def server(tmp_path: Path) -> Iterator[ForkServer]:
    s = ForkServer(sys.executable, _env(), tmp_path / "forkserver.log")
    try:
        yield s
    finally:
        s.close(timeout_s=10.0)


def _until(cond: Callable[[], bool], timeout_s: float = 20.0) -> None:
    end = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < end:
        time.sleep(0.02)
    assert cond(), "timed out"


def test_a_forked_process_is_like_an_exec_started_one(server: ForkServer, tmp_path: Path) -> None:
    log = tmp_path / "talk.log"
    title = f"{sys.executable} -m {CHILD} talk --ros-args -r __ns:=/fl"
    p = server.spawn(CHILD, ["talk"], log, title)
    _until(lambda: "from C level" in log.read_text())
    text = log.read_text()
    assert "to stdout" in text and "to stderr" in text  # stdout and stderr, Python's and C's, in its log
    assert "imports and set-up done in" in server.log_path.read_text()  # the server's own log says how long
    assert Path(f"/proc/{p.pid}/cmdline").read_bytes().split(b"\0")[0].decode() == title  # what ps shows
    assert Path(f"/proc/{p.pid}/comm").read_text().strip() == "python"
    assert os.getpgid(p.pid) == p.pid and os.getsid(p.pid) == p.pid  # its own session and process group
    assert os.getpgid(p.pid) != os.getpgid(server.popen.pid)
    assert Path(f"/proc/{p.pid}/fd/0").resolve() == Path(os.devnull)
    assert p.poll() is None
    os.killpg(p.pid, signal.SIGKILL)
    assert p.wait(timeout=10) == -signal.SIGKILL and p.returncode == -signal.SIGKILL


@pytest.mark.parametrize(
    ("argv", "status", "in_log"),
    [
        (["exit:0"], 0, ""),
        (["exit:3"], 3, ""),
        (["raise"], 1, "RuntimeError: a node that fails"),  # its traceback in its log
        (["exit-message"], 1, "a message instead of a status"),
    ],
)
def test_exit_statuses_are_the_interpreters(
    server: ForkServer, tmp_path: Path, argv: list[str], status: int, in_log: str
) -> None:
    log = tmp_path / "c.log"
    p = server.spawn(CHILD, argv, log, "t")
    assert p.wait(timeout=20) == status
    assert in_log in log.read_text()


def test_signals_end_it_as_they_end_an_exec_started_one(server: ForkServer, tmp_path: Path) -> None:
    logs = [tmp_path / f"{i}.log" for i in range(2)]
    ps = [server.spawn(CHILD, ["sleep"], log, "t") for log in logs]
    _until(lambda: all("ready" in log.read_text() for log in logs))
    with pytest.raises(subprocess.TimeoutExpired):
        ps[0].wait(timeout=0.2)
    ps[0].send_signal(signal.SIGINT)  # Python's KeyboardInterrupt: the interpreter ends by the SIGINT
    ps[1].terminate()
    assert ps[0].wait(timeout=10) == -signal.SIGINT
    assert ps[1].wait(timeout=10) == -signal.SIGTERM
    assert "KeyboardInterrupt" in logs[0].read_text()


def test_the_nodes_die_with_the_server_and_the_server_ends_after_them(tmp_path: Path) -> None:
    s = ForkServer(sys.executable, _env(), tmp_path / "forkserver.log")
    log = tmp_path / "s.log"
    p = s.spawn(CHILD, ["sleep"], log, "t")
    _until(lambda: "ready" in log.read_text())
    s.popen.kill()  # as when up is SIGKILLed: the server dies, its children get SIGTERM
    _until(lambda: p.poll() is not None)  # gone: its status unknown to anyone but init, so 1
    assert p.returncode == 1 and not Path(f"/proc/{p.pid}").exists()
    s.close()

    s = ForkServer(sys.executable, _env(), tmp_path / "forkserver2.log")
    p = s.spawn(CHILD, ["sleep"], tmp_path / "s2.log", "t")
    s.popen.stdin.close()  # type: ignore[union-attr]  # no more requests: it waits for its child
    time.sleep(0.5)
    assert s.popen.poll() is None
    p.kill()
    assert s.popen.wait(timeout=10) == 0


def test_a_server_that_cannot_import_the_nodes_says_so_and_names_its_log(tmp_path: Path) -> None:
    broken = tmp_path / "broken"
    (broken / "rclpy").mkdir(parents=True)
    (broken / "rclpy" / "__init__.py").write_text("raise ImportError('no rclpy on this path')\n")
    s = ForkServer(sys.executable, _env(str(broken)), tmp_path / "forkserver.log")
    try:
        with pytest.raises(ForkServerError, match=r"forkserver\.log") as err:
            s.spawn(CHILD, ["exit:0"], tmp_path / "c.log", "t")
        assert "no rclpy on this path" in str(err.value)
    finally:
        s.close()


def test_a_log_that_cannot_be_opened_is_an_error_and_the_server_carries_on(server: ForkServer, tmp_path: Path) -> None:
    with pytest.raises(ForkServerError, match="cannot open the log"):
        server.spawn(CHILD, ["exit:0"], tmp_path / "no" / "such" / "dir.log", "t")
    assert server.spawn(CHILD, ["exit:4"], tmp_path / "ok.log", "t").wait(timeout=20) == 4


def _kib(pid: int, proc_file: str, key: str) -> int:
    for line in Path(f"/proc/{pid}/{proc_file}").read_text().splitlines():
        if line.startswith(key):
            return int(line.split()[1])
    raise AssertionError(key)


def test_the_memory_of_the_node_processes_counts_the_fork_server(tmp_path: Path) -> None:
    """The pages the nodes share with the server are theirs as much as its own: up's memory line and the
    memory benchmark sum the server's PSS and RSS with the nodes'."""
    from regen_suspension.launcher import NodeProcess, VehicleProcesses

    procs = VehicleProcesses(_env(), tmp_path)
    server = procs.start_fork_server()
    log = tmp_path / "c.log"
    procs.procs.append(NodeProcess("c", ["t"], log, server.spawn(CHILD, ["sleep"], log, "t")))
    _until(lambda: "ready" in log.read_text())
    child, srv = procs.procs[0].pid, server.popen.pid
    try:
        rss = _kib(child, "status", "VmRSS:") + _kib(srv, "status", "VmRSS:")
        assert procs.resident_memory_bytes() == pytest.approx(rss * 1024, rel=0.05)
        pss = _kib(child, "smaps_rollup", "Pss:") + _kib(srv, "smaps_rollup", "Pss:")
        assert procs.proportional_memory_bytes() == pytest.approx(pss * 1024, rel=0.05)
    finally:
        assert procs.stop(sigint_s=10.0)
    assert procs.server is None and server.popen.returncode == 0  # it ended with its last node
