"""``regen-suspension doctor``: check that the ROS 2 environment works here."""

from __future__ import annotations

import argparse
import importlib
import os
import platform
import sys

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "doctor",
        help="check the installation: Python, rclpy, RMW, interfaces, DDS settings",
        description="Check that rclpy, the Fast DDS RMW and regen_suspension_msgs import, show where the "
        "installed config lives ('regen-suspension config path') and the DDS settings in force. "
        "Exit status 1 if a check fails.",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    ok = True

    def line(name: str, good: bool, detail: str) -> None:
        nonlocal ok
        ok &= good
        print(f"  [{'ok' if good else 'FAIL'}] {name:<28} {detail}")

    print(f"regen-suspension doctor ({platform.platform()}, Python {platform.python_version()})")
    line("python 3.11", sys.version_info[:2] == (3, 11), sys.executable)
    for mod in ("numpy", "scipy", "yaml", "mcap", "mcap_ros2", "rosbags"):
        try:
            m = importlib.import_module(mod)
            line(mod, True, str(getattr(m, "__version__", "")))
        except Exception as exc:
            line(mod, False, f"{type(exc).__name__}: {exc}")
    try:
        import rclpy

        rclpy.init(args=[])
        try:
            from rclpy.utilities import get_rmw_implementation_identifier

            line("rclpy + RMW", True, get_rmw_implementation_identifier())
        finally:
            rclpy.shutdown()
    except Exception as exc:
        line("rclpy + RMW", False, f"{type(exc).__name__}: {exc}")
    try:
        from regen_suspension_msgs import msg, srv

        names = sorted(n for n in dir(msg) if n[0].isupper()) + sorted(
            n for n in dir(srv) if n[0].isupper() and "_" not in n
        )
        line("regen_suspension_msgs", True, ", ".join(names))
    except Exception as exc:
        line("regen_suspension_msgs", False, f"{type(exc).__name__}: {exc} (run tools/setup.sh)")
    try:
        from regen_suspension.config import config_dir

        line("config directory", (config_dir() / "nodes.yaml").is_file(), str(config_dir().resolve()))
    except Exception as exc:
        line("config directory", False, f"{type(exc).__name__}: {exc}")
    for var in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION"):
        print(f"  [info] {var:<28} {os.environ.get(var, '(unset)')}")
    return 0 if ok else 1
