"""The progress line: rate and ETA count from the first progress, unknowns show ``--``."""

from __future__ import annotations

import io

import pytest

from regen_suspension import progress as progress_mod
from regen_suspension.progress import Progress


class _Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> _Clock:
    c = _Clock()
    monkeypatch.setattr(progress_mod.time, "monotonic", c)
    return c


def test_a_start_up_wait_does_not_skew_the_rate_or_the_eta(clock: _Clock) -> None:
    out = io.StringIO()
    bar = Progress(60.0, label="vehicle", unit="s sim", stream=out, min_interval_s=0.0)
    clock.t += 30.0  # the graph comes up: nothing done yet
    bar.update(0.0, "| RTF --")
    assert "-- s sim/s" in out.getvalue() and "ETA   -- s" in out.getvalue() and "nan" not in out.getvalue()
    clock.t += 1.0
    bar.update(2.0)  # first progress: the rate starts here
    assert bar.rate() is None
    clock.t += 4.0
    bar.update(10.0)  # 8 s sim in 4 s: 2 s sim/s, 50 s sim left -> 25 s
    assert bar.rate() == pytest.approx(2.0)
    last = out.getvalue().splitlines()[-1]
    assert "2 s sim/s ETA   25 s" in last, last
    clock.t += 25.0
    bar.update(60.0)
    clock.t += 10.0  # closing takes a while (a cluster shutting down): the rate is the run's
    bar.close()
    assert "100.0% 2 s sim/s ETA    0 s" in out.getvalue().splitlines()[-1]


def test_a_run_done_in_its_first_update_reports_its_mean_rate(clock: _Clock) -> None:
    out = io.StringIO()
    with Progress(1.0, label="bench", stream=out, min_interval_s=0.0) as bar:
        clock.t += 4.0
        bar.update(1.0)
    assert out.getvalue().splitlines()[-1].startswith("bench [########################] 100.0% 0.25 /s ETA    0 s")


def test_a_pipe_gets_a_line_at_most_every_interval(clock: _Clock) -> None:
    out = io.StringIO()  # not a TTY: one line per min_interval_s (10 s by default)
    bar = Progress(100.0, label="x", unit="steps", stream=out)
    for k in range(1, 50):
        clock.t += 1.0
        bar.update(float(k))
    bar.close()
    lines = out.getvalue().splitlines()
    assert 4 <= len(lines) <= 7, lines
    assert all("nan" not in line for line in lines)


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_note_gets_its_own_line_and_the_bar_is_drawn_again(clock: _Clock) -> None:
    out = _Tty()
    bar = Progress(10.0, label="sweep", unit="s sim", stream=out, min_interval_s=0.0)
    bar.update(1.0)
    bar.note("study sweep: Dask dashboard http://127.0.0.1:8787/status")
    text = out.getvalue()
    # the bar's line is blanked, the note ends with a newline, the bar follows on the next line
    before, _, after = text.rpartition("study sweep: Dask dashboard http://127.0.0.1:8787/status\n")
    assert before.endswith("\r" + " " * 150 + "\r") and after.lstrip("\r").startswith("sweep ["), repr(text)
    quiet = io.StringIO()
    Progress(10.0, enabled=False, stream=quiet).note("an address")
    assert quiet.getvalue() == "an address\n"  # printed even with the bar off (--quiet)
