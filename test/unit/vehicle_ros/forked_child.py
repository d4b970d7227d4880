"""A stand-in node module for the fork server's tests (test_forkserver.py): ``main()`` does what
``sys.argv[1]`` says."""

from __future__ import annotations

import os
import sys
import time


def main() -> int:
    what = sys.argv[1]
    if what.startswith("exit:"):
        return int(what.split(":")[1])
    if what == "talk":
        print("to stdout", flush=True)
        print("to stderr", file=sys.stderr, flush=True)
        os.write(2, b"from C level\n")
        time.sleep(60)
        return 0
    if what == "sleep":
        print("ready", flush=True)
        time.sleep(60)
        return 0
    if what == "raise":
        raise RuntimeError("a node that fails")
    if what == "exit-message":
        sys.exit("a message instead of a status")
    raise AssertionError(what)
