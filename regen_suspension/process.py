"""How the project's processes end: :func:`exit_process` after their ``main()``, and the signal of a
node's shutdown watchdog (:data:`SHUTDOWN_WATCHDOG_SIGNAL`).

A leaf utility (no rclpy): the CLI (``regen-suspension``, ``python -m regen_suspension.cli``) and
the node processes ``up`` starts (``python -m regen_suspension.nodes.<node>``) end through it.
"""

from __future__ import annotations

import atexit
import os
import signal
import sys
from typing import NoReturn

__all__ = ["SHUTDOWN_WATCHDOG_SIGNAL", "exit_process"]

#: the signal a node process's shutdown watchdog ends it with (``nodes._runtime.shutdown_watchdog``),
#: at its default action: a status that nothing else in the project gives, so that ``up`` (the launcher)
#: tells a teardown that hung after the work from a node that failed
SHUTDOWN_WATCHDOG_SIGNAL = signal.SIGALRM


def exit_process(status: int) -> NoReturn:
    """End this process with ``status`` once its ``main()`` has returned (its work done and shut down
    in order: outputs closed and renamed, the bag closed, rclpy shut down).

    The ``atexit`` handlers run and stdout/stderr are flushed as at a normal exit; the interpreter's
    own finalisation, which tears down every module (numba's LLVM among them), is skipped
    (``os._exit``): it cost a corner process ≈ 0.55 s of wall time and ≈ 0.8 s of CPU after its last
    line of work, ``up --batch`` ≈ 0.5 s and ``up`` ≈ 0.25 s (docs/performance.md, change 21).
    """
    run_exit_functions = getattr(atexit, "_run_exitfuncs", None)  # what a normal exit runs first
    if run_exit_functions is not None:
        run_exit_functions()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed or broken pipe: nothing more to say
            pass
    os._exit(status)
