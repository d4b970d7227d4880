"""The axle ECU's energy book (plant/axle.py): no double counting when a corner's energy dips."""

from __future__ import annotations

import numpy as np
import pytest

from regen_suspension.plant.axle import ChannelEnergy


def test_a_dip_of_the_corner_energy_is_booked_as_a_negative_increment_not_a_restart() -> None:
    """The bug of issue 9: a 1e-4 J dip used to add the corner's whole running total again."""
    book = ChannelEnergy()
    rng = np.random.default_rng(3)
    e = np.cumsum(rng.uniform(0.0, 0.5, 2000))  # cumulative corner energy [J]
    e[700] = e[699] - 1e-4  # one legitimate dip (power_dc < 0 for a sample)
    e_d = np.cumsum(rng.uniform(0.0, 2.0, 2000))
    e_d[1200] = e_d[1199] - 1e-4
    for k in range(e.size):
        book.update(5 * k, float(e[k]), float(e_d[k]))
    assert book.restarts == 0
    assert book.energy_dc_J == pytest.approx(e[-1], rel=1e-12)
    assert book.energy_damper_J == pytest.approx(e_d[-1], rel=1e-12)


def test_a_restarted_corner_is_recognised_by_its_step_counter() -> None:
    book = ChannelEnergy()
    for k in range(100):
        book.update(k, 0.1 * k, 0.3 * k)
    before = book.energy_dc_J
    # the corner process restarts: its step counter and energies start again from zero
    for k in range(50):
        book.update(k, 0.2 * k, 0.5 * k)
    assert book.restarts == 1
    assert book.energy_dc_J == pytest.approx(before + 0.2 * 49, rel=1e-12)
    assert book.energy_damper_J == pytest.approx(0.3 * 99 + 0.5 * 49, rel=1e-12)


def test_windows_add_up_to_the_book() -> None:
    book = ChannelEnergy()
    total = 0.0
    for k in range(300):
        book.update(k, 0.01 * k * k, 0.0)
        if k % 7 == 0:
            total += book.take_window()[0]
    total += book.take_window()[0]
    assert total == pytest.approx(book.energy_dc_J, rel=1e-12)
