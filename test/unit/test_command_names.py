"""``regen-suspension command``: which names reach a corner (namespaced cars included), one-line errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

CLI = str(Path(sys.executable).parent / "regen-suspension")


@pytest.mark.parametrize(
    ("node", "needle"),
    [
        ("/car1/xx", "/car1/xx is not a corner_controller"),
        ("/car1/front/axle_ecu", "is not a corner_controller"),
        # a namespaced corner, by its namespace or its node name: the service under the car's prefix is looked up
        ("/car1/fl", "service /car1/fl/command not found"),
        ("/car1/rr/corner_controller", "service /car1/rr/command not found"),
        ("fr", "service /fr/command not found"),
    ],
)
def test_corner_names(node: str, needle: str, tmp_path: Path) -> None:
    # an empty, isolated domain: nothing answers, so the error names the service that was looked for
    env = {"PATH": str(Path(sys.executable).parent), "HOME": str(tmp_path), "ROS_DOMAIN_ID": "231"}
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    r = subprocess.run([CLI, "command", node, "idle", "--timeout", "0.3"], env=env, capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
