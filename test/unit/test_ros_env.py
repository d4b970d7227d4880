"""DDS isolation helpers."""

from __future__ import annotations

import subprocess
import sys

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
