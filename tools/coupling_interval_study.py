"""Research study (not product code): a coupling interval of n physics steps between vehicle and corners.

What docs/performance.md ("The next lever, validated in session 10") reports, reproducible:

    .venv/bin/python tools/coupling_interval_study.py            # quarter car (≈ 1 min)
    .venv/bin/python tools/coupling_interval_study.py --full     # full car (≈ 10 min, one core)

The loop is the one of ``test/unit/plant/test_coupling.py`` (ISO C at 35 km/h, seed 1, prototype,
fast corner, c_eq 5 mA/rpm, 10 s), with the exchange every n steps of 2 ms. Per exchange at step k
each corner gets (x_k, v_k, a_k), as the lockstep excitation carries them:

1. it closes the previous interval: restores the snapshot taken at its start and re-integrates its
   n substeps along the realised motion (``--path cubic``: the Hermite cubic through (x, v) at the
   two exchanges, all a corner on the graph knows; ``--path true``: the vehicle's own per-step
   strokes), and keeps the interval's impulse defect (re-integrated force minus applied force) for
   the next reply, as :class:`~regen_suspension.plant.corner.CouplingCorrector` does per step;
2. it integrates the n substeps with v(t) = v_k + a_k·(t − t_k) from a new snapshot and replies,
   either per substep (``per-substep``: F̄_m and s_m of each substep) or once (``mean``: the
   interval's mean F̄ and s on every step);
3. the vehicle takes each step m with F̄_m + s_m·(v̄ − v̄_m,pred).

Printed per case, worst corner, against the 0.25 ms run of today's coupling (n = 1): the corners'
mechanical input against the vehicle's damper work, P_dc, P_d, ISO 2631 a_w and road holding.
Validation only: nothing here is fitted, and the product keeps n = 1.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import test.unit.plant.test_coupling as tc
from regen_suspension.physics.metrics import road_holding, road_holding_rms, weighted_rms
from regen_suspension.physics.vehicle import load_full_car, load_quarter_car
from regen_suspension.plant.corner import _restore_snapshot, _take_snapshot
from test.unit.plant.test_coupling import Run, _masses, _road, _run


def _hermite(x0: float, v0: float, x1: float, v1: float, T: float, t: float) -> float:
    """The cubic through (0, x0) and (T, x1) with slopes v0 and v1, at t."""
    s = t / T
    return (
        (2 * s**3 - 3 * s**2 + 1) * x0
        + (s**3 - 2 * s**2 + s) * T * v0
        + (-2 * s**3 + 3 * s**2) * x1
        + (s**3 - s**2) * T * v1
    )


def run_interval(dt: float, duration_s: float, n: int, reply: str, path: str, full: bool) -> Run:
    """The coupled run with an exchange every ``n`` steps (see the module docstring)."""
    vehicle = load_full_car() if full else load_quarter_car("front")
    road = _road(dt, duration_s, full)
    m = vehicle.n_corners
    corners = [tc._corner() for _ in range(m)]
    for c in corners:
        c.enable_correction()
    vehicle.discrete(dt)
    state = vehicle.initial_state(road[0])
    n_steps = road.shape[0] - 1
    n_steps -= n_steps % n
    a_body, z_hub = np.empty((n_steps, m)), np.empty((n_steps, m))
    e_dc, e_d, w_vehicle = np.zeros(m), np.zeros(m), np.zeros(m)
    snaps: list[Any] = [None] * m
    prev: tuple[Any, ...] | None = None
    eps = np.zeros(m)  # the interval's impulse defect [N·s], added to the next interval's first step
    T = n * dt
    for k0 in range(0, n_steps, n):
        exc = vehicle.corner_kinematics(state, road[k0])
        xk, vk = exc.stroke_m.copy(), exc.stroke_velocity_mps.copy()
        ak = exc.body_accel_mps2 - exc.hub_accel_mps2
        if prev is not None:  # 1. close the previous interval
            px0, pv0, pxs, p_applied, p_vstart = prev
            for i, c in enumerate(corners):
                _restore_snapshot(snaps[i])
                if path == "true":
                    xs = [*pxs[:, i].tolist(), float(xk[i])]
                else:
                    xs = [_hermite(px0[i], pv0[i], xk[i], vk[i], T, j * dt) for j in range(n + 1)]
                impulse = 0.0
                for j in range(n):
                    out = c._advance(xs[j], (xs[j + 1] - xs[j]) / dt, dt, None, None, p_vstart[j, i])
                    e_dc[i] += out.power_dc * dt
                    e_d[i] += out.power_damper * dt
                    impulse += (out.force_mean - p_applied[j][i]) * dt
                eps[i] = impulse
        # 2. the predicted interval
        f_rep, s_rep = np.empty((n, m)), np.empty((n, m))
        v_pred, v_start = np.empty((n, m)), np.empty((n, m))
        for i, c in enumerate(corners):
            snaps[i] = _take_snapshot(c._stateful, c._snap_plan)
            for j in range(n):
                t = j * dt
                vs = vk[i] + ak[i] * t
                vbar = vs + 0.5 * ak[i] * dt
                out = c._advance(xk[i] + vk[i] * t + 0.5 * ak[i] * t * t, vbar, dt, None, None, vs)
                f_rep[j, i], s_rep[j, i] = out.force_mean, out.force_slope
                v_pred[j, i], v_start[j, i] = vbar, vs
        if reply == "mean":
            f_rep[:], s_rep[:] = f_rep.mean(axis=0), s_rep.mean(axis=0)
        carried = eps.copy()
        f_rep[0] += carried / dt
        eps[:] = 0.0
        # 3. the vehicle's n steps
        xs_true, applied = np.empty((n, m)), []
        for j in range(n):
            k = k0 + j
            e = vehicle.corner_kinematics(state, road[k])
            x, v = e.stroke_m, e.stroke_velocity_mps
            xs_true[j] = x
            # F̄_m + s_m·(v̄ − v̄_m,pred), in the vehicle's form F + s·(v̄ − v) with its own v
            force = f_rep[j] + s_rep[j] * (v - v_pred[j])
            new = vehicle.advance(state, road[k], road[k + 1], force, s_rep[j], dt)
            d_stroke = new.x[: vehicle.n_dof] @ vehicle.stroke_map.T - x
            f_applied = force + s_rep[j] * (d_stroke / dt - v)
            w_vehicle += f_applied * d_stroke
            applied.append(f_applied - (carried / dt if j == 0 else 0.0))  # the carried defect is not this interval's
            a_body[k], z_hub[k] = e.body_accel_mps2, e.z_hub_m
            state = new
        prev = (xk, vk, xs_true, applied, v_start)
    m_s, m_u = _masses(vehicle, full)
    rh = road_holding_rms(road_holding(z_hub, road[:n_steps], vehicle.k_u, m_s, m_u), axis=0)
    t_run = (n_steps - n) * dt  # the last interval stays uncorrected and unbooked
    return Run(
        p_dc=e_dc / t_run,
        p_d=e_d / t_run,
        a_w=np.asarray(weighted_rms(a_body, 1.0 / dt, axis=0)),
        rh=np.asarray(rh),
        e_corner=np.array([c.e_mech for c in corners]),
        w_vehicle=w_vehicle,
        residual=np.zeros(m),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="the full car (default: the front quarter car)")
    ap.add_argument("--duration", type=float, default=10.0, metavar="S", help="sim time [s] (default 10)")
    ap.add_argument(
        "--ceq", type=float, default=5.0, metavar="MA_PER_RPM", help="c_eq of every corner [mA/rpm] (default 5)"
    )
    ap.add_argument("--intervals", default="1,2,3,4", metavar="N,N", help="coupling intervals to run (default 1,2,3,4)")
    args = ap.parse_args()
    ceq = float(args.ceq)
    base_corner = tc._corner
    tc._corner = lambda ceq_mA_per_rpm=ceq: base_corner(ceq_mA_per_rpm)  # the reference runs use it too
    ref = _run(0.00025, args.duration, full=args.full)

    def worst(r: Run) -> str:
        def w(a: np.ndarray) -> float:
            return float(a[np.argmax(np.abs(a))])

        rel = lambda a, b: 100.0 * (a / b - 1.0)  # noqa: E731
        return (
            f"input vs work {w(rel(r.e_corner, r.w_vehicle)):+.3f} %  P_dc {w(rel(r.p_dc, ref.p_dc)):+.2f} %  "
            f"P_d {w(rel(r.p_d, ref.p_d)):+.2f} %  a_w {w(rel(r.a_w, ref.a_w)):+.2f} %  RH {w(rel(r.rh, ref.rh)):+.2f} %"
        )

    print(f"{'today, n = 1':32s} {worst(_run(0.002, args.duration, full=args.full))}", flush=True)
    for n in (int(x) for x in args.intervals.split(",")):
        for reply in ("per-substep", "mean"):
            for path in ("cubic", "true"):
                try:
                    r = run_interval(0.002, args.duration, n, reply, path, args.full)
                    print(f"{f'n = {n}, {reply}, {path}':32s} {worst(r)}", flush=True)
                except (ArithmeticError, ValueError) as exc:  # an unstable interval
                    print(f"{f'n = {n}, {reply}, {path}':32s} unstable: {type(exc).__name__}: {exc}", flush=True)


if __name__ == "__main__":
    main()
