"""Start and stop the vehicle's node processes (no rclpy; used by ``regen-suspension up``).

Every node runs in its own process group (``start_new_session``) so that a
Ctrl-C in the terminal reaches only ``up``, which then stops the children in
order: SIGINT (rclpy shuts down cleanly), then SIGTERM, then SIGKILL, and
``fastdds shm clean`` if anything had to be killed (a killed Fast DDS
participant leaves its shared-memory segments in /dev/shm).

No orphans, even if ``up`` itself is SIGKILLed: each child asks the kernel for
SIGTERM when its parent dies (``prctl(PR_SET_PDEATHSIG)``, set between fork and
exec) and exits at once if the parent is already gone by then. rclpy turns that
SIGTERM into a clean shutdown (the bag logger still finalises its bag).

The nodes of a distributed bring-up (:meth:`VehicleProcesses.start_node`) are forked by the node fork
server (:class:`ForkServer`, ``nodes/_forkserver.py``), a child of ``up`` that has imported them once:
each is still its own process (group, log, title, exit status), without the ≈ 1.3 s of CPU of imports
and set-up every one of seven processes repeated on two cores.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import json
import math
import os
import shlex
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, NamedTuple

from regen_suspension.bringup import NodeSpec, ros_args
from regen_suspension.process import SHUTDOWN_WATCHDOG_SIGNAL

__all__ = [
    "CpuReport",
    "ForkServer",
    "ForkServerError",
    "ForkedProcess",
    "NodeCpuMeter",
    "NodeProcess",
    "VehicleProcesses",
    "die_with_parent",
]

_PR_SET_PDEATHSIG = 1
#: wall time a stuck node gets to write its thread stacks (SIGUSR1) before SIGKILL [s]
STACK_DUMP_S = 1.0
#: wall time the node fork server may take to import the nodes and answer a request [s] (≈ 1.5 s idle)
FORK_SERVER_START_S = 120.0


def _load_prctl() -> object | None:
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        return None


_PRCTL = _load_prctl()  # looked up before any fork: the child only calls it


def _clock_ticks_per_s() -> int:
    """``SC_CLK_TCK``, the unit of the CPU times in ``/proc/<pid>/stat``; 0 where there is none."""
    try:
        return int(os.sysconf("SC_CLK_TCK"))
    except (AttributeError, ValueError, OSError):  # pragma: no cover - not POSIX
        return 0


def _usable_cpus() -> int:
    """The CPUs this process may run on (its affinity: a container's share), else the machine's."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 0


def die_with_parent(parent_pid: int, sig: int = signal.SIGTERM) -> None:
    """``preexec_fn``: have the kernel send ``sig`` to this child when ``parent_pid`` dies.

    Runs in the child between fork and exec; if the parent died before the
    request took effect, the child leaves at once.
    """
    if _PRCTL is not None:
        _PRCTL(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)  # type: ignore[operator]
    if os.getppid() != parent_pid:
        os._exit(1)


class ForkServerError(RuntimeError):
    """The node fork server could not start a node (it failed to import the nodes, or it died)."""


class ForkServer:
    """The client of the node fork server (``python -m regen_suspension.nodes._forkserver``).

    The server is a child of this process in its own process group, with its log at ``log_path``; it
    imports the nodes at once, so starting it early overlaps that with whatever comes before the first
    :meth:`spawn`. A reader thread takes its replies (the pids it forked, their exit statuses).
    """

    def __init__(self, python: str, env: dict[str, str], log_path: Path) -> None:
        self.log_path = Path(log_path)
        self._log = open(self.log_path, "wb")
        parent = os.getpid()
        self.popen = subprocess.Popen(
            [python, "-m", "regen_suspension.nodes._forkserver"],
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._log,
            start_new_session=True,
            preexec_fn=lambda: die_with_parent(parent),
        )
        self._cond = threading.Condition()
        self._started: deque[int | str] = deque()  # a pid, or why the request failed
        self._exited: dict[int, int] = {}
        self._eof = False
        self._reader = threading.Thread(target=self._read, name="forkserver-replies", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        stdout = self.popen.stdout
        assert stdout is not None
        fd = stdout.fileno()
        pending = b""
        while True:
            try:
                chunk = os.read(fd, 65536)
            except OSError:
                chunk = b""
            if not chunk:
                break
            pending += chunk
            *lines, pending = pending.split(b"\n")
            with self._cond:
                for line in lines:
                    msg = json.loads(line)
                    if "started" in msg:
                        self._started.append(int(msg["started"]))
                    elif "error" in msg:
                        self._started.append(str(msg["error"]))
                    elif "exited" in msg:
                        self._exited[int(msg["exited"])] = int(msg["status"])
                self._cond.notify_all()
        with self._cond:
            self._eof = True
            self._cond.notify_all()

    def _failure(self, what: str) -> ForkServerError:
        try:
            tail = "\n".join(self.log_path.read_text(errors="replace").splitlines()[-15:])
        except OSError:
            tail = ""
        return ForkServerError(
            f"the node fork server {what} (its log: {self.log_path})" + (f":\n{tail}" if tail else "")
        )

    def spawn(self, module: str, argv: list[str], log_path: Path, title: str) -> ForkedProcess:
        """Fork a node process that runs ``module``'s ``main()`` with ``sys.argv = [module, *argv]``."""
        req = {"module": module, "argv": argv, "log": str(log_path), "title": title}
        stdin = self.popen.stdin
        assert stdin is not None
        try:
            stdin.write((json.dumps(req) + "\n").encode())
            stdin.flush()
        except (BrokenPipeError, ValueError) as exc:
            raise self._failure(f"is gone ({exc})") from None
        with self._cond:
            if not self._cond.wait_for(lambda: self._started or self._eof, FORK_SERVER_START_S):
                raise self._failure(f"did not answer within {FORK_SERVER_START_S:g} s")
            if not self._started:
                raise self._failure(f"exited with status {self.popen.wait()}")
            pid = self._started.popleft()
        if isinstance(pid, str):
            raise ForkServerError(f"the node fork server could not start {module}: {pid}")
        return ForkedProcess(pid, self)

    def exit_status(self, pid: int) -> int | None:
        """``pid``'s exit status (−signal if a signal ended it) once the server has reaped it, else None.

        Should the server itself be gone, a child that no longer exists counts as ended with status 1."""
        with self._cond:
            if pid in self._exited:
                return self._exited[pid]
            gone = self._eof
        if gone:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                return 1
            except PermissionError:
                pass
        return None

    def wait_exit(self, pid: int, timeout_s: float | None) -> int:
        """Wait for ``pid`` to end (``subprocess.TimeoutExpired`` after ``timeout_s``)."""
        end = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            status = self.exit_status(pid)
            if status is not None:
                return status
            left = 0.1 if end is None else min(0.1, end - time.monotonic())
            if left <= 0.0:
                raise subprocess.TimeoutExpired(f"pid {pid}", timeout_s or 0.0)
            with self._cond:
                self._cond.wait(left)

    def close(self, timeout_s: float = 10.0) -> None:
        """No more requests: the server ends once its children have (killed after ``timeout_s``)."""
        if self.popen.stdin is not None and not self.popen.stdin.closed:
            try:
                self.popen.stdin.close()
            except OSError:
                pass
        try:
            self.popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait()
        self._reader.join(timeout=5.0)
        self._log.close()


class ForkedProcess:
    """A node process the fork server started: what the launcher uses of ``subprocess.Popen``."""

    def __init__(self, pid: int, server: ForkServer) -> None:
        self.pid = pid
        self.returncode: int | None = None
        self._server = server

    def poll(self) -> int | None:
        if self.returncode is None:
            self.returncode = self._server.exit_status(self.pid)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        if self.returncode is None:
            self.returncode = self._server.wait_exit(self.pid, timeout)
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:  # never a pid the server has reaped (it may have been reused)
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


@dataclass
class NodeProcess:
    """One child process and its log file."""

    label: str
    args: list[str]
    log_path: Path
    popen: subprocess.Popen[bytes] | ForkedProcess
    log: IO[bytes] | None = field(default=None, repr=False)

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def log_tail(self, n: int = 15) -> str:
        try:
            lines = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(lines[-n:])


class VehicleProcesses:
    """The set of node processes of one bring-up.

    Parameters
    ----------
    env
        Environment of the children (``ros_env.ros_child_env``).
    log_dir
        One ``<label>.log`` per process (stdout and stderr).
    python
        Interpreter for the children (default: this one).
    """

    def __init__(self, env: dict[str, str], log_dir: Path, python: str | None = None) -> None:
        self.env = env
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.python = python or sys.executable
        self.server: ForkServer | None = None
        self.procs: list[NodeProcess] = []
        self.killed: list[str] = []
        #: (label, exit status) of the children that :meth:`stop` asked to end and that ended by
        #: themselves with an error status (> 0)
        self.failed_stops: list[tuple[str, int]] = []
        #: the children that :meth:`stop` asked to end and that their shutdown watchdog ended (their
        #: teardown hung after the work was done: ``nodes._runtime.shutdown_watchdog``)
        self.watchdog_stops: list[str] = []

    def start(self, label: str, args: list[str]) -> NodeProcess:
        """Start ``args`` as a child in its own process group."""
        log_path = self.log_dir / f"{label}.log"
        log = open(log_path, "wb")
        parent = os.getpid()
        popen = subprocess.Popen(
            args,
            env=self.env,
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
            preexec_fn=lambda: die_with_parent(parent),
        )
        p = NodeProcess(label, args, log_path, popen, log)
        self.procs.append(p)
        return p

    def start_node(self, spec: NodeSpec, params_files: list[str]) -> NodeProcess:
        """Start one node of the table as ``python -m <module> --ros-args ...`` would, forked from the node
        fork server (its log: ``forkserver.log``)."""
        argv = list(ros_args(spec, params_files))
        args = [self.python, "-m", spec.module, *argv]
        server = self.start_fork_server()
        log_path = self.log_dir / f"{spec.label}.log"
        p = NodeProcess(spec.label, args, log_path, server.spawn(spec.module, argv, log_path, shlex.join(args)))
        self.procs.append(p)
        return p

    def start_fork_server(self) -> ForkServer:
        """The node fork server, started now if it is not running (it imports the nodes at once)."""
        if self.server is None:
            self.server = ForkServer(self.python, self.env, self.log_dir / "forkserver.log")
        return self.server

    def start_single(self, params_files: list[str], bag: bool, prefix: str = "") -> NodeProcess:
        """Start every node in one process on one executor (under the vehicle namespace ``prefix``)."""
        args = [self.python, "-m", "regen_suspension.nodes.single_process"]
        if bag:
            args.append("--bag")
        if prefix:
            args += ["--namespace", prefix]
        args += ["--ros-args"]
        for f in params_files:
            args += ["--params-file", f]
        return self.start("vehicle", args)

    def dead(self) -> list[NodeProcess]:
        """Children that have exited."""
        return [p for p in self.procs if not p.alive()]

    def find(self, label: str) -> NodeProcess | None:
        for p in reversed(self.procs):
            if p.label == label:
                return p
        return None

    def resident_memory_bytes(self) -> int:
        """Sum of the children's resident set sizes (VmRSS) [bytes], the node fork server's included: shared
        libraries and pages count once per process (numba's LLVM, ≈ 115 MB, in each corner node)."""
        return self._sum_kib("status", "VmRSS:") * 1024

    def proportional_memory_bytes(self) -> int:
        """Sum of the children's proportional set sizes (Pss: each shared page divided among the
        processes that map it) [bytes], the node fork server's included: the memory the node processes
        take together."""
        return self._sum_kib("smaps_rollup", "Pss:") * 1024

    def cpu_seconds(self) -> dict[str, float]:
        """CPU time (user + system) each running child has used so far [s], by label.

        From ``/proc/<pid>/stat`` (Linux); a child that has exited or cannot be read is left out,
        and so is everything on a system without ``/proc``.
        """
        tick = _clock_ticks_per_s()
        out: dict[str, float] = {}
        if tick <= 0:
            return out
        for p, stat in self._proc_files("stat"):
            # the fields after the command name in parentheses (which may itself hold spaces)
            fields = stat.rsplit(")", 1)[-1].split()
            try:
                utime, stime = int(fields[11]), int(fields[12])  # fields 14 and 15 of proc(5)
            except (IndexError, ValueError):
                continue
            out[p.label] = out.get(p.label, 0.0) + (utime + stime) / tick
        return out

    def _sum_kib(self, proc_file: str, key: str) -> int:
        texts = [text for _p, text in self._proc_files(proc_file)]
        if self.server is not None and self.server.popen.poll() is None:
            try:  # the pages it shares with the nodes it forked are theirs as much as its own
                texts.append(Path(f"/proc/{self.server.popen.pid}/{proc_file}").read_text())
            except OSError:
                pass
        total = 0
        for text in texts:
            for line in text.splitlines():
                if line.startswith(key):
                    total += int(line.split()[1])
                    break
        return total

    def _proc_files(self, name: str) -> Iterator[tuple[NodeProcess, str]]:
        """``/proc/<pid>/<name>`` of each running child, with the child; one that has exited or cannot
        be read is left out."""
        for p in self.procs:
            if not p.alive():
                continue
            try:
                text = Path(f"/proc/{p.pid}/{name}").read_text()
            except OSError:
                continue
            yield p, text

    def _signal(self, procs: list[NodeProcess], sig: int) -> None:
        for p in procs:
            if p.alive():
                try:
                    os.killpg(p.pid, sig)
                except ProcessLookupError:
                    pass

    def _wait(self, procs: list[NodeProcess], timeout_s: float) -> list[NodeProcess]:
        end = time.monotonic() + timeout_s
        for p in procs:
            try:
                p.popen.wait(timeout=max(0.0, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        return [p for p in procs if p.alive()]

    def stop(self, procs: list[NodeProcess] | None = None, sigint_s: float = 10.0, sigterm_s: float = 3.0) -> bool:
        """Stop children: SIGINT, then SIGTERM, then SIGKILL; returns True if none had to be killed (those
        that ended by themselves with an error status are in :attr:`failed_stops`)."""
        targets = list(self.procs if procs is None else procs)
        asked = [p for p in targets if p.alive()]
        self._signal(targets, signal.SIGINT)
        left = self._wait(targets, sigint_s)
        if left:
            self._signal(left, signal.SIGTERM)
            left = self._wait(left, sigterm_s)
        clean = not left
        self.failed_stops += [
            (p.label, int(p.popen.returncode or 0)) for p in asked if p not in left and (p.popen.returncode or 0) > 0
        ]
        watchdog = [p for p in asked if p not in left and p.popen.returncode == -SHUTDOWN_WATCHDOG_SIGNAL]
        self.watchdog_stops += [p.label for p in watchdog]
        if left:
            self.killed += [p.label for p in left]
            # where they hang, into their logs (nodes/_runtime.init_ros: faulthandler on SIGUSR1)
            self._signal(left, signal.SIGUSR1)
            self._wait(left, STACK_DUMP_S)
            self._signal(left, signal.SIGKILL)
            self._wait(left, 5.0)
        # a process group may hold grandchildren; make sure nothing of ours is left
        for p in targets:
            try:
                os.killpg(p.pid, 0)
            except (ProcessLookupError, PermissionError):
                continue
            self._signal([p], signal.SIGKILL)
            self.killed.append(f"{p.label} (a process left in its group)")
            clean = False
        for p in targets:
            if p.log is not None:
                p.log.close()
                p.log = None
        if self.server is not None and not any(p.alive() for p in self.procs if isinstance(p.popen, ForkedProcess)):
            self.server.close()  # every node it forked has ended: it ends too
            self.server = None
        if not clean or watchdog:  # a process ended before deleting its DDS participant
            self.shm_clean()
        return clean

    def shm_clean(self) -> None:
        """``fastdds shm clean``: remove shared-memory segments of dead participants."""
        fastdds = Path(self.python).parent / "fastdds"
        cmd = [str(fastdds) if fastdds.exists() else "fastdds", "shm", "clean"]
        try:
            subprocess.run(cmd, env=self.env, capture_output=True, timeout=30, check=False)
        except (OSError, subprocess.SubprocessError):
            pass


class CpuReport(NamedTuple):
    """CPU time of the node processes over a span of wall time (:class:`NodeCpuMeter`)."""

    cpu_s: dict[str, float]  # by process label [s]
    wall_s: float  # the span [s]
    cores: int  # CPUs the processes may use (the affinity of up's process)

    @property
    def share(self) -> float:
        """The processes' CPU as a share of all cores over the span (1.0: every core busy)."""
        return sum(self.cpu_s.values()) / (self.wall_s * self.cores) if self.wall_s > 0 and self.cores else math.nan


class NodeCpuMeter:
    """CPU time each node process spends between :meth:`start` and the last :meth:`sample`.

    ``up`` samples it every progress tick: a process that exits (the road vehicle at the end of
    its run) keeps its last sample, at most one tick old.
    """

    def __init__(self, procs: VehicleProcesses) -> None:
        self.procs = procs
        self._first: dict[str, float] | None = None
        self._latest: dict[str, float] = {}
        self._t_first = self._t_latest = 0.0

    @property
    def running(self) -> bool:
        return self._first is not None

    def start(self) -> None:
        """The span starts now (the run's first step)."""
        self._first = self.procs.cpu_seconds()
        self._latest = dict(self._first)
        self._t_first = self._t_latest = time.monotonic()

    def sample(self) -> None:
        """Read every running process's CPU time again (nothing before :meth:`start`)."""
        if self._first is None:
            return
        self._latest.update(self.procs.cpu_seconds())
        self._t_latest = time.monotonic()

    def report(self) -> CpuReport | None:
        """The CPU of each process over the span; None before :meth:`start` or without ``/proc``."""
        if self._first is None or not self._latest:
            return None
        first = self._first
        cpu = {label: max(0.0, t - first.get(label, 0.0)) for label, t in self._latest.items()}
        return CpuReport(cpu, self._t_latest - self._t_first, _usable_cpus())
