"""``up`` waits for the corners' last /diagnostics only after a run that ended by itself.

A Ctrl-C used to hold ``up`` for :data:`LAST_DIAGNOSTICS_WAIT_S` (4 s) waiting for the
/diagnostics of the run's last whole second, which a stopped run never sends (measured:
5.9 s from SIGINT to exit, 1.5 s of it stopping the seven nodes).
"""

from __future__ import annotations

import pytest

from regen_suspension.commands.up import _awaits_last_diagnostics


@pytest.mark.parametrize(
    ("bag", "interrupted", "error", "waits"),
    [
        (False, False, None, True),  # a whole run without a bag: the band needs the last report
        (True, False, None, False),  # with a bag the band comes from the bag
        (False, True, None, False),  # Ctrl-C / SIGTERM: the last second is never reported
        (False, False, "road_vehicle exited with status 1", False),  # the time master died
    ],
)
def test_up_waits_for_the_last_diagnostics_only_after_a_whole_run(
    bag: bool, interrupted: bool, error: str | None, waits: bool
) -> None:
    assert _awaits_last_diagnostics(bag, interrupted, error) is waits
