"""Lockstep orchestration of the distributed vehicle (pure: no rclpy, no clocks of its own).

The ``road_vehicle`` node is the time master (ARCHITECTURE.md, "Time and
coupling"). Each step k it sends one excitation per corner and collects the
``damper_force`` replies for step k with :class:`LockstepCoordinator`:

* :meth:`~LockstepCoordinator.begin` opens step k at wall time ``now_s``;
* :meth:`~LockstepCoordinator.offer` hands in a reply (any corner, any step, in
  any order); replies for other steps never count for step k;
* :meth:`~LockstepCoordinator.complete` is true when every *online* corner has
  answered step k; :meth:`~LockstepCoordinator.expired` when the wall-clock
  deadline has passed with online corners still missing;
* :meth:`~LockstepCoordinator.finish` closes the step: missing corners get the
  fail-safe (passive loss) damping from a damper following the vehicle's Damper
  protocol, a corner that missed its deadline goes *lost* (a ``NODE_LOST`` event)
  and is no longer waited for; a lost corner that answers again (any step)
  *rejoins* — immediately if its reply is for the open step, else from the next
  step (a ``REJOINED`` event).

Determinism: the arrays handed to the vehicle are indexed by corner, never by
arrival order, and a step is only closed early when every online corner has
answered. Wall-clock time enters only through the deadline, i.e. only when a
corner really is late; without that, the physics outputs are identical whatever
the process scheduling.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "STARTUP_DEADLINE_S",
    "STARTUP_STEPS",
    "CornerReply",
    "FailsafeDamper",
    "LinkEvent",
    "LinkState",
    "LockstepCoordinator",
    "ScalarDamper",
    "StepOutcome",
]

# The first steps of a run wait for max(deadline, STARTUP_DEADLINE_S): DDS matches each direction,
# and each message type is written and read, for the first time (a loaded machine took 0.3-0.8 s
# at step 1; a fail-safe substitution there changed the run's physics).
STARTUP_STEPS = 10
STARTUP_DEADLINE_S = 5.0

FloatArray = NDArray[np.float64]


class FailsafeDamper(Protocol):
    """Fail-safe stand-in for one corner: the vehicle's Damper protocol on scalars."""

    def step(self, stroke_m: float, stroke_velocity_mps: float, dt_s: float) -> tuple[float, float]: ...


class LinkState(Enum):
    """Whether the coordinator waits for a corner."""

    ONLINE = "online"
    LOST = "lost"


class CornerReply(NamedTuple):
    """One corner's answer for step ``step`` (a NamedTuple: built once per corner and step).

    Attributes
    ----------
    force
        Damper force [N], + resists extension.
    slope
        dF/dv [N·s/m].
    power_damper, power_dc
        Mechanical power absorbed and electrical power to the bus [W].
    control_state
        ControlState value the step was computed in.
    failsafe
        The corner itself ran on passive loss damping (bridge off).
    """

    step: int
    force: float
    slope: float
    power_damper: float = 0.0
    power_dc: float = 0.0
    control_state: int = 1
    failsafe: bool = False


@dataclass(frozen=True)
class LinkEvent:
    """A corner went lost (``lost=True``) or rejoined (``lost=False``) at ``step``."""

    corner: int
    step: int
    lost: bool
    waited_s: float = 0.0


@dataclass
class StepOutcome:
    """What the vehicle integrates for step k (arrays indexed by corner)."""

    step: int
    force: FloatArray
    slope: FloatArray
    power_damper: FloatArray
    power_dc: FloatArray
    substituted: NDArray[np.bool_]  # replaced by the fail-safe damping this step
    failsafe: NDArray[np.bool_]  # substituted, or the corner itself reported bridge off
    control_state: NDArray[np.int64]
    events: list[LinkEvent] = field(default_factory=list)


class LockstepCoordinator:
    """Collects the replies of one lockstep step and handles deadlines and rejoins.

    Parameters
    ----------
    n_corners
        Number of corners (4, order FL, FR, RL, RR).
    deadline_s
        Wall-clock time an online corner may take to answer a step [s].
    initially_online
        Corners waited for from the first step (default all).
    """

    def __init__(self, n_corners: int = 4, deadline_s: float = 0.5, initially_online: Sequence[bool] | None = None):
        if not (deadline_s > 0 and math.isfinite(deadline_s)):
            raise ValueError(f"deadline_s: must be finite and > 0, got {deadline_s!r}")
        self.n = int(n_corners)
        self.deadline_s = float(deadline_s)
        online = [True] * self.n if initially_online is None else list(initially_online)
        if len(online) != self.n:
            raise ValueError(f"initially_online: expected {self.n} values, got {len(online)}")
        self.links = [LinkState.ONLINE if o else LinkState.LOST for o in online]
        self._rejoin_next = [False] * self.n
        self.step = -1
        self.started_s = 0.0
        self._replies: list[CornerReply | None] = [None] * self.n
        self._events: list[LinkEvent] = []
        self._is_open = False
        self._waiting = 0  # online corners that have not answered the open step
        self._step_deadline_s = self.deadline_s
        self.stale_replies = 0
        self.duplicate_replies = 0

    # -- state ---------------------------------------------------------------------------
    @property
    def open(self) -> bool:
        """A step is open (begun and not finished)."""
        return self._is_open

    def online(self, corner: int) -> bool:
        """True if the coordinator waits for ``corner``."""
        return self.links[corner] is LinkState.ONLINE

    def missing(self) -> list[int]:
        """Online corners that have not answered the open step."""
        return [i for i in range(self.n) if self.links[i] is LinkState.ONLINE and self._replies[i] is None]

    # -- protocol ------------------------------------------------------------------------
    def begin(self, step: int, now_s: float, deadline_s: float | None = None) -> None:
        """Open ``step`` at wall time ``now_s`` [s]; corners flagged to rejoin go online.

        ``deadline_s`` overrides the deadline for this step only; steps below
        :data:`STARTUP_STEPS` wait at least :data:`STARTUP_DEADLINE_S` (:attr:`step_deadline_s`).
        """
        if self._is_open:
            raise RuntimeError(f"step {self.step} is still open")
        if step <= self.step:
            raise ValueError(f"step: must increase, got {step} after {self.step}")
        self.step = int(step)
        self.started_s = float(now_s)
        base = self.deadline_s if deadline_s is None else float(deadline_s)
        self._step_deadline_s = max(base, STARTUP_DEADLINE_S) if step < STARTUP_STEPS else base
        self._replies = [None] * self.n
        for i in range(self.n):
            if self._rejoin_next[i]:
                self._rejoin_next[i] = False
                if self.links[i] is LinkState.LOST:
                    self.links[i] = LinkState.ONLINE
                    self._events.append(LinkEvent(i, self.step, lost=False))
        self._waiting = self.links.count(LinkState.ONLINE)
        self._is_open = True

    def offer(self, corner: int, reply: CornerReply) -> str:
        """Hand in a reply; returns ``"accepted"``, ``"stale"``, ``"duplicate"`` or ``"ignored"``.

        A reply for another step than the open one never counts; from a lost
        corner it shows the corner is alive again, so it rejoins from the next step.
        """
        if not 0 <= corner < self.n:
            return "ignored"
        if not self._is_open or reply.step != self.step:
            self.stale_replies += 1
            if self.links[corner] is LinkState.LOST:
                self._rejoin_next[corner] = True
            return "stale"
        if self._replies[corner] is not None:
            self.duplicate_replies += 1
            return "duplicate"
        self._replies[corner] = reply
        if self.links[corner] is LinkState.LOST:
            self.links[corner] = LinkState.ONLINE
            self._rejoin_next[corner] = False
            self._events.append(LinkEvent(corner, self.step, lost=False))
        else:
            self._waiting -= 1
        return "accepted"

    @property
    def step_deadline_s(self) -> float:
        """The deadline of the open (or last) step [s wall]."""
        return self._step_deadline_s

    def complete(self) -> bool:
        """Every online corner has answered the open step."""
        return self._is_open and self._waiting == 0

    def expired(self, now_s: float) -> bool:
        """The deadline of the open step has passed with online corners still missing."""
        return self._is_open and bool(self.missing()) and (now_s - self.started_s) >= self._step_deadline_s

    def finish(
        self,
        stroke_m: Sequence[float],
        stroke_velocity_mps: Sequence[float],
        dt_s: float,
        failsafe: Sequence[FailsafeDamper],
        now_s: float | None = None,
    ) -> StepOutcome:
        """Close the open step; missing corners get ``failsafe[i].step(stroke, velocity, dt)``.

        Online corners still missing go lost (one ``LinkEvent(lost=True)`` each).
        """
        if not self._is_open:
            raise RuntimeError("no step is open")
        rows: list[tuple[float, float, float, float, bool, bool, int]] = []
        waited = 0.0 if now_s is None else max(0.0, now_s - self.started_s)
        for i, r in enumerate(self._replies):
            if r is None:
                if self.links[i] is LinkState.ONLINE:
                    self.links[i] = LinkState.LOST
                    self._events.append(LinkEvent(i, self.step, lost=True, waited_s=waited))
                v = float(stroke_velocity_mps[i])
                f, s = failsafe[i].step(float(stroke_m[i]), v, dt_s)
                # P_d = F·v (Eq. 2.42); a lost corner returns nothing to the bus
                rows.append((float(f), float(s), float(f) * v, 0.0, True, True, 0))
            else:
                rows.append((r.force, r.slope, r.power_damper, r.power_dc, False, r.failsafe, r.control_state))
        force, slope, p_d, p_dc, sub, fs, cs = zip(*rows, strict=True)
        events, self._events = self._events, []
        self._is_open = False
        return StepOutcome(
            self.step,
            np.array(force),
            np.array(slope),
            np.array(p_d),
            np.array(p_dc),
            np.array(sub, dtype=bool),
            np.array(fs, dtype=bool),
            np.array(cs, dtype=np.int64),
            events,
        )


class ScalarDamper:
    """Adapts an array damper (vehicle Damper protocol) or a Corner to :class:`FailsafeDamper`."""

    def __init__(self, damper: Any) -> None:
        self.damper = damper

    def step(self, stroke_m: float, stroke_velocity_mps: float, dt_s: float) -> tuple[float, float]:
        out = self.damper.step(stroke_m, stroke_velocity_mps, dt_s)
        if hasattr(out, "force"):
            return float(out.force), float(out.force_slope)
        f, s = out
        return float(np.asarray(f).reshape(-1)[0]), float(np.asarray(s).reshape(-1)[0])
