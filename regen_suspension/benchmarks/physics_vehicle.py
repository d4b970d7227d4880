"""Benchmarks of the vehicle stepper (Physics I) against ``scipy.integrate.solve_ivp``.

The reference integrates the *same model* (springs, masses, tyres that lift off,
damper through the damper protocol, road linear between samples) with RK45 at
``rtol = 1e-6`` in the same run. Accuracy of both is measured against a tight
reference (DOP853 per step, ``rtol = 1e-12``) over the first seconds, so the
speed-up is quoted at equal or better accuracy.

- ``physics.vehicle_quarter_car``: one quarter car, steps/s, vs RK45 (informative).
- ``physics.vehicle_full_car``: full car, 1,000 variants batched (vehicle-steps/s)
  vs RK45 one variant at a time; target ≥ 100×. The single-vehicle speed-up is in
  the details.
- ``physics.vehicle_quarter_car_batched``: 10,000 quarter-car variants at once;
  target ≥ 10 million steps/s (reference: one vehicle stepped alone). The full-car
  rate for 10,000 variants is in the details.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from regen_suspension.benchmarks.harness import Check, Measurement, benchmark

__all__ = ["full_car", "quarter_car", "quarter_car_batched"]

DT = 0.002
C_DAMP = 1500.0


def _road(n_corners: int, n_steps: int, seed: int = 1) -> NDArray[np.float64]:
    from regen_suspension.physics.road import VehicleRoad

    vr = VehicleRoad.iso("C", 35 / 3.6, n_steps * DT + 1.0, seed, dt_s=DT)
    h = vr.heights(n_steps)
    return h[:, :1] if n_corners == 1 else h


def _rhs_factory(veh: Any, damper: Any, r: NDArray[np.float64]) -> Any:
    nd = veh.n_dof
    G, H = veh.stroke_map, veh.hub_map
    Minv = 1.0 / veh.mass
    K_s = veh.K_spring
    n = r.shape[0] - 1

    def rhs(t: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
        k = min(int(t / DT), n - 1)
        f = t / DT - k
        road = r[k] + (r[k + 1] - r[k]) * f
        q, qd = x[:nd], x[nd:]
        F, _ = damper.step(G @ q, G @ qd, DT)
        tyre = veh.k_u * np.maximum(veh.delta0 + road - H @ q, 0.0) - veh.k_u * veh.delta0
        qdd = Minv * (-K_s @ q - G.T @ F + H.T @ tyre)
        return np.concatenate([qd, qdd])

    return rhs


def _tight_reference(veh: Any, r: NDArray[np.float64], x0: NDArray[np.float64]) -> NDArray[np.float64]:
    from scipy.integrate import solve_ivp

    A, B_r, _, _ = veh.continuous(damping=C_DAMP)
    xs = [x0]
    x = x0
    for k in range(r.shape[0] - 1):
        r0, r1 = r[k], r[k + 1]

        def f(t: float, y: NDArray[np.float64], r0: Any = r0, r1: Any = r1, t0: float = k * DT) -> Any:
            return A @ y + B_r @ (r0 + (r1 - r0) * (t - t0) / DT)

        x = solve_ivp(f, (k * DT, (k + 1) * DT), x, method="DOP853", rtol=1e-12, atol=1e-15).y[:, -1]
        xs.append(x)
    return np.array(xs)


def _compare(veh: Any, quick: bool) -> dict[str, float]:
    """Rates and errors of our stepper and of RK45 on one vehicle."""
    from scipy.integrate import solve_ivp

    from regen_suspension.physics.vehicle import LinearDamper, simulate

    damper = LinearDamper(C_DAMP)
    T = 2.0 if quick else 6.0
    n = round(T / DT)
    r = _road(veh.n_corners, n)
    x0 = veh.initial_state(r[0]).x
    simulate(veh, damper, r[:3], DT, record=())  # discretise once (parameters fixed)

    t0 = time.perf_counter()
    ours = []
    state = veh.initial_state(r[0])
    for k in range(n):  # the lockstep calls, as simulate does, keeping the states for the error
        exc = veh.corner_kinematics(state, r[k])
        F, s = damper.step(exc.stroke_m, exc.stroke_velocity_mps, DT)
        state = veh.advance(state, r[k], r[k + 1], F, s, DT)
        ours.append(state.x)
    t_ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    simulate(veh, damper, r, DT, record=())
    t_sim = time.perf_counter() - t0

    rhs = _rhs_factory(veh, damper, r)
    t_eval = np.arange(n + 1) * DT
    t0 = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, n * DT), x0, method="RK45", rtol=1e-6, t_eval=t_eval)
    t_ivp = time.perf_counter() - t0

    m = min(n, 250 if quick else 1000)
    ref = _tight_reference(veh, r[: m + 1], x0)
    scale = np.abs(ref).max()
    err_ours = float(np.abs(np.array(ours[:m]) - ref[1:]).max() / scale)
    err_ivp = float(np.abs(sol.y[:, 1 : m + 1].T - ref[1:]).max() / scale)
    return {
        "steps_per_s_ours": n / min(t_sim, t_ours),
        "steps_per_s_rk45": n / t_ivp,
        "rk45_nfev": float(sol.nfev),
        "rel_error_ours": err_ours,
        "rel_error_rk45": err_ivp,
        "simulated_s": T,
    }


def _batched_rate(veh: Any, n_variants: int, n_steps: int) -> float:
    from regen_suspension.physics.vehicle import LinearDamper, simulate

    r = _road(veh.n_corners, n_steps)
    rb = np.ascontiguousarray(np.broadcast_to(r[:, None, :], (r.shape[0], n_variants, veh.n_corners)))
    damper = LinearDamper(C_DAMP)
    simulate(veh, damper, rb[:3], DT, record=())
    t0 = time.perf_counter()
    simulate(veh, damper, rb, DT, record=())
    return n_variants * n_steps / (time.perf_counter() - t0)


@benchmark(
    "physics.vehicle_quarter_car",
    description="quarter car, linear damper, one vehicle: steps/s vs solve_ivp RK45 (rtol 1e-6), same model",
)
def quarter_car(quick: bool) -> Measurement:
    from regen_suspension.physics.vehicle import load_quarter_car

    res = _compare(load_quarter_car("front"), quick)
    return Measurement(
        value=res["steps_per_s_ours"],
        reference=res["steps_per_s_rk45"],
        unit="steps/s",
        reference_name="solve_ivp RK45 rtol 1e-6",
        extra_checks=[Check("relative error ours / RK45", res["rel_error_ours"] / res["rel_error_rk45"], "<=", 1.0)],
        details=res,
    )


@benchmark(
    "physics.vehicle_full_car",
    description="full car, linear damper, 1000 variants batched: vehicle-steps/s vs solve_ivp RK45 one variant",
    target_ratio=100.0,
)
def full_car(quick: bool) -> Measurement:
    from regen_suspension.physics.vehicle import load_full_car

    veh = load_full_car()
    res = _compare(veh, quick)
    rate = _batched_rate(veh, 1000, 100 if quick else 500)
    res["single_vehicle_ratio"] = res["steps_per_s_ours"] / res["steps_per_s_rk45"]
    res["batched_variants"] = 1000
    return Measurement(
        value=rate,
        reference=res["steps_per_s_rk45"],
        unit="steps/s",
        reference_name="solve_ivp RK45 rtol 1e-6, one variant",
        extra_checks=[Check("relative error ours / RK45", res["rel_error_ours"] / res["rel_error_rk45"], "<=", 1.0)],
        details=res,
    )


@benchmark(
    "physics.vehicle_quarter_car_batched",
    description="10,000 quarter-car variants stepped together: steps/s (target >= 1e7) vs one vehicle alone",
)
def quarter_car_batched(quick: bool) -> Measurement:
    from regen_suspension.physics.vehicle import LinearDamper, load_full_car, load_quarter_car, simulate

    veh = load_quarter_car("front")
    n_steps = 200 if quick else 1000
    rate = _batched_rate(veh, 10_000, n_steps)
    r = _road(1, 2000)
    simulate(veh, LinearDamper(C_DAMP), r[:3], DT, record=())
    t0 = time.perf_counter()
    simulate(veh, LinearDamper(C_DAMP), r, DT, record=())
    single = 2000 / (time.perf_counter() - t0)
    full_rate = _batched_rate(load_full_car(), 10_000, 20 if quick else 100)
    return Measurement(
        value=rate,
        reference=single,
        unit="steps/s",
        reference_name="one quarter car alone",
        extra_checks=[Check("quarter-car steps/s, 10k variants", rate, ">=", 1e7)],
        details={"full_car_steps_per_s_10k_variants": full_rate, "variants": 10_000},
    )
