"""The colcon route of a ROS user: the repository cloned into ``ws/src``, both packages built.

Runs exactly the command README.md gives (:data:`COLCON_BUILD`, from the workspace root) with
colcon from PyPI against the pip-installed ROS (AMENT_PREFIX_PATH=$VIRTUAL_ENV), then checks
that the console scripts land in ``lib/regen_suspension`` (where ``ros2 run`` looks), that the
package is in the ament index, that the workspace's interface package is the one imported, and
runs the installed ``corner_controller`` and ``regen-suspension up --duration 2``.

A plain ``colcon build`` finds only ``regen_suspension``: colcon stops descending at a
directory that is a package (the repository root), so the nested ``regen_suspension_msgs``
needs its own base path.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
VENV = Path(sys.prefix)
pytestmark = [pytest.mark.slow, pytest.mark.graph]
# README.md's command, run in the workspace root with the repository in src/<anything>
COLCON_BUILD = "colcon build --base-paths src src/*/regen_suspension_msgs"


def test_colcon_builds_both_packages(tmp_path: Path, ros_env: dict[str, str]) -> None:
    colcon = VENV / "bin" / "colcon"
    assert colcon.exists(), "colcon-common-extensions is in requirements/lock.txt"
    files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout
    ws = tmp_path / "ws"
    clone = ws / "src" / "regen_suspension"
    clone.mkdir(parents=True)
    readme = (REPO / "README.md").read_text()
    assert COLCON_BUILD in readme, "README.md gives the colcon command this test runs"
    with open(tmp_path / "src.tar", "wb") as tar:
        subprocess.run(["tar", "-cf", "-", *files.split()], cwd=REPO, check=True, stdout=tar)
    subprocess.run(["tar", "-xf", str(tmp_path / "src.tar"), "-C", str(clone)], check=True)
    # the test session's own DDS domain; the workspace, not the repository, on the Python path
    env = {k: v for k, v in ros_env.items() if not k.startswith("COLCON") and k != "PYTHONPATH"}
    env.update(
        VIRTUAL_ENV=str(VENV),
        PATH=f"{VENV / 'bin'}{os.pathsep}{env.get('PATH', '')}",
        AMENT_PREFIX_PATH=str(VENV),
        CMAKE_PREFIX_PATH=str(VENV),
    )
    plain = subprocess.run([str(colcon), "list", "-n"], cwd=ws, env=env, capture_output=True, text=True, timeout=120)
    assert plain.stdout.split() == ["regen_suspension"], plain.stdout  # why the README gives base paths
    r = subprocess.run(
        ["bash", "-c", f"{COLCON_BUILD} --event-handlers console_cohesion-"],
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
    # The corner's compiled kernel: a fresh install compiles it on its first start (~40 s of CPU, the
    # same compile tools/setup.sh does for the repository). The test seeds the install with the
    # repository's cache instead: same source bytes and mtime (tar and setuptools keep them), so numba
    # takes it as fresh, and the check after the run (the index untouched) shows it was used.
    installed_plant = next(install.glob("regen_suspension/lib/python3*/site-packages/regen_suspension/plant"))
    seeded = _seed_kernel_cache(REPO / "regen_suspension" / "plant", installed_plant)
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

    # the installed nodes run: a corner controller (SIGINT once it has logged its start-up line, at
    # most 20 s), and the whole vehicle for 2 s
    log = tmp_path / "corner.log"
    run = (
        f"source {install}/setup.bash && export AMENT_PREFIX_PATH=$AMENT_PREFIX_PATH:{VENV} && "
        f"{{ {scripts}/corner_controller --ros-args -r __ns:=/fl > {log} 2>&1 & pid=$!; "
        f"for i in $(seq 200); do grep -q 'corner fl: prototype' {log} && break; sleep 0.1; done; "
        "kill -INT $pid; wait $pid; true; } && "
        f"{scripts}/regen-suspension up --duration 2 --quiet --json {tmp_path / 'up.json'}"
    )
    r = subprocess.run(["bash", "-c", run], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    assert "corner fl: prototype" in log.read_text()  # the controller's start-up line
    summary = json.loads((tmp_path / "up.json").read_text())
    assert summary["extra"]["complete"] and summary["steps"] == 1000
    # the installed corners loaded the seeded kernel (a stale cache would have been compiled and rewritten)
    assert seeded and all(p.stat().st_mtime_ns == t for p, t in seeded.items()), "the seeded kernel was recompiled"


def _seed_kernel_cache(src: Path, dst: Path) -> dict[Path, int]:
    """Copy the kernel module's numba cache (``__pycache__/_batch_kernels.*.nbi|nbc``) from ``src`` to
    ``dst``; returns the copied index files with their mtimes (ns)."""
    import shutil

    # make sure the repository's own cache is current (a no-op when it is: tools/setup.sh compiled it)
    warm = (
        "from regen_suspension.plant.batch_run import run_batched\nfrom regen_suspension.plant.run import RunConfig\n"
    )
    subprocess.run([sys.executable, "-c", warm + "run_batched([RunConfig(duration_s=0.01)])"], cwd=REPO, check=True)
    assert (src / "_batch_kernels.py").read_bytes() == (dst / "_batch_kernels.py").read_bytes()
    assert int((src / "_batch_kernels.py").stat().st_mtime) == int((dst / "_batch_kernels.py").stat().st_mtime)
    (dst / "__pycache__").mkdir(exist_ok=True)
    out: dict[Path, int] = {}
    for f in (src / "__pycache__").glob("_batch_kernels.*.nb[ic]"):
        shutil.copy2(f, dst / "__pycache__" / f.name)
        if f.suffix == ".nbi":
            out[dst / "__pycache__" / f.name] = (dst / "__pycache__" / f.name).stat().st_mtime_ns
    return out
