"""Helpers of the ``param`` and ``command`` CLI commands: a short-lived node and name resolution."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from regen_suspension.errors import UserError

__all__ = ["resolve_node", "temporary_node", "wait_future", "wait_ready"]


def resolve_node(name: str) -> str:
    """Fully qualified node name from ``/fl/corner_controller``, ``fl``, ``front`` or ``road_vehicle``."""
    from regen_suspension.bringup import NODE_TABLE

    if name.startswith("/"):
        return name.rstrip("/")
    for n in NODE_TABLE:
        if name in (n.label, n.fqn.lstrip("/"), n.name if not n.namespace else ""):
            return n.fqn
    known = ", ".join(n.label for n in NODE_TABLE)
    raise UserError(f"unknown node {name!r}: give a fully qualified name (/fl/corner_controller) or one of {known}")


@contextmanager
def temporary_node(prefix: str) -> Iterator[Any]:
    """An rclpy node in its own context (ROS_DOMAIN_ID from the environment)."""
    import os

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"{prefix}_{os.getpid()}", context=ctx, start_parameter_services=False)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def wait_future(node: Any, future: Any, timeout_s: float, what: str) -> Any:
    """Spin ``node`` until ``future`` is done; UserError after ``timeout_s``."""
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=node.context)
    ex.add_node(node)
    end = time.monotonic() + timeout_s
    try:
        while not future.done():
            if time.monotonic() > end:
                raise UserError(f"{what}: no answer within {timeout_s:g} s")
            ex.spin_once(timeout_sec=0.05)
    finally:
        ex.remove_node(node)
        ex.shutdown()
    return future.result()


def wait_ready(node: Any, ready: Any, timeout_s: float, what: str) -> None:
    """Spin until ``ready()`` is true (service discovery); UserError naming ROS_DOMAIN_ID otherwise."""
    import os

    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=node.context)
    ex.add_node(node)
    end = time.monotonic() + timeout_s
    try:
        while not ready():
            if time.monotonic() > end:
                dom = os.environ.get("ROS_DOMAIN_ID", "0 (unset)")
                raise UserError(
                    f"{what} not found within {timeout_s:g} s on ROS_DOMAIN_ID={dom} "
                    "(is the vehicle up? 'regen-suspension up' prints its domain id; export ROS_DOMAIN_ID=...)"
                )
            ex.spin_once(timeout_sec=0.05)
    finally:
        ex.remove_node(node)
        ex.shutdown()
