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
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, NamedTuple

from regen_suspension.bringup import NodeSpec, ros_args
from regen_suspension.process import SHUTDOWN_WATCHDOG_SIGNAL

__all__ = ["CpuReport", "NodeCpuMeter", "NodeProcess", "VehicleProcesses", "die_with_parent"]

_PR_SET_PDEATHSIG = 1
#: wall time a stuck node gets to write its thread stacks (SIGUSR1) before SIGKILL [s]
STACK_DUMP_S = 1.0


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


@dataclass
class NodeProcess:
    """One child process and its log file."""

    label: str
    args: list[str]
    log_path: Path
    popen: subprocess.Popen[bytes]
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
        """Start one node of the table as ``python -m <module> --ros-args ...``."""
        return self.start(spec.label, [self.python, "-m", spec.module, *ros_args(spec, params_files)])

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
        """Sum of the children's resident set sizes (VmRSS) [bytes]: shared libraries count once
        per process (numba's LLVM, ≈ 115 MB, in each corner node)."""
        return self._sum_kib("status", "VmRSS:") * 1024

    def proportional_memory_bytes(self) -> int:
        """Sum of the children's proportional set sizes (Pss: each shared page divided among the
        processes that map it) [bytes]: the memory the node processes take together."""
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
        total = 0
        for _p, text in self._proc_files(proc_file):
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
            (p.label, int(p.popen.returncode)) for p in asked if p not in left and (p.popen.returncode or 0) > 0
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
