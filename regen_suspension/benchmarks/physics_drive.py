"""Benchmarks of the corner drive (machine + FOC) alone, next to scipy's solve_ivp.

The reference integrates the same continuous model — dq machine (Eq. 5.19) with
the PI current loop and the 50 Hz speed filter, 5 states — with
``scipy.integrate.solve_ivp`` (RK45, rtol 1e-6) over the same 500 Hz macro steps
at the same varying speed. The candidate is the fast drive (``make_drive(params, "fast")``);
the detailed 40 kHz loop is timed too and checked against real time.
"""

from __future__ import annotations

import math
from typing import Any

from regen_suspension.benchmarks.harness import Check, Measurement, benchmark, timed_rate

__all__ = ["drive_detailed", "drive_fast"]

_DT = 0.002  # corner macro step, 500 Hz


def _profile(k: int) -> float:
    """Rotor speed of macro step ``k``: 450 ± 300 rad/s at 4 Hz [rad/s]."""
    t = (k + 0.5) * _DT
    return 450.0 + 300.0 * math.sin(2.0 * math.pi * 4.0 * t)


def _solve_ivp_rate(seconds: float) -> float:
    """Macro steps per second of the solve_ivp reference over about ``seconds`` [1/s]."""
    import numpy as np
    from scipy.integrate import solve_ivp

    from regen_suspension.physics.machine import load_machine_params

    p = load_machine_params("prototype")
    K_p, K_i = p.current_loop_gains
    L, R_t, K_e, pp = (
        p.inductance_H,
        p.phase_resistance_ohm + p.conduction_resistance_ohm,
        p.back_emf_constant_Vs_per_rad,
        p.pole_pairs,
    )
    k_ref = 4.0e-3 * 60.0 / (2.0 * math.pi)
    tau_f = 1.0 / (2.0 * math.pi * p.speed_filter_cutoff_Hz)

    def rhs(_t: float, y: np.ndarray, w: float) -> list[float]:
        i_d, i_q, x_d, x_q, w_f = y
        e_d, e_q = -i_d, k_ref * w_f - i_q
        v_d, v_q = -(K_p * e_d + x_d), -(K_p * e_q + x_q)
        w_e = pp * w
        return [
            (-R_t * i_d + w_e * L * i_q - v_d) / L,
            (K_e * w - R_t * i_q - w_e * L * i_d - v_q) / L,
            K_i * e_d,
            K_i * e_q,
            (w - w_f) / tau_f,
        ]

    state: dict[str, Any] = {"y": np.zeros(5), "k": 0}

    def work() -> int:
        n = 20
        for _ in range(n):
            w = _profile(state["k"])
            sol = solve_ivp(rhs, (0.0, _DT), state["y"], args=(w,), rtol=1e-6, atol=1e-9)
            state["y"] = sol.y[:, -1]
            state["k"] += 1
        return n

    return timed_rate(work, seconds)


def _drive_rate(fidelity: str, seconds: float) -> float:
    """Macro steps per second of the drive of ``fidelity`` over about ``seconds`` [1/s]."""
    from regen_suspension.control.laws import DampingCommand
    from regen_suspension.physics.machine import load_machine_params
    from regen_suspension.plant.drive import make_drive

    d = make_drive(load_machine_params("prototype"), fidelity)
    d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=4.0))
    state = {"k": 0}
    n = 500 if fidelity == "fast" else 10

    def work() -> int:
        k0 = state["k"]
        for k in range(k0, k0 + n):
            d.step(_profile(k), _DT)
        state["k"] = k0 + n
        return n

    return timed_rate(work, seconds)


def _drive_measurement(fidelity: str, quick: bool, reference_name: str, min_realtime: float) -> Measurement:
    """Steps/s of ``Drive(fidelity)`` at 500 Hz against ``solve_ivp``, with a real-time-factor check."""
    seconds = 0.3 if quick else 1.5
    rate = _drive_rate(fidelity, seconds)
    ref = _solve_ivp_rate(seconds)
    realtime = rate * _DT
    return Measurement(
        value=rate,
        reference=ref,
        unit="steps/s",
        reference_name=reference_name,
        extra_checks=[Check(f"{fidelity} drive real-time factor", realtime, ">=", min_realtime)],
        details={"realtime_factor": realtime, "us_per_step": 1e6 / rate},
    )


@benchmark(
    "physics.drive_fast",
    description="Drive(fast) 500 Hz steps/s vs solve_ivp on the same dq + PI model",
    target_ratio=20.0,
)
def drive_fast(quick: bool) -> Measurement:
    # the corner needs >= 50x real time including hydraulics: leave it most of the budget
    return _drive_measurement("fast", quick, "solve_ivp RK45 (5 states)", 150.0)


@benchmark(
    "physics.drive_detailed",
    description="Drive(detailed, 40 kHz FOC + Hall) 500 Hz steps/s vs solve_ivp on the averaged model",
    target_ratio=0.5,
)
def drive_detailed(quick: bool) -> Measurement:
    return _drive_measurement("detailed", quick, "solve_ivp RK45 (5 states, averaged)", 2.0)
