"""The colcon route of a ROS user: build both packages in a scratch workspace.

Uses colcon from PyPI against the pip-installed ROS (AMENT_PREFIX_PATH=$VIRTUAL_ENV)
as README.md describes, then checks that the console scripts land in
``lib/regen_suspension`` (where ``ros2 run`` looks), that the package is in the
ament index and that the workspace's interface package is the one imported.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
VENV = Path(sys.prefix)
pytestmark = [pytest.mark.slow, pytest.mark.graph]


def test_colcon_builds_both_packages(tmp_path: Path) -> None:
    colcon = VENV / "bin" / "colcon"
    assert colcon.exists(), "colcon-common-extensions is in requirements/lock.txt"
    files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout
    ws = tmp_path / "ws"
    ws.mkdir()
    subprocess.run(["tar", "-cf", "-", *files.split()], cwd=REPO, check=True, stdout=open(tmp_path / "src.tar", "wb"))
    subprocess.run(["tar", "-xf", str(tmp_path / "src.tar"), "-C", str(ws)], check=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith("COLCON")}
    env.update(
        VIRTUAL_ENV=str(VENV),
        PATH=f"{VENV / 'bin'}{os.pathsep}{env.get('PATH', '')}",
        AMENT_PREFIX_PATH=str(VENV),
        CMAKE_PREFIX_PATH=str(VENV),
    )
    r = subprocess.run(
        [str(colcon), "build", "--base-paths", ".", "regen_suspension_msgs", "--event-handlers", "console_cohesion-"],
        cwd=ws,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "2 packages finished" in r.stdout

    install = ws / "install"
    scripts = install / "regen_suspension" / "lib" / "regen_suspension"
    assert (scripts / "regen-suspension").exists(), f"console scripts not in {scripts}"
    index = install / "regen_suspension" / "share" / "ament_index" / "resource_index" / "packages"
    assert (index / "regen_suspension").exists()
    assert (install / "regen_suspension" / "share" / "regen_suspension" / "package.xml").exists()

    check = (
        f"source {install}/setup.bash && export AMENT_PREFIX_PATH=$AMENT_PREFIX_PATH:{VENV} && "
        "python -c 'import regen_suspension_msgs.msg as m, regen_suspension as r; "
        "print(m.__file__); print(r.__file__); print(m.CornerState().dc_bus_voltage)' && "
        f"{scripts}/regen-suspension --version"
    )
    r = subprocess.run(["bash", "-c", check], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    msgs_file, pkg_file, value, version = r.stdout.strip().splitlines()
    assert msgs_file.startswith(str(install)), "the workspace's regen_suspension_msgs must shadow the venv's"
    assert pkg_file.startswith(str(install))
    assert value == "0.0"
    assert version.startswith("regen-suspension ")
