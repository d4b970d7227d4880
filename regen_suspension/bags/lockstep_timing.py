"""Where a lockstep step's wall time goes, from the excitations and replies of a bag.

Every step k the road vehicle sends four ``<corner>/excitation`` messages and waits for
the four ``<corner>/damper_force`` replies (``step`` = k). The bag's log times of these
eight topics time each step:

* with ``up --bag`` the road vehicle hands them to the logger in its records (docs/bags.md):
  the log time is the vehicle's own send time of an excitation and receive time of a reply, so
  the figures are the vehicle's view of its lockstep (with ``--single-process`` it calls the
  corners one after another, all four excitations sent first: a corner's round trip includes the
  corners before it);
* with a logger that subscribed to them itself, the log time is the logger's receive time
  (each later than the vehicle's by a DDS delivery to the logger).

Per step: the wall time to the next step's first excitation, the spread over which the four
excitations went out, the corners' phase (first excitation to last reply), the vehicle's
phase (last reply to the next first excitation: its physics, bookkeeping and any pacing or
wait for the bag logger) and each corner's round trip (its excitation to its reply), with
which corner answered last how often.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from regen_suspension import topics
from regen_suspension.bags.reader import Bag, BagError

__all__ = [
    "SPANS",
    "LockstepTiming",
    "Percentiles",
    "format_lockstep_timing",
    "lockstep_prefixes",
    "lockstep_timing",
    "timing_rows",
]

#: the percentiles reported [%]
PERCENTILES = (50.0, 90.0, 99.0)


class Percentiles(NamedTuple):
    """A span over the steps analysed [µs]."""

    median_us: float
    p90_us: float
    p99_us: float
    max_us: float

    @classmethod
    def of(cls, ns: np.ndarray) -> Percentiles:
        if ns.size == 0:
            return cls(*(float("nan"),) * 4)
        p50, p90, p99 = np.percentile(ns, PERCENTILES) / 1e3
        return cls(float(p50), float(p90), float(p99), float(ns.max() / 1e3))


class LockstepTiming(NamedTuple):
    """The lockstep's timing over the steps of a bag (:func:`lockstep_timing`)."""

    prefix: str  # the vehicle namespace ("" at the root)
    steps: int  # steps with all excitations and replies in the bag, after the skipped ones
    skipped_steps: int  # the first steps left out (start-up)
    step: Percentiles  # first excitation of step k to that of step k + 1
    excitations_spread: Percentiles  # first to last excitation of a step
    corners_phase: Percentiles  # first excitation to last reply
    vehicle_phase: Percentiles  # last reply to the next step's first excitation
    round_trip: dict[str, Percentiles]  # by corner: its excitation to its reply
    last_reply_share: dict[str, float]  # by corner: share of the steps whose last reply was its

    def as_dict(self) -> dict[str, Any]:
        """The figures as plain JSON data."""
        return {
            "prefix": self.prefix,
            "steps": self.steps,
            "skipped_steps": self.skipped_steps,
            "step": self.step._asdict(),
            "excitations_spread": self.excitations_spread._asdict(),
            "corners_phase": self.corners_phase._asdict(),
            "vehicle_phase": self.vehicle_phase._asdict(),
            "round_trip": {c: p._asdict() for c, p in self.round_trip.items()},
            "last_reply_share": dict(self.last_reply_share),
        }


def lockstep_prefixes(bag: Bag) -> list[str]:
    """The vehicle namespaces whose eight lockstep topics are all in the bag ("" for the root)."""
    first = topics.corner_topic(topics.CORNERS[0], topics.EXCITATION)
    found = []
    for name in sorted(bag.topics):
        if name.endswith(first):
            prefix = name[: -len(first)]
            if all(t in bag.topics for t in topics.lockstep_record_topics(prefix)):
                found.append(prefix)
    return found


def _by_step(columns: Mapping[str, np.ndarray], n: int) -> np.ndarray:
    """Log time [ns] of each step 0..n-1 of one topic (-1 where the bag has none; a repeat keeps the first)."""
    out = np.full(n, -1, dtype=np.int64)
    step = columns["step"].astype(np.int64)
    ok = (step >= 0) & (step < n)
    step, t = step[ok], columns["log_time"][ok].astype(np.int64)
    # the columns are in log-time order: the first message of each step
    steps, first = np.unique(step, return_index=True)
    out[steps] = t[first]
    return out


def lockstep_timing(bag: Bag, prefix: str | None = None, skip_steps: int = 0) -> LockstepTiming:
    """The lockstep timing of the vehicle under ``prefix`` (None: the only one in the bag).

    ``skip_steps``: the first steps left out (the start-up steps, which wait for a fresh graph).
    Raises :class:`BagError` when the bag lacks the lockstep topics or holds several vehicles
    and no ``prefix`` is given.
    """
    found = lockstep_prefixes(bag)
    if prefix is None:
        if not found:
            raise BagError(
                "no lockstep in this bag: it needs the eight topics /fl/excitation ... /rr/damper_force "
                "(record them, or leave them out of the bag logger's exclude)"
            )
        if len(found) > 1:
            listed = ", ".join(p or "/" for p in found)
            raise BagError(f"several vehicles in this bag ({listed}): choose one with --namespace")
        prefix = found[0]
    else:
        prefix = "/" + prefix.strip("/") if prefix.strip("/") else ""
        if prefix not in found:
            listed = ", ".join(p or "/" for p in found) or "none"
            raise BagError(f"no lockstep of namespace {prefix or '/'} in this bag (vehicles: {listed})")
    excitations = topics.corner_topics(topics.EXCITATION, prefix)
    replies = topics.corner_topics(topics.DAMPER_FORCE, prefix)
    cols = bag.read_topics({t: ["step"] for t in (*excitations, *replies)})
    n = max((int(c["step"].max()) + 1 for c in cols.values() if c["step"].size), default=0)
    sent = np.vstack([_by_step(cols[t], n) for t in excitations])  # rows: the corners in id order
    replied = np.vstack([_by_step(cols[t], n) for t in replies])
    times = np.vstack([sent, replied])
    complete: np.ndarray = np.asarray((times >= 0).all(axis=0))
    complete[: max(0, skip_steps)] = False
    ks = np.flatnonzero(complete)
    first_sent = sent[:, ks].min(axis=0)
    last_sent = sent[:, ks].max(axis=0)
    last_reply = replied[:, ks].max(axis=0)
    # step k to k + 1 where both are complete
    follows = np.flatnonzero(np.diff(ks) == 1)
    step_ns = first_sent[follows + 1] - first_sent[follows]
    vehicle_ns = first_sent[follows + 1] - last_reply[follows]
    last = np.argmax(replied[:, ks], axis=0) if ks.size else np.zeros(0, dtype=np.intp)
    return LockstepTiming(
        prefix=prefix,
        steps=int(ks.size),
        skipped_steps=max(0, min(skip_steps, n)),
        step=Percentiles.of(step_ns),
        excitations_spread=Percentiles.of(last_sent - first_sent),
        corners_phase=Percentiles.of(last_reply - first_sent),
        vehicle_phase=Percentiles.of(vehicle_ns),
        round_trip={c: Percentiles.of(replied[i, ks] - sent[i, ks]) for i, c in enumerate(topics.CORNERS)},
        last_reply_share={
            c: float(np.count_nonzero(last == i) / ks.size) if ks.size else float("nan")
            for i, c in enumerate(topics.CORNERS)
        },
    )


#: the spans of a step as the tables name them: (label, field of :class:`LockstepTiming`), the step first
SPANS = (
    ("step (to the next excitations)", "step"),
    ("excitations sent over", "excitations_spread"),
    ("corners (first sent, last reply)", "corners_phase"),
    ("vehicle (last reply, next sent)", "vehicle_phase"),
)


def timing_rows(timing: Mapping[str, Any]) -> list[tuple[str, Mapping[str, float]]]:
    """(label, percentiles) of each span, then of each corner's round trip, from :meth:`LockstepTiming.as_dict`:
    the rows ``bag lockstep`` prints and ``analyze``'s report tabulates."""
    rows = [(label, timing[key]) for label, key in SPANS]
    return rows + [(f"{c} round trip", p) for c, p in timing["round_trip"].items()]


def format_lockstep_timing(t: LockstepTiming) -> str:
    """A readable table of :func:`lockstep_timing`'s figures."""
    notes = {label: "physics, bookkeeping, pace, bag waits" for label, key in SPANS if key == "vehicle_phase"}
    notes.update(
        {f"{c} round trip": f"last reply in {100 * s:.0f} % of the steps" for c, s in t.last_reply_share.items()}
    )
    lines = [
        f"lockstep of {t.prefix or '/'}: {t.steps} steps (the first {t.skipped_steps} left out), wall time [µs] "
        "from the bag's log times",
        f"{'':<34} {'median':>9} {'p90':>9} {'p99':>9} {'max':>10}",
    ]
    for i, (label, p) in enumerate(timing_rows(t.as_dict())):
        name = label if i == 0 else f"  {label}"  # the parts under the step
        lines.append(
            f"{name:<34} {p['median_us']:9.1f} {p['p90_us']:9.1f} {p['p99_us']:9.1f} {p['max_us']:10.1f}  "
            f"{notes.get(label, '')}".rstrip()
        )
    return "\n".join(lines)
