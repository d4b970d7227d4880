"""Which topics the bag logger records: its ``topics``, ``exclude`` and ``include_hidden`` parameters.

One rule, used by the ``bag_logger`` node when it discovers a topic and by ``up --bag`` (and the
launch file with ``bag:=true``) to know, before anything starts, which of the vehicle's lockstep
topics the logger will subscribe to: the vehicle's start gate and its back-pressure wait for the
logger only on topics it records (:func:`regen_suspension.bringup.recording_gates`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from regen_suspension.errors import UserError

__all__ = ["TopicSelection"]


@dataclass(frozen=True)
class TopicSelection:
    """The logger's topic filter.

    Attributes
    ----------
    only
        Record only these topics (empty: every topic the other rules let through).
    exclude
        Never record these topics.
    include_hidden
        Also record hidden topics (a name part starting with ``_``) when ``only`` is empty.
    under
        Namespace prefix of a logger in a namespace (``/car1/``; empty at the root): it records
        only that vehicle's topics.
    """

    only: frozenset[str] = frozenset()
    exclude: frozenset[str] = frozenset()
    include_hidden: bool = False
    under: str = ""

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any], namespace: str = "/") -> TopicSelection:
        """The selection of a logger with these parameter values (missing ones at their defaults) in ``namespace``.

        Raises UserError naming the parameter when ``topics`` or ``exclude`` is not a list of
        strings or ``include_hidden`` not a bool.
        """

        def names(key: str) -> frozenset[str]:
            v = values.get(key, [])
            if not isinstance(v, list | tuple) or not all(isinstance(t, str) for t in v):
                raise UserError(f"parameter {key}: expected a list of topic names, got {v!r}")
            return frozenset(t for t in v if t)

        hidden = values.get("include_hidden", False)
        if not isinstance(hidden, bool):
            raise UserError(f"parameter include_hidden: expected a bool, got {hidden!r}")
        under = "" if namespace in ("", "/") else "/" + namespace.strip("/") + "/"
        return cls(names("topics"), names("exclude"), hidden, under)

    def records(self, topic: str) -> bool:
        """True if the logger records ``topic`` (a fully qualified name) once it sees it on the graph."""
        if topic in self.exclude:
            return False
        if self.under and not topic.startswith(self.under):
            return False  # a logger in a namespace records that vehicle only
        if self.only:
            return topic in self.only
        return self.include_hidden or not any(part.startswith("_") for part in topic.split("/"))

    def left_out(self, wanted: Iterable[str]) -> tuple[str, ...]:
        """The topics of ``wanted`` this selection does not record, in the given order."""
        return tuple(t for t in wanted if not self.records(t))
