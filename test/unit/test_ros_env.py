"""DDS isolation helpers."""

from __future__ import annotations

import subprocess
import sys

from regen_suspension.ros_env import claim_domain_id, ros_child_env


def test_claims_are_exclusive_across_processes() -> None:
    with claim_domain_id(preferred=57) as a:
        # Another process asking for the same id must get a different one.
        code = "from regen_suspension.ros_env import claim_domain_id as c; print(c(preferred=57).domain_id)"
        other = int(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
        assert a.domain_id == 57
        assert other != 57
        with claim_domain_id(preferred=57) as b:
            assert b.domain_id != a.domain_id
    with claim_domain_id(preferred=57) as again:
        assert again.domain_id == 57, "released ids can be claimed again"


def test_child_env_is_isolated() -> None:
    env = ros_child_env(12, base={"PATH": "/bin"})
    assert env["ROS_DOMAIN_ID"] == "12"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["PATH"] == "/bin"
