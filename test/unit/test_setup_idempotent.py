"""A second run of tools/setup.sh with nothing changed is a no-op and fast (< 15 s)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.skipif(Path(sys.prefix).resolve() != (ROOT / ".venv").resolve(), reason="needs the project .venv")
def test_second_setup_run_is_up_to_date_and_fast() -> None:
    env = {k: v for k, v in os.environ.items() if k != "VIRTUAL_ENV"}
    t0 = time.monotonic()
    r = subprocess.run(["bash", str(ROOT / "tools/setup.sh")], capture_output=True, text=True, env=env, timeout=120)
    dt = time.monotonic() - t0
    assert r.returncode == 0, r.stdout + r.stderr
    for step in ("deps", "cmake-fix", "msgs", "package"):
        assert f"{step}: up to date" in r.stdout, r.stdout
    assert dt < 15.0
