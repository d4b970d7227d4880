"""bag_logger: the recording passes are paced by the speed of the recorded /clock (BagLoggerNode.poll)."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest


def test_passes_follow_the_recorded_clock(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """At real time every fourth timer call runs a pass, at 5x and more every call, without /clock
    POLL_PERIOD_MAX_S apart; a slow moment halves the speed used at most."""
    import rclpy
    from rclpy.parameter import Parameter

    from regen_suspension.nodes import bag_logger as bl
    from regen_suspension.ros_env import claim_domain_id

    claim = claim_domain_id()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(claim.domain_id))  # no other developer's topics get recorded
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx)
    node = bl.BagLoggerNode(context=ctx, parameter_overrides=[Parameter("output", value=str(tmp_path / "bag"))])
    try:
        clock = {"wall_ns": 10**12, "sim_ns": 0}
        passes: list[int] = []
        monkeypatch.setattr(bl.time, "monotonic_ns", lambda: clock["wall_ns"])

        def drain() -> int:
            passes.append(clock["wall_ns"])
            if clock["sim_ns"]:
                node._recorded_ns = clock["sim_ns"]  # what the pass wrote of /clock
            return 1

        monkeypatch.setattr(node, "drain", drain)
        tick = round(bl.POLL_PERIOD_S * 1e9)

        def run(calls: int, rtf: float) -> list[int]:
            passes.clear()
            for _ in range(calls):
                clock["wall_ns"] += tick
                clock["sim_ns"] += round(tick * rtf)
                node.poll()
            return [b - a for a, b in itertools.pairwise(passes)]

        # no /clock recorded (a logger next to other publishers): the longest period
        assert set(run(40, 0.0)) == {round(bl.POLL_PERIOD_MAX_S * 1e9)}
        assert set(run(40, 1.0)[2:]) == {4 * tick}  # a pass covers PASS_SIM_S = 0.02 s sim
        assert set(run(40, 2.0)[2:]) == {2 * tick}
        assert set(run(40, 6.0)[2:]) == {tick}  # every timer call, as fast as before
        # a vehicle held for a moment: one slow pass halves the speed used, the next is 1-2 calls away
        stalled = run(3, 0.0)
        assert stalled and max(stalled) <= 2 * tick, stalled
        # stalled for long: the passes stay at most POLL_PERIOD_MAX_S apart, and follow it when it resumes
        assert max(run(40, 0.0)) <= round(bl.POLL_PERIOD_MAX_S * 1e9)
        assert set(run(40, 6.0)[2:]) == {tick}
    finally:
        monkeypatch.undo()
        node.finish()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        claim.release()
