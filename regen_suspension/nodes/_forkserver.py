"""The node fork server of ``regen-suspension up``: the node processes forked from one that has already
imported them.

Started as ``python -m regen_suspension.nodes._forkserver`` by the launcher
(:class:`regen_suspension.launcher.ForkServer`), it imports rclpy and the vehicle's node modules once and
sets up a fast corner (numba's compiled kernel loaded from its on-disk cache, the valve tables) and the
roads' filter recursion, then forks each node process of the bring-up from itself. A node process started so is the same as one
started with ``python -m <module> --ros-args ...``: its own process, process group, log file (stdout and
stderr), command line (the process title), ``rclpy.init`` and DDS participant, exit status; only the
imports it would have repeated are done (≈ 1.3 s of CPU a process, seven processes on two cores, and the
shared pages of numba's LLVM counted once, docs/performance.md, change 22). Nothing of ROS runs here:
rclpy is imported, never initialised, so no DDS thread exists when the server forks.

Protocol (one JSON object a line). Requests on stdin::

    {"module": "regen_suspension.nodes.corner_controller", "argv": ["--ros-args", ...],
     "log": "/path/fl.log", "title": "python -m regen_suspension.nodes.corner_controller --ros-args ..."}

Replies on stdout: ``{"started": pid}`` (or ``{"error": message}``) for each request in order, ``{"exited": pid, "status": code}`` when a child has ended (``code`` as ``subprocess`` gives it:
the exit status, or −signal). The server ends when its stdin is closed and its last child has ended; it
dies with the launcher (``PR_SET_PDEATHSIG``), and its children die with it.
"""

from __future__ import annotations

import importlib
import json
import os
import selectors
import signal
import sys
import time
import traceback
from typing import Any, NoReturn

__all__ = ["main"]


def _preload() -> None:
    """What every node process would import and set up first."""
    import rclpy  # noqa: F401  (imported, never initialised here)

    from regen_suspension.bringup import vehicle_nodes
    from regen_suspension.physics.iir import lfilter
    from regen_suspension.plant.corner_unit import CornerUnit

    for spec in vehicle_nodes(bag=True):
        importlib.import_module(spec.module)
    # the compiled kernel (numba's target set-up and the cached machine code) and the default
    # corner's valve tables (hydraulics._valve_table), which the corners then find done; the roads'
    # and the ISO filter's compiled recursion, which the road vehicle then finds loaded
    CornerUnit.from_settings()
    lfilter([1.0], [1.0, -0.5], [0.0, 1.0])


def _title(title: str) -> None:
    """The process title ``ps`` and ``/proc/<pid>/cmdline`` show (the command the node would have run)."""
    import setproctitle

    setproctitle.setproctitle(title)
    setproctitle.setthreadtitle("python")  # the command name (top, ps -o comm) an exec'd node has


def _child(req: dict[str, Any], log: int, server: int, fds: list[int]) -> NoReturn:
    """In the forked child: become the node process ``req`` names (``log``: its open log file), run its
    ``main()``, exit."""
    from regen_suspension.launcher import die_with_parent
    from regen_suspension.process import exit_process

    status = 1
    try:
        os.setsid()  # its own process group, as start_new_session gives an exec'd node
        die_with_parent(server)
        signal.set_wakeup_fd(-1)
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(log, 1)
        os.dup2(log, 2)
        for fd in {log, null, *fds} - {0, 1, 2}:
            os.close(fd)
        _title(str(req["title"]))
        module = str(req["module"])
        sys.argv = [module, *req["argv"]]
        status = int(importlib.import_module(module).main())
    except KeyboardInterrupt:  # as the interpreter ends on one: by the SIGINT itself
        traceback.print_exc()
        sys.stderr.flush()
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGINT)
    except SystemExit as exc:  # what the interpreter would make of it
        code = exc.code
        status = code if isinstance(code, int) else (0 if code is None else 1)
        if code is not None and not isinstance(code, int):
            print(code, file=sys.stderr)
    except BaseException:  # an uncaught error of the node: its traceback in its log, status 1
        traceback.print_exc()
        status = 1
    exit_process(status)


def _send(fd: int, msg: dict[str, Any]) -> None:
    data = (json.dumps(msg) + "\n").encode()
    while data:
        data = data[os.write(fd, data) :]


def main() -> int:
    """Preload, then serve fork requests until stdin closes and every child has ended."""
    t0 = time.perf_counter()
    _preload()
    out = sys.stdout.fileno()
    inp = sys.stdin.fileno()
    print(f"node fork server: imports and set-up done in {time.perf_counter() - t0:.2f} s", file=sys.stderr, flush=True)
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda signum, frame: None)  # wakes the select below
    sel = selectors.DefaultSelector()
    sel.register(inp, selectors.EVENT_READ)
    sel.register(wake_r, selectors.EVENT_READ)
    children: set[int] = set()
    pending = b""
    reading = True
    server = os.getpid()
    while reading or children:
        for key, _ in sel.select(1.0):
            if key.fd == wake_r:
                os.read(wake_r, 4096)
                continue
            chunk = os.read(inp, 65536)
            if not chunk:
                reading = False
                sel.unregister(inp)
                continue
            pending += chunk
            while b"\n" in pending:
                line, pending = pending.split(b"\n", 1)
                req = json.loads(line)
                try:  # opened here, so that it exists once the launcher hears of the child
                    log = os.open(req["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
                except OSError as exc:
                    _send(out, {"error": f"cannot open the log {req['log']}: {exc.strerror}"})
                    continue
                pid = os.fork()
                if pid == 0:
                    _child(req, log, server, [inp, out, wake_r, wake_w])
                os.close(log)
                children.add(pid)
                _send(out, {"started": pid})
        while children:
            try:
                pid, st = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                children.clear()
                break
            if pid == 0:
                break
            children.discard(pid)
            _send(out, {"exited": pid, "status": os.waitstatus_to_exitcode(st)})
    return 0


if __name__ == "__main__":
    from regen_suspension.process import exit_process

    exit_process(main())
