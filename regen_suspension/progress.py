"""A dependency-free progress line on stderr for long CLI runs.

Shows a bar, percentage, rate and ETA on a TTY; on a pipe or file it prints a
line at most every ``min_interval_s`` seconds (so CI logs stay short). The rate and
the ETA count from the first update that made progress, so a start-up wait (a ROS
graph coming up, a kernel compiling) does not skew them; until then they show ``--``.
"""

from __future__ import annotations

import sys
import time
from types import TracebackType
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """Progress over ``total`` units, used as a context manager.

    Parameters
    ----------
    total
        Number of units (steps, seconds of simulated time, ...).
    label
        Shown before the bar.
    unit
        Unit name for the rate, e.g. ``"s sim"``.
    enabled
        False silences it (``--quiet``).
    """

    def __init__(
        self,
        total: float,
        label: str = "",
        unit: str = "",
        enabled: bool = True,
        stream: TextIO | None = None,
        min_interval_s: float | None = None,
    ) -> None:
        self.total = max(float(total), 1e-12)
        self.label = label
        self.unit = unit
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.min_interval_s = min_interval_s if min_interval_s is not None else (0.1 if self.tty else 10.0)
        self.done = 0.0
        self._t0 = time.monotonic()
        #: (time, units done) of the first update that made progress: the rate counts from there
        self._first: tuple[float, float] | None = None
        self._finished_at: float | None = None
        self._last = -1e9
        self.extra = ""

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    def update(self, done: float, extra: str = "") -> None:
        """Set progress to ``done`` units (absolute), with optional trailing text."""
        self.done = float(done)
        self.extra = extra
        now = time.monotonic()
        if self._first is None and self.done > 0.0:
            self._first = (now, self.done)
        if self.done >= self.total and self._finished_at is None:
            self._finished_at = now  # the rate of a finished run stops here (not at a later close)
        if self.enabled and now - self._last >= self.min_interval_s:
            self._last = now
            self._draw(now)

    def note(self, text: str) -> None:
        """A line of its own (a warning, an address) without breaking the bar: on a TTY the bar's
        line is cleared, the text printed and the bar drawn again below it."""
        if self.tty and self.enabled and self._last > -1e9:
            self.stream.write("\r" + " " * 150 + "\r" + text + "\n")
            self._draw(time.monotonic())
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def _draw(self, now: float) -> None:
        frac = min(self.done / self.total, 1.0)
        rate = self.rate(now)
        unit = f"{self.unit}/s" if self.unit else "/s"
        if rate is None:
            speed, eta = f"-- {unit}", "ETA   -- s"
        else:
            speed, eta = f"{rate:.3g} {unit}", f"ETA {max(self.total - self.done, 0.0) / rate:4.0f} s"
        bar = "#" * int(frac * 24)
        text = f"{self.label} [{bar:<24}] {100 * frac:5.1f}% {speed} {eta} {self.extra}".rstrip()
        if self.tty:
            self.stream.write("\r" + text[:150].ljust(150))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def rate(self, now: float | None = None) -> float | None:
        """Units per second from the first update that made progress to now, or to the update that
        reached the total (None until a second update made progress).

        A run that finished within its first update: the mean rate since the constructor.
        """
        now = time.monotonic() if now is None else now
        if self._finished_at is not None:
            now = min(now, self._finished_at)
        if self._first is not None:
            t1, d1 = self._first
            if now > t1 and self.done > d1:
                return (self.done - d1) / (now - t1)
        if self.done >= self.total and now > self._t0:
            return self.done / (now - self._t0)
        return None

    def close(self) -> None:
        """Draw the final state and end the line."""
        if not self.enabled:
            return
        self._draw(time.monotonic())
        if self.tty:
            self.stream.write("\n")
        self.stream.flush()
