"""Helpers of the robustness suite: run the CLI in-process or as a subprocess and check the error contract."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

VENV_BIN = Path(sys.executable).parent
CLI = str(VENV_BIN / "regen-suspension")


def assert_user_error(code: int, err: str, *names: str) -> None:
    """Exit 2, exactly one line naming every one of ``names``; never an internal error or a traceback."""
    assert code == 2, f"exit {code}: {err}"
    assert err.count("\n") == 1, err
    assert "internal error" not in err and "Traceback" not in err, err
    for n in names:
        assert n in err, f"{n!r} not named in: {err}"


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str]):  # type: ignore[no-untyped-def]
    """``cli(*argv) -> (code, stdout, stderr)`` through ``regen_suspension.cli.main`` in this process."""
    from regen_suspension.cli import main

    def run(*argv: str) -> tuple[int, str, str]:
        try:
            code = main(list(argv))
        except SystemExit as exc:  # argparse errors
            code = int(exc.code or 0)
        out, err = capsys.readouterr()
        return code, out, err

    return run


def isolated_env(tmp_path: Path) -> dict[str, str]:
    """An environment for CLI subprocesses with a private DDS domain."""
    from regen_suspension.ros_env import ros_child_env

    env = ros_child_env(None)
    env["ROS_DOMAIN_ID"] = str(150 + os.getpid() % 60)  # outside the claimed 1..101 range
    env["HOME"] = str(tmp_path)
    return env


def start_cli(args: list[str], tmp_path: Path, **kw: object) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [CLI, *args],
        env=isolated_env(tmp_path),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        **kw,  # type: ignore[call-overload]
    )


@pytest.fixture(scope="module")
def ros() -> Iterator[None]:
    """rclpy initialised in this process for the module (node-level tests), localhost discovery."""
    import os

    import rclpy

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init(args=[])
    yield
    rclpy.try_shutdown()
