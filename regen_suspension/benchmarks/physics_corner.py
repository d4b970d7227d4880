"""Benchmarks of one corner: fast and detailed steppers against ``solve_ivp`` of the same corner.

Each runs the same road-like excitation (a sum of sines of 1–12 Hz, ±20 mm) on
the corner stepped at 500 Hz and, in the same run, the same corner's rotor ODE
(quasi-static hydraulics, the drive's torque as a function of speed) integrated
by ``scipy.integrate.solve_ivp`` (LSODA) over the same span. The targets are
absolute real-time factors: fast ≥ 50×, detailed ≥ 1×. The machine is shared (other
test runs on the same 2 cores), so each side is timed ``_REPEATS`` times on a fresh
corner and the fastest run counts (the least-disturbed one).
"""

from __future__ import annotations

import math
import time

from regen_suspension.benchmarks.harness import Check, Measurement, benchmark

__all__ = ["corner_detailed_realtime", "corner_fast_realtime"]

_DT = 0.002
_REPEATS = 3


def _excitation(t: float) -> tuple[float, float]:
    x = v = 0.0
    for a, f in ((0.012, 1.1), (0.005, 3.7), (0.002, 11.3)):
        w = 2 * math.pi * f
        x += a * math.sin(w * t)
        v += a * w * math.cos(w * t)
    return x, v


def _run_corner(fidelity: str, sim_s: float) -> float:
    from regen_suspension.plant.corner import Corner

    n = round(sim_s / _DT)
    exc = [_excitation((k + 0.5) * _DT) for k in range(n)]
    best = math.inf
    for _ in range(_REPEATS):
        c = Corner.from_config("prototype", fidelity)
        c.command("enable")
        c.set_damping("constant_ceq", ceq_mA_per_rpm=2.0)
        t0 = time.perf_counter()
        for x, v in exc:
            c.step(x, v, _DT)
        best = min(best, time.perf_counter() - t0)
    return sim_s / best


def _run_ivp(sim_s: float) -> float:
    from scipy.integrate import solve_ivp

    from regen_suspension.plant.corner import Corner

    c = Corner.from_config("prototype", "fast")
    c.command("enable")
    c.set_damping("constant_ceq", ceq_mA_per_rpm=2.0)
    V_g, J, A = c.V_g, c.J, c.A_r
    node = c.circuit.node_pressure
    tl = c.circuit.pump.torque_loss
    drive = c.drive

    def rhs(t: float, y: list[float]) -> list[float]:
        _, v = _excitation(t)
        w = max(y[0], 0.0)
        dp = node(A * abs(v) - V_g * w)[0]
        t_m = drive.step(w, 1e-4, True).torque_Nm
        return [(V_g * dp - t_m - tl(w)[0]) / J]

    best = math.inf
    for _ in range(_REPEATS):
        drive.reset()
        t0 = time.perf_counter()
        solve_ivp(rhs, (0.0, sim_s), [0.0], method="LSODA", max_step=_DT, rtol=1e-4, atol=1e-2)
        best = min(best, time.perf_counter() - t0)
    return sim_s / best


def _corner_measurement(fidelity: str, sim_s: float, ivp_max_s: float, min_realtime: float) -> Measurement:
    """Real-time factor of one corner of ``fidelity`` over ``sim_s`` against ``solve_ivp`` (LSODA)."""
    rt = _run_corner(fidelity, sim_s)
    ref = _run_ivp(min(sim_s, ivp_max_s))
    return Measurement(
        value=rt,
        reference=ref,
        unit="x real time",
        reference_name="solve_ivp (LSODA)",
        extra_checks=[Check(f"{fidelity} real-time factor", rt, ">=", min_realtime)],
    )


@benchmark(
    "physics.corner_fast",
    description="one corner, fast mode at 500 Hz: real-time factor vs solve_ivp of the same corner's rotor ODE",
    target_ratio=None,
)
def corner_fast_realtime(quick: bool) -> Measurement:
    return _corner_measurement("fast", 2.0 if quick else 10.0, 2.0, 50.0)


@benchmark(
    "physics.corner_detailed",
    description="one corner, detailed mode (40 kHz FOC, compressible chamber): real-time factor vs solve_ivp",
    target_ratio=None,
)
def corner_detailed_realtime(quick: bool) -> Measurement:
    return _corner_measurement("detailed", 0.2 if quick else 1.0, 1.0, 1.0)
