"""A road_vehicle whose corners never come up (or are all lost) still runs to its end on fail-safe damping.

With no corner online the lockstep has no reply to wait for: the step is complete as it opens, and
before this test nothing closed it (``up`` hung, the bag logger never saw a ``/clock``). Real rclpy
node in this test's DDS domain, no corner processes.
"""

from __future__ import annotations

import json
import time
from pathlib import Path


def test_no_corner_online_runs_to_the_end_on_failsafe(ros_domain: int, tmp_path: Path) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from regen_suspension.nodes.road_vehicle import RoadVehicleNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    summary = tmp_path / "summary.json"
    over = [
        Parameter("duration", value=0.2),
        Parameter("startup_timeout", value=0.3),
        Parameter("startup_battery_subscribers", value=0),
        Parameter("exit_on_complete", value=False),
        Parameter("summary_path", value=str(summary)),
    ]
    node = RoadVehicleNode(context=ctx, parameter_overrides=over)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        end = time.monotonic() + 30.0
        while not node.finished and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        assert node.finished, f"stuck at step {node.plant.k}"
        assert node.plant.k == 100 and node.deadline_misses == 0
    finally:
        ex.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    s = json.loads(summary.read_text())
    assert s["failsafe_steps"] == [100, 100, 100, 100], s["failsafe_steps"]
    assert s["steps"] == 100
