"""LockstepCoordinator: collection of replies, deadlines, fail-safe substitution, rejoin, determinism."""

from __future__ import annotations

import random

import numpy as np
import pytest

from regen_suspension.plant.lockstep import (
    STARTUP_DEADLINE_S,
    STARTUP_STEPS,
    CornerReply,
    LockstepCoordinator,
    ScalarDamper,
)


class Linear:
    def __init__(self, c: float) -> None:
        self.c = c
        self.calls = 0

    def step(self, stroke_m: float, stroke_velocity_mps: float, dt_s: float) -> tuple[float, float]:
        self.calls += 1
        return self.c * stroke_velocity_mps, self.c


X = [0.0, 0.01, -0.01, 0.02]
V = [0.1, -0.2, 0.3, -0.4]


def reply(step: int, i: int) -> CornerReply:
    return CornerReply(step=step, force=100.0 * (i + 1), slope=1000.0 + i, power_damper=10.0 * i, power_dc=i)


def test_complete_only_when_all_online_corners_replied() -> None:
    c = LockstepCoordinator(4, deadline_s=0.5)
    c.begin(0, now_s=0.0)
    for i in (3, 1, 0):
        assert c.offer(i, reply(0, i)) == "accepted"
        assert not c.complete()
    assert c.offer(2, reply(0, 2)) == "accepted"
    assert c.complete()
    out = c.finish(X, V, 0.002, [Linear(1.0)] * 4, now_s=0.01)
    np.testing.assert_array_equal(out.force, [100.0, 200.0, 300.0, 400.0])
    np.testing.assert_array_equal(out.slope, [1000.0, 1001.0, 1002.0, 1003.0])
    assert not out.substituted.any() and out.events == []


def test_arrival_order_never_changes_the_outcome() -> None:
    results = []
    for seed in range(5):
        order = list(range(4))
        random.Random(seed).shuffle(order)
        c = LockstepCoordinator(4)
        c.begin(7, 0.0)
        for i in order:
            c.offer(i, reply(7, i))
        out = c.finish(X, V, 0.002, [Linear(1.0)] * 4)
        results.append(np.concatenate([out.force, out.slope, out.power_dc]))
    for r in results[1:]:
        np.testing.assert_array_equal(r, results[0])


def test_stale_and_duplicate_replies_do_not_count() -> None:
    c = LockstepCoordinator(4)
    c.begin(5, 0.0)
    assert c.offer(0, reply(4, 0)) == "stale"
    assert c.offer(0, reply(6, 0)) == "stale"
    assert c.offer(0, reply(5, 0)) == "accepted"
    assert c.offer(0, reply(5, 0)) == "duplicate"
    assert c.missing() == [1, 2, 3] and not c.complete()  # a duplicate is not a second corner's answer
    assert c.offer(9, reply(5, 0)) == "ignored"
    for i in (1, 2):
        assert c.offer(i, reply(5, i)) == "accepted"
        assert not c.complete()
    assert c.offer(3, reply(5, 3)) == "accepted" and c.complete()


def test_deadline_substitutes_failsafe_and_raises_node_lost_then_rejoins() -> None:
    fs = [Linear(500.0) for _ in range(4)]
    k0 = STARTUP_STEPS  # past the start-up steps (their deadline is at least STARTUP_DEADLINE_S)
    c = LockstepCoordinator(4, deadline_s=0.5)
    c.begin(k0 + 0, 0.0)
    for i in (0, 1, 3):
        c.offer(i, reply(k0 + 0, i))
    assert not c.complete()
    assert not c.expired(0.49)
    assert c.expired(0.5)
    out = c.finish(X, V, 0.002, fs, now_s=0.5)
    assert out.substituted.tolist() == [False, False, True, False]
    assert out.force[2] == pytest.approx(500.0 * V[2]) and out.slope[2] == 500.0
    assert out.power_dc[2] == 0.0 and out.power_damper[2] == pytest.approx(500.0 * V[2] ** 2)
    assert [(e.corner, e.lost) for e in out.events] == [(2, True)]
    assert out.events[0].waited_s == pytest.approx(0.5)
    # lost: no longer waited for
    c.begin(k0 + 1, 1.0)
    for i in (0, 1, 3):
        c.offer(i, reply(k0 + 1, i))
    assert c.complete()
    out = c.finish(X, V, 0.002, fs)
    assert out.substituted[2] and out.events == []
    # a late reply for an old step shows it is alive: waited for again from the next step
    c.begin(k0 + 2, 2.0)
    assert c.offer(2, reply(k0 + 1, 2)) == "stale"
    for i in (0, 1, 3):
        c.offer(i, reply(k0 + 2, i))
    out = c.finish(X, V, 0.002, fs)
    assert out.substituted[2]
    c.begin(k0 + 3, 3.0)
    assert c.online(2)
    for i in (0, 1, 3):
        c.offer(i, reply(k0 + 3, i))
    assert not c.complete(), "a rejoined corner is waited for again"
    c.offer(2, reply(k0 + 3, 2))
    out = c.finish(X, V, 0.002, fs)
    assert not out.substituted.any()
    assert [(e.corner, e.lost) for e in out.events] == [(2, False)]


def test_lost_corner_answering_the_open_step_rejoins_at_once() -> None:
    c = LockstepCoordinator(4, initially_online=[True, True, False, True])
    c.begin(0, 0.0)
    assert c.missing() == [0, 1, 3]
    for i in range(4):
        c.offer(i, reply(0, i))
    out = c.finish(X, V, 0.002, [Linear(1.0)] * 4)
    assert not out.substituted.any()
    assert [(e.corner, e.lost) for e in out.events] == [(2, False)]


def test_the_start_up_steps_wait_longer() -> None:
    """Steps 0 .. STARTUP_STEPS - 1 wait at least STARTUP_DEADLINE_S (a fresh graph's first round
    trips), the steps after them the configured deadline; a longer configured deadline stays."""
    fs = [Linear(1.0)] * 4
    c = LockstepCoordinator(4, deadline_s=0.5)
    for k in range(STARTUP_STEPS + 2):
        c.begin(k, 100.0 * k)
        want = STARTUP_DEADLINE_S if k < STARTUP_STEPS else 0.5
        assert c.step_deadline_s == want, k
        assert not c.expired(100.0 * k + want - 1e-6) and c.expired(100.0 * k + want), k
        out = c.finish(X, V, 0.002, fs, now_s=100.0 * k + want)
        assert [e.corner for e in out.events if e.lost] == [0, 1, 2, 3], k  # nobody answered
        for i in range(4):  # late answers: waited for again from the next step
            c.offer(i, reply(k, i))
    long = LockstepCoordinator(4, deadline_s=20.0)
    long.begin(STARTUP_STEPS - 1, 0.0)
    assert long.step_deadline_s == 20.0


def test_first_step_deadline_override_and_protocol_errors() -> None:
    c = LockstepCoordinator(4, deadline_s=0.1)
    c.begin(0, 0.0, deadline_s=5.0)
    assert not c.expired(1.0)
    with pytest.raises(RuntimeError):
        c.begin(1, 0.0)
    c.finish(X, V, 0.002, [Linear(1.0)] * 4)
    with pytest.raises(ValueError, match="step"):
        c.begin(0, 0.0)
    with pytest.raises(RuntimeError):
        c.finish(X, V, 0.002, [Linear(1.0)] * 4)
    with pytest.raises(ValueError, match="deadline_s"):
        LockstepCoordinator(4, deadline_s=0.0)


def test_scalar_damper_adapts_array_dampers_and_corners() -> None:
    from regen_suspension.physics.vehicle import LinearDamper

    f, s = ScalarDamper(LinearDamper(1500.0)).step(0.0, 0.2, 0.002)
    assert f == pytest.approx(300.0) and s == pytest.approx(1500.0)

    class Out:
        force = 12.0
        force_slope = 3.0

    class FakeCorner:
        def step(self, x: float, v: float, dt: float) -> Out:
            return Out()

    assert ScalarDamper(FakeCorner()).step(0.0, 0.1, 0.002) == (12.0, 3.0)
