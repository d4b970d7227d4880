"""DDS isolation helpers."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from regen_suspension.ros_env import claim_domain_id, ros_child_env


def test_claims_are_exclusive_across_processes() -> None:
    # Other test runs on this machine may hold ids: work with whatever id we get.
    with claim_domain_id() as a:
        wanted = a.domain_id
        # Another process asking for the same id must get a different one.
        code = f"from regen_suspension.ros_env import claim_domain_id as c; print(c(preferred={wanted}).domain_id)"
        other = int(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
        assert other != wanted
        with claim_domain_id(preferred=wanted) as b:
            assert b.domain_id != wanted
    with claim_domain_id(preferred=wanted) as again:
        assert again.domain_id == wanted, "released ids can be claimed again"


def test_child_env_is_isolated() -> None:
    env = ros_child_env(12, base={"PATH": "/bin"})
    assert env["ROS_DOMAIN_ID"] == "12"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["PATH"] == "/bin"


def test_child_env_keeps_a_user_discovery_range() -> None:
    env = ros_child_env(12, base={"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    env = ros_child_env(12, base={"ROS_AUTOMATIC_DISCOVERY_RANGE": ""})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


def test_cli_participants_are_local_by_default() -> None:
    """The CLI sets LOCALHOST for its own participants unless the user chose a range."""
    code = (
        "import os; os.environ.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)\n"
        "from regen_suspension.cli import main\n"
        "try:\n    main(['--version'])\nexcept SystemExit:\n    pass\n"
        "print(os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE'))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "LOCALHOST"
    import os

    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    code2 = code.replace("os.environ.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)", "pass")
    out = subprocess.run([sys.executable, "-c", code2], capture_output=True, text=True, check=True, env=env).stdout
    assert out.strip().splitlines()[-1] == "SUBNET"


def test_children_get_local_discovery_and_die_with_a_sigkilled_parent(tmp_path: Path) -> None:
    """A launcher parent is SIGKILLed: its node processes (own sessions) are gone within seconds."""
    import os
    import signal
    import time

    parent_code = f"""
import os, sys, time
from pathlib import Path
from regen_suspension.launcher import VehicleProcesses
from regen_suspension.ros_env import ros_child_env
base = dict(os.environ); base.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
vp = VehicleProcesses(ros_child_env(None, base=base), Path({str(tmp_path)!r}))
child = "import os, time; open(os.environ['OUT'] + str(os.getpid()), 'w').write(os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '')); time.sleep(120)"
vp.env["OUT"] = {str(tmp_path / "env_")!r}
for i in range(3):
    vp.start(f"n{{i}}", [sys.executable, "-c", child])
print(" ".join(str(p.pid) for p in vp.procs), flush=True)
time.sleep(120)
"""
    parent = subprocess.Popen([sys.executable, "-c", parent_code], stdout=subprocess.PIPE, text=True)
    try:
        assert parent.stdout is not None
        pids = [int(x) for x in parent.stdout.readline().split()]
        assert len(pids) == 3
        deadline = time.monotonic() + 20
        while len(list(tmp_path.glob("env_*"))) < 3 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert {p.read_text() for p in tmp_path.glob("env_*")} == {"LOCALHOST"}
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        deadline = time.monotonic() + 5
        alive = pids
        while alive and time.monotonic() < deadline:
            alive = [p for p in pids if _alive(p)]
            time.sleep(0.05)
        assert not alive, f"orphans left: {alive}"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        for p in pids if "pids" in dir() else []:
            if _alive(p):
                os.kill(p, signal.SIGKILL)


def _alive(pid: int) -> bool:
    """True if ``pid`` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_a_node_stuck_past_sigint_and_sigterm_leaves_its_stacks_in_its_log(tmp_path: Path) -> None:
    """``VehicleProcesses.stop``: a node whose main thread never returns to the spin loop (here a sleep
    in a callback-like loop that only sets the stop flag) gets SIGUSR1 before SIGKILL, and
    ``init_ros``'s faulthandler writes where every thread was into the node's log."""
    from regen_suspension.launcher import VehicleProcesses
    from regen_suspension.ros_env import ros_child_env

    stuck = (
        "import time\n"
        "from regen_suspension.nodes._runtime import init_ros\n"
        "init_ros([])\n"
        "print('READY', flush=True)\n"
        "def stuck_in_a_callback():\n"
        "    while True:\n"
        "        time.sleep(0.05)\n"
        "stuck_in_a_callback()\n"
    )
    vp = VehicleProcesses(ros_child_env(None), tmp_path)
    p = vp.start("stuck", [sys.executable, "-c", stuck])
    log = tmp_path / "stuck.log"
    deadline = time.monotonic() + 60
    while b"READY" not in log.read_bytes() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert b"READY" in log.read_bytes(), log.read_text()
    assert vp.stop(sigint_s=0.5, sigterm_s=0.5) is False
    assert vp.killed == ["stuck"] and not p.alive()
    text = log.read_text()
    assert "Current thread" in text and "in stuck_in_a_callback" in text, text
