"""Field-oriented current control of the corner machine (thesis §5.2, Algorithm 1).

Pure algorithms of the controller firmware (no plant, no rclpy):

- the amplitude-invariant Clarke and Park transforms and their inverses
  (:func:`clarke`, :func:`park`, :func:`inverse_park`, :func:`inverse_clarke`);
- space-vector modulation by min-max zero-sequence injection (:func:`svm_duty_cycles`);
- the dq PI current controller with anti-windup and its PWM-period update, from
  measured phase currents to the three leg duty cycles (:class:`FocCurrentController`).

Sign convention: the generator convention of :mod:`regen_suspension.physics.machine`
(``i_q > 0`` brakes); the controller output is the machine terminal voltage
``v = -(K_p e + x)`` with the current error ``e = i_ref - i`` and integrator ``x``
(complex dq quantities, ``d + j q``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = [
    "FocCurrentController",
    "clarke",
    "inverse_clarke",
    "inverse_park",
    "park",
    "svm_duty_cycles",
]

_SQRT3 = math.sqrt(3.0)
_C3 = 0.5 * _SQRT3

FloatLike = float | npt.NDArray[np.float64]


# ------------------------------------------------------------------ transforms
def clarke(i_a: FloatLike, i_b: FloatLike) -> tuple[Any, Any]:
    """Amplitude-invariant Clarke transform from two phase quantities (a + b + c = 0).

    Parameters
    ----------
    i_a, i_b
        Phase a and b values, scalars or arrays of one shape [A or V].

    Returns
    -------
    tuple
        (α, β) in the units of the input.
    """
    return i_a, (i_a + 2.0 * i_b) / _SQRT3


def inverse_clarke(x_alpha: FloatLike, x_beta: FloatLike) -> tuple[Any, Any, Any]:
    """Amplitude-invariant inverse Clarke transform (α, β) → (a, b, c), in the units of the input."""
    a = x_alpha
    b = -0.5 * x_alpha + 0.5 * _SQRT3 * x_beta
    return a, b, -a - b


def park(x_alpha: FloatLike, x_beta: FloatLike, theta_e: FloatLike) -> tuple[Any, Any]:
    """Park transform (α, β) → (d, q) at electrical angle ``theta_e`` [rad], in the units of the input."""
    c, s = np.cos(theta_e), np.sin(theta_e)
    return c * x_alpha + s * x_beta, -s * x_alpha + c * x_beta


def inverse_park(x_d: FloatLike, x_q: FloatLike, theta_e: FloatLike) -> tuple[Any, Any]:
    """Inverse Park transform (d, q) → (α, β) at electrical angle ``theta_e`` [rad], in the units of the input."""
    c, s = np.cos(theta_e), np.sin(theta_e)
    return c * x_d - s * x_q, s * x_d + c * x_q


def svm_duty_cycles(v_a: FloatLike, v_b: FloatLike, v_c: FloatLike, dc_bus_voltage_V: float) -> tuple[Any, Any, Any]:
    """Space-vector modulation by min-max zero-sequence injection → leg duty cycles.

    Linear for |v_dq| <= V_dc/sqrt(3); beyond it the duties clip (overmodulation).

    Parameters
    ----------
    v_a, v_b, v_c
        Phase voltage references, scalars or arrays of one shape [V].
    dc_bus_voltage_V
        DC bus voltage V_dc [V], > 0.

    Returns
    -------
    tuple
        Duty cycles (d_a, d_b, d_c), each in [0, 1].
    """
    # v_0 = -(max + min)/2, d = 1/2 + (v + v_0)/V_dc
    v0 = -0.5 * (np.maximum(np.maximum(v_a, v_b), v_c) + np.minimum(np.minimum(v_a, v_b), v_c))
    inv = 1.0 / dc_bus_voltage_V
    return (
        np.clip(0.5 + (v_a + v0) * inv, 0.0, 1.0),
        np.clip(0.5 + (v_b + v0) * inv, 0.0, 1.0),
        np.clip(0.5 + (v_c + v0) * inv, 0.0, 1.0),
    )


# ------------------------------------------------------------ current control
class FocCurrentController:
    """dq PI current controller with anti-windup and SVM, one update per PWM period (Algorithm 1).

    Per period: phase currents → Clarke → Park at the estimated angle → PI on
    ``e = i_ref - i`` → limit ``|v| <= V_lim`` (anti-windup: on the limit the
    integrator is held so that the output stays on it) → inverse Park at the
    output angle → inverse Clarke → SVM duty cycles.

    Parameters
    ----------
    proportional_gain
        K_p [V/A] (ohm).
    integral_gain
        K_i [V/(A·s)] (ohm/s).
    voltage_limit_V
        Output limit V_lim, normally V_dc/sqrt(3) [V], > 0.
    dc_bus_voltage_V
        V_dc for the duty cycles [V], > 0.

    Attributes
    ----------
    integrator
        PI integrator state x [V] (complex dq).
    active
        False after :meth:`reset`: the owner restarts the loop bumplessly (:meth:`hold`).
    voltage_limited
        Set True by :meth:`period` when the output hit the limit; the owner clears it.
    """

    def __init__(
        self, proportional_gain: float, integral_gain: float, voltage_limit_V: float, dc_bus_voltage_V: float
    ) -> None:
        for name, value in (("proportional_gain", proportional_gain), ("integral_gain", integral_gain)):
            if not math.isfinite(value):
                raise ValueError(f"{name}: must be finite, got {value!r}")
        for name, value in (("voltage_limit_V", voltage_limit_V), ("dc_bus_voltage_V", dc_bus_voltage_V)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name}: must be finite and > 0, got {value!r}")
        self.proportional_gain = float(proportional_gain)
        self.integral_gain = float(integral_gain)
        self.voltage_limit_V = float(voltage_limit_V)
        self.dc_bus_voltage_V = float(dc_bus_voltage_V)
        self._inv_V_dc = 1.0 / self.dc_bus_voltage_V
        self._h = math.nan
        self._K_i_h = 0.0
        self.reset()

    def reset(self) -> None:
        """Zero the integrator and mark the loop inactive."""
        self.integrator = 0j
        self.active = False
        self.voltage_limited = False

    def hold(self, v: complex, e: complex) -> None:
        """Set the integrator so that the output is ``v`` [V] at error ``e`` [A]: x = -v - K_p e.

        Used for the bumpless start and for the back-calculation on the voltage limit.
        """
        self.integrator = -v - self.proportional_gain * e
        self.active = True

    def set_sample_period(self, h: float) -> None:
        """PWM period the integrator advances by in :meth:`period` [s] (cached: call it freely)."""
        if h != self._h:
            self._h = h
            self._K_i_h = self.integral_gain * h

    def period(
        self, i_a: float, i_b: float, theta_hat: float, theta_out: float, i_ref: complex
    ) -> tuple[float, float, float, complex]:
        """One PWM period of the current loop.

        Parameters
        ----------
        i_a, i_b
            Measured phase currents [A].
        theta_hat
            Estimated electrical angle the currents are transformed at [rad].
        theta_out
            Electrical angle the output voltage is transformed back at (e.g. the
            mid-period estimate) [rad].
        i_ref
            Current reference i_d,ref + j i_q,ref [A].

        Returns
        -------
        tuple
            (d_a, d_b, d_c, v_ref): leg duty cycles in [0, 1] and the PI output before
            the limit, v_d,ref + j v_q,ref [V].
        """
        K_p = self.proportional_gain
        V_lim = self.voltage_limit_V
        # Clarke + Park with the estimated angle
        ch, sh = math.cos(theta_hat), math.sin(theta_hat)
        m_be = (i_a + 2.0 * i_b) / _SQRT3
        e = i_ref - complex(ch * i_a + sh * m_be, -sh * i_a + ch * m_be)
        # PI: v = -(K_p e + x); anti-windup: on |v| > V_lim hold x so that v stays on the limit
        x = self.integrator
        v_ref = -(K_p * e + x)
        v = v_ref
        mag = abs(v)
        if mag > V_lim:
            v *= V_lim / mag
            self.integrator = -v - K_p * e
            self.voltage_limited = True
        else:
            self.integrator = x + self._K_i_h * e
        # inverse Park at the output angle, inverse Clarke
        cc, sc = math.cos(theta_out), math.sin(theta_out)
        v_a = cc * v.real - sc * v.imag
        v_b = -0.5 * v_a + _C3 * (sc * v.real + cc * v.imag)
        v_c = -v_a - v_b
        # SVM: min-max zero-sequence injection, d = 1/2 + (v + v_0)/V_dc
        v0 = -0.5 * (max(v_a, v_b, v_c) + min(v_a, v_b, v_c))
        inv_V = self._inv_V_dc
        return (
            min(1.0, max(0.0, 0.5 + (v_a + v0) * inv_V)),
            min(1.0, max(0.0, 0.5 + (v_b + v0) * inv_V)),
            min(1.0, max(0.0, 0.5 + (v_c + v0) * inv_V)),
            v_ref,
        )
