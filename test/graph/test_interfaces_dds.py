"""Foundation graph tier: every custom message and both services over real DDS.

Two separate processes (echo peer and client) talk over Fast DDS in a domain of
this test session's own. Checks exact round trips of fully populated messages,
service calls, a late (transient-local) subscriber and a clean SIGINT exit.
"""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest

from test.conftest import Processes

PEERS = Path(__file__).parent / "peers"
pytestmark = pytest.mark.graph


def test_every_message_and_service_round_trips(procs: Processes) -> None:
    peer = procs.python(PEERS / "echo_peer.py")
    procs.wait_line(peer, "READY")
    client = procs.python(PEERS / "roundtrip_client.py")
    stdout, stderr = client.communicate(timeout=60)
    assert client.returncode == 0, stderr
    result = json.loads(stdout.strip().splitlines()[-1])
    assert result["matched"], "publishers and subscriptions never matched"
    assert len(result["messages"]) == 8
    for name, r in result["messages"].items():
        assert r["received"], f"{name} not echoed"
        assert r["equal"], f"{name} changed in the round trip"
    cmd = result["services"]["/test/command"]
    assert cmd["ready"] and cmd["response"]["accepted"] is True
    assert cmd["response"]["state"] == 2 and cmd["response"]["message"] == "command 1"
    inj = result["services"]["/test/inject_fault"]
    assert inj["ready"] and inj["response"]["accepted"] is True
    assert inj["response"]["message"] == "code=0 duration=0.5 value=55.5"
    assert result["late_subscriber"] == {"received": True, "equal": True}


def test_sigint_shuts_down_cleanly(procs: Processes) -> None:
    peer = procs.python(PEERS / "echo_peer.py")
    procs.wait_line(peer, "READY")
    peer.send_signal(signal.SIGINT)
    stdout, stderr = peer.communicate(timeout=15)
    assert peer.returncode == 0, stderr
    assert "CLEAN EXIT" in stdout
    assert "Traceback" not in stderr


def test_leak_check_catches_a_killed_participant(procs: Processes) -> None:
    """The /dev/shm check can fail: SIGKILL leaves segments, `fastdds shm clean` removes them."""
    import subprocess
    import sys
    import time

    from regen_suspension.ros_env import leaked_shm_segments, shm_segments_of_process_groups

    peer = procs.python(PEERS / "echo_peer.py")
    procs.wait_line(peer, "READY")
    used = shm_segments_of_process_groups({peer.pid})
    assert used, "a Fast DDS participant maps shared-memory segments"
    peer.kill()
    peer.wait()
    time.sleep(0.2)
    assert leaked_shm_segments(used), "segments of a SIGKILLed participant must be reported"
    fastdds = Path(sys.executable).parent / "fastdds"
    subprocess.run([str(fastdds), "shm", "clean"], capture_output=True, timeout=60, check=True)
    assert not leaked_shm_segments(used)
