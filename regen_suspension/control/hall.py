"""Rotor angle and speed from the three Hall latches: :class:`HallEstimator` (thesis §5.2.1, Eq. 5.22-5.23).

The firmware's sensor algorithm, pure Python (no rclpy): the detailed drive
samples it at the PWM rate (:meth:`HallEstimator.sample`), the fast drive runs
the same estimator by events over a step's samples (:meth:`HallEstimator.advance`).
"""

from __future__ import annotations

import math

from regen_suspension.physics.machine import RPM_PER_RADPS, MachineParams

__all__ = ["HallEstimator"]

_SECTOR = math.pi / 3.0  # one Hall sector, 60° electrical [rad]
_TWO_PI = 2.0 * math.pi


class HallEstimator:
    """Rotor angle and speed from three Hall latches (§5.2.1, Eq. 5.22-5.23).

    The latches give the electrical 60° sector; they are sampled at the PWM rate
    f_sw. Speed is captured between consecutive edges of any sensor (12°
    mechanical with p = 5): ``Omega = (60°/p) f_sw / count``. The angle is the
    edge angle, interpolated with the last captured speed and never beyond the
    next edge, corrected at every edge. Without an edge for longer than the last
    period the speed estimate decays as (60°/p)/elapsed; estimates below the
    minimum speed (60 rpm) or after the 200 ms timeout are zero. The speed is
    then low-pass filtered at 50 Hz (first order, discretised exactly).

    Parameters
    ----------
    params
        Uses ``pole_pairs``, ``switching_frequency_Hz``, ``hall_timeout_s``,
        ``hall_min_speed_rpm``, ``speed_filter_cutoff_Hz``.

    Attributes
    ----------
    speed_raw
        Edge-period speed estimate before the filter [rad/s] (mechanical).
    speed
        Filtered speed estimate [rad/s] (mechanical).
    angle_cumulative
        Estimated cumulative electrical angle [rad].
    """

    def __init__(self, params: MachineParams) -> None:
        self.pole_pairs = params.pole_pairs
        self.sample_period_s = 1.0 / params.switching_frequency_Hz
        self.edge_angle_mech = _SECTOR / params.pole_pairs
        self.timeout_samples = round(params.hall_timeout_s * params.switching_frequency_Hz)
        self.min_speed = params.hall_min_speed_rpm / RPM_PER_RADPS
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * params.speed_filter_cutoff_Hz * self.sample_period_s)
        # for advance(): ln(1 - α), the hold count E/(Ω T) and the decay count below the minimum speed
        self._ln_beta = math.log1p(-self.alpha)
        self._e_per_t = self.edge_angle_mech / self.sample_period_s
        self._c_min = self._e_per_t / self.min_speed if self.min_speed > 0.0 else math.inf
        self.reset()

    def reset(self, theta_e: float = 0.0, speed_filtered: float = 0.0) -> None:
        """Forget all edges; the angle starts mid-sector of ``theta_e``.

        Parameters
        ----------
        theta_e
            True cumulative electrical angle [rad].
        speed_filtered
            Initial state of the 50 Hz speed filter [rad/s].
        """
        self._k = math.floor(theta_e / _SECTOR)
        self._count = 0
        self._edges_seen = 0
        self._period_speed = 0.0
        self.speed_raw = 0.0
        self.speed = speed_filtered
        self.angle_cumulative = (self._k + 0.5) * _SECTOR
        self._theta_prev = theta_e

    def rebase(self, turns: int) -> None:
        """Follow the true angle being rewound by ``turns`` whole electrical turns (no spurious edges)."""
        self._k -= 6 * turns
        self.angle_cumulative -= turns * _TWO_PI
        self._theta_prev -= turns * _TWO_PI

    @property
    def angle(self) -> float:
        """Estimated electrical angle wrapped to [0, 2π) [rad]."""
        return self.angle_cumulative % _TWO_PI

    def sample(self, theta_e: float) -> None:
        """One sample at f_sw given the true cumulative electrical angle ``theta_e`` [rad].

        Updates ``speed_raw``, ``speed`` (filtered) [rad/s] and ``angle_cumulative`` [rad].
        """
        k = math.floor(theta_e / _SECTOR)
        self._count += 1
        theta_prev = self._theta_prev
        self._theta_prev = theta_e
        if k != self._k:
            edges = k - self._k
            if self._edges_seen > 0:
                # Eq. 5.22: Omega = theta f_sw / count
                self._period_speed = edges * self.edge_angle_mech / (self._count * self.sample_period_s)
            self._edges_seen += 1
            self._k = k
            self._count = 0
            w = self._period_speed
            # edge capture: the timer holds the edge instant, so the angle at this sample is the edge
            # angle plus the rotation since the edge, f·T_s at the captured speed (f ∈ [0, 1))
            self.angle_cumulative = k * _SECTOR
            if self._edges_seen > 1 and theta_e > theta_prev:
                f = (theta_e - k * _SECTOR) / (theta_e - theta_prev)
                self.angle_cumulative += self.pole_pairs * w * (f if f < 1.0 else 1.0) * self.sample_period_s
        else:
            w = self._period_speed
            if self._edges_seen > 1 and w > 0.0:
                elapsed = self._count * self.sample_period_s
                if self._count > self.timeout_samples:
                    w = self._period_speed = 0.0
                elif elapsed * w > self.edge_angle_mech:
                    w = self.edge_angle_mech / elapsed
            # interpolate, never past the next edge
            a = self.angle_cumulative + self.pole_pairs * w * self.sample_period_s
            lim = (k + 1) * _SECTOR
            self.angle_cumulative = a if a < lim else lim
        if w < self.min_speed:
            w = 0.0
        self.speed_raw = w
        self.speed += self.alpha * (w - self.speed)

    def advance(self, theta0: float, dtheta: float, n: int) -> float:
        """``n`` samples at θ_e = θ0 + m·dθ (m = 0 … n−1) by events, as ``n`` calls of :meth:`sample`.

        The fast mode's estimator: instead of looping over the samples it jumps from Hall
        edge to Hall edge (edge sample index from the linear angle), and runs the 50 Hz
        filter in closed form over each stretch of constant raw speed,
        s_L = w + (s_0 − w)·β^L and Σ s_j = L·w + (s_0 − w)·β(1 − β^L)/α with β = 1 − α.
        The 1/elapsed decay after a late edge is taken in chunks of ≤ 1/4 of the count at
        its midpoint value (< 0.5 % of the decaying estimate). Edge times, captured periods,
        timeout and minimum speed are those of :meth:`sample`.

        Parameters
        ----------
        theta0
            True cumulative electrical angle at the first sample [rad].
        dtheta
            Electrical angle advance per sample, >= 0 [rad].
        n
            Number of samples, >= 1.

        Returns
        -------
        float
            Mean of the filtered speed over the ``n`` samples [rad/s]; ``self.speed`` is the last.
        """
        S = _SECTOR
        k = self._k
        s = self.speed
        P = self._period_speed
        c1 = self._count + n
        if (
            (dtheta <= 0.0 or theta0 + (n - 1) * dtheta < (k + 1) * S)
            and self._edges_seen > 1
            and P >= self.min_speed
            and c1 * P <= self._e_per_t
            and c1 <= self.timeout_samples
        ):
            # the common step: no edge, the captured speed held throughout (inlined _no_edge/_hold)
            self._count = c1
            bL = math.exp(n * self._ln_beta)
            d = s - P
            self.speed = P + d * bL
            self.speed_raw = P
            a = self.angle_cumulative + self.pole_pairs * P * self.sample_period_s * n
            lim = (k + 1) * S
            self.angle_cumulative = a if a < lim else lim
            self._theta_prev = theta0 + (n - 1) * dtheta
            return P + d * (1.0 - bL) * (1.0 - self.alpha) / (self.alpha * n)
        total = 0.0
        alpha = self.alpha
        m = 0
        while m < n:
            # first sample at or past the next sector boundary
            if dtheta > 0.0:
                me = math.ceil(((k + 1) * S - theta0) / dtheta)
                if me < m:
                    me = m
                if me < n and math.floor((theta0 + me * dtheta) / S) <= k:
                    me += 1
            else:
                me = n
            last = me if me < n else n
            if last > m:
                s, tot = self._no_edge(s, last - m)
                total += tot
            if me >= n:
                break
            kk = math.floor((theta0 + me * dtheta) / S)
            count = self._count + 1
            if self._edges_seen > 0:
                # Eq. 5.22: Omega = theta f_sw / count
                self._period_speed = (kk - k) * self._e_per_t / count
            self._edges_seen += 1
            self._k = k = kk
            self._count = 0
            w = self._period_speed
            # edge capture, as in sample(): the rotation since the edge at the captured speed
            self.angle_cumulative = k * S
            th = theta0 + me * dtheta
            th_prev = theta0 + (me - 1) * dtheta if me > 0 else self._theta_prev
            if self._edges_seen > 1 and th > th_prev:
                f = (th - k * S) / (th - th_prev)
                self.angle_cumulative += self.pole_pairs * w * (f if f < 1.0 else 1.0) * self.sample_period_s
            if w < self.min_speed:
                w = 0.0
            self.speed_raw = w
            s += alpha * (w - s)
            total += s
            m = me + 1
        self.speed = s
        self._theta_prev = theta0 + (n - 1) * dtheta
        return total / n

    def _no_edge(self, s: float, L: int) -> tuple[float, float]:
        """``L`` samples without an edge from filter state ``s`` → (end state, Σ of the states)."""
        c0 = self._count
        c1 = c0 + L
        self._count = c1
        P = self._period_speed
        w_min = self.min_speed
        if not (self._edges_seen > 1 and P > 0.0):
            w = P if P >= w_min else 0.0
            self.speed_raw = w
            return self._hold(s, w, L)
        total = 0.0
        t_out = self.timeout_samples
        # hold while count·T·P <= E (and not timed out)
        c_h = min(math.floor(self._e_per_t / P), t_out)
        if c0 < c_h:
            nh = (c1 if c1 < c_h else c_h) - c0
            w = P if P >= w_min else 0.0
            s, tot = self._hold(s, w, nh)
            total += tot
            a = self.angle_cumulative + self.pole_pairs * P * self.sample_period_s * nh
            lim = (self._k + 1) * _SECTOR
            self.angle_cumulative = a if a < lim else lim
            self.speed_raw = w
            c0 += nh
        if c0 < c1:
            # past the expected edge the angle waits at the next edge
            self.angle_cumulative = (self._k + 1) * _SECTOR
        # decay E/(count T) while above the minimum speed and before the timeout
        c_d = min(c1, t_out, math.floor(self._c_min) if self._c_min < 1e18 else c1)
        while c0 < c_d:
            width = c0 >> 3
            if width < 4:
                width = 4
            if c0 + width > c_d:
                width = c_d - c0
            w = self._e_per_t / (c0 + 0.5 * (width + 1))
            s, tot = self._hold(s, w, width)
            total += tot
            self.speed_raw = w
            c0 += width
        if c0 < c1:
            if c1 > t_out:
                self._period_speed = 0.0
            s, tot = self._hold(s, 0.0, c1 - c0)
            total += tot
            self.speed_raw = 0.0
        return s, total

    def _hold(self, s: float, w: float, L: int) -> tuple[float, float]:
        """Filter over ``L`` samples of constant raw speed ``w`` → (end state, Σ of the states)."""
        bL = math.exp(L * self._ln_beta)
        d = s - w
        return w + d * bL, L * w + d * (1.0 - bL) * (1.0 - self.alpha) / self.alpha
