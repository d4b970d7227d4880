"""Shared fixtures: isolated DDS domains and tracked child processes.

Graph-tier tests never initialise rclpy in the pytest process: they start real
nodes as child processes (``procs.start``) with an environment from
``ros_env`` (a ROS_DOMAIN_ID claimed with a file lock plus localhost-only
discovery), so parallel runs on one machine never see each other. At teardown
every child still alive is stopped (SIGINT, then SIGKILL) and the test fails if
it had to be killed or if Fast DDS shared-memory segments were left behind.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import pytest

from regen_suspension.ros_env import (
    claim_domain_id,
    leaked_shm_segments,
    ros_child_env,
    shm_segments_of_process_groups,
)

REPO = Path(__file__).resolve().parent.parent
PYTHON = sys.executable


@pytest.fixture(scope="session")
def ros_domain() -> Iterator[int]:
    """A ROS_DOMAIN_ID held exclusively by this test session."""
    with claim_domain_id(preferred=os.getpid() % 100 + 1) as claim:
        yield claim.domain_id


@pytest.fixture()
def ros_env(ros_domain: int) -> dict[str, str]:
    """Environment for child processes: own domain, localhost discovery, repo on PYTHONPATH."""
    env = ros_child_env(ros_domain)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


class Processes:
    """Starts children in their own process group and guarantees they end."""

    def __init__(self, env: dict[str, str]) -> None:
        self.env = env
        self.children: list[subprocess.Popen[str]] = []
        self.killed: list[str] = []
        self.segments: set[str] = set()

    def start(
        self, args: Sequence[str], env: dict[str, str] | None = None, stdout: int | None = subprocess.PIPE
    ) -> subprocess.Popen[str]:
        """Start ``args`` in a new session (process group) with the isolated environment."""
        p = subprocess.Popen(
            list(args),
            env=self.env if env is None else env,
            stdout=stdout,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
            cwd=str(REPO),
        )
        self.children.append(p)
        return p

    def python(self, script: str | Path, *args: str, env: dict[str, str] | None = None) -> subprocess.Popen[str]:
        """Start a Python script with this venv's interpreter."""
        return self.start([PYTHON, str(script), *args], env=env)

    @staticmethod
    def wait_line(p: subprocess.Popen[str], text: str, timeout: float = 20.0) -> str:
        """Read the child's stdout until a line containing ``text`` (or fail)."""
        assert p.stdout is not None
        end = time.monotonic() + timeout
        seen = []
        while time.monotonic() < end:
            line = p.stdout.readline()
            if not line:
                if p.poll() is not None:
                    break
                continue
            seen.append(line)
            if text in line:
                return line
        err = p.stderr.read() if p.stderr and p.poll() is not None else ""
        raise AssertionError(f"no line with {text!r} from child; stdout={seen!r} stderr={err[-2000:]!r}")

    def stop_all(self) -> None:
        """SIGINT every child's process group, SIGKILL what is left after 10 s."""
        self.segments |= shm_segments_of_process_groups({p.pid for p in self.children if p.poll() is None})
        for p in self.children:
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGINT)
                except ProcessLookupError:
                    continue
        deadline = time.monotonic() + 10.0
        for p in self.children:
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.killed.append(str(p.args))
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        for p in self.children:
            for stream in (p.stdout, p.stderr):
                if stream:
                    stream.close()


@pytest.fixture()
def procs(ros_env: dict[str, str]) -> Iterator[Processes]:
    """Tracked child processes; fails the test if any had to be killed or leaked shm."""
    tracker = Processes(ros_env)
    try:
        yield tracker
    finally:
        tracker.stop_all()
    time.sleep(0.2)
    leaked = leaked_shm_segments(tracker.segments)
    assert not tracker.killed, f"children ignored SIGINT and were killed: {tracker.killed}"
    assert not leaked, f"Fast DDS shared-memory segments left behind: {sorted(leaked)}"


def child_pids(pid: int) -> list[int]:
    """Direct children of ``pid`` (from /proc; no psutil needed)."""
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            continue
    return out


def descendant_pids(pid: int) -> list[int]:
    """Children of ``pid``, their children and so on (``up``'s nodes are children of its node fork server)."""
    out: list[int] = []
    todo = [pid]
    while todo:
        kids = child_pids(todo.pop())
        out += kids
        todo += kids
    return out


def process_cmdline(pid: int) -> str:
    """``pid``'s command line joined by spaces, "" once it has gone."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""
