"""``commands._graph.ask``: a read-only query without an answer is sent again; one line after the timeout."""

from __future__ import annotations

import time
from typing import Any

import pytest


def test_ask_sends_again_and_gives_up_with_one_line(ros_domain: int) -> None:
    from rclpy.task import Future

    from regen_suspension.commands._graph import ask, temporary_node
    from regen_suspension.errors import UserError

    sent: list[Future] = []

    def lost_then_answered() -> Any:  # the first reply is lost, the second request is answered
        f = Future()
        if sent:
            f.set_result("answer")
        sent.append(f)
        return f

    with temporary_node("test_ask") as node:
        t0 = time.monotonic()
        assert ask(node, lost_then_answered, 5.0, "list_parameters", resend_s=0.3) == "answer"
        assert len(sent) == 2 and 0.25 < time.monotonic() - t0 < 2.0
        sent.clear()
        never = [0]

        def never_answered() -> Any:
            never[0] += 1
            return Future()

        with pytest.raises(UserError, match=r"^list_parameters: no answer within 1 s$"):
            ask(node, never_answered, 1.0, "list_parameters", resend_s=0.3)
        assert 3 <= never[0] <= 5  # sent every 0.3 s for 1 s
