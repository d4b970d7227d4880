"""Axle energy accounting of the axle ECU (thesis §6.3): corner energies summed without double counting.

An ECU hears each corner's cumulative energies (``CornerState.energy_dc``,
``energy_damper``) at the state rate and books their increments. A corner's
cumulative energy may legitimately fall (``power_damper`` and ``power_dc`` are
negative in some samples), so a fall says nothing; a corner that restarted is
recognised by its own step counter going back (``CornerState.step`` counts the
corner model's steps since it was created), and then its whole new running total
is the increment. The first sample books the corner's energy since its start, so
an axle's energy equals the sum of its corners' energies. No rclpy here.
"""

from __future__ import annotations

__all__ = ["ChannelEnergy"]


class ChannelEnergy:
    """The energy book of one ECU channel (one corner).

    Attributes
    ----------
    energy_dc_J, energy_damper_J
        Accumulated DC and damper (mechanical) energy since the ECU started [J].
    restarts
        Times the corner was seen to restart.
    """

    __slots__ = (
        "_last_d",
        "_last_dc",
        "_last_step",
        "energy_damper_J",
        "energy_dc_J",
        "restarts",
        "window_d",
        "window_dc",
    )

    def __init__(self) -> None:
        self.energy_dc_J = 0.0
        self.energy_damper_J = 0.0
        self.window_dc = 0.0
        self.window_d = 0.0
        self.restarts = 0
        self._last_step = -1
        self._last_dc = 0.0
        self._last_d = 0.0

    def update(self, corner_step: int, energy_dc_J: float, energy_damper_J: float) -> tuple[float, float]:
        """Book one CornerState sample; returns the (DC, damper) increments [J] it added."""
        if self._last_step < 0 or corner_step < self._last_step:
            # first sample, or the corner restarted: its cumulative energies count from its start
            self.restarts += self._last_step >= 0
            inc_dc, inc_d = energy_dc_J, energy_damper_J
        else:
            inc_dc, inc_d = energy_dc_J - self._last_dc, energy_damper_J - self._last_d
        self._last_step = corner_step
        self._last_dc, self._last_d = energy_dc_J, energy_damper_J
        self.energy_dc_J += inc_dc
        self.energy_damper_J += inc_d
        self.window_dc += inc_dc
        self.window_d += inc_d
        return inc_dc, inc_d

    def take_window(self) -> tuple[float, float]:
        """The (DC, damper) energy booked since the last call [J], and start a new window."""
        w = (self.window_dc, self.window_d)
        self.window_dc = self.window_d = 0.0
        return w
