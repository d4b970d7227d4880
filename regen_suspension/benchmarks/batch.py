"""Benchmarks of the array-first fast corner and the batched run loop (issue 15).

* ``plant.batch_corner``: :class:`~regen_suspension.plant.batch_corner.BatchCorner` with
  B = 10,000 lanes (prototype and design, each lane its own road-like excitation)
  against the scalar :class:`~regen_suspension.plant.corner.Corner` on the same
  excitation, in corner-steps per second on one core. Target: >= 2 million
  corner-steps/s batched.
* ``plant.batch_full_car``: :func:`~regen_suspension.plant.batch_run.run_batched` with
  1,000 full cars (four fast corners each, every car its own road seed and c_eq)
  against :func:`~regen_suspension.plant.run.run_batch` of one car, over the same
  sim time. The wall time of 60 s of sim time at 2 ms is scaled from the steps timed
  after a warm-up past the recorder's first block (the cost per step does not change
  along a run; the warm-up's one-time excess, first touches of the buffers and the
  ISO filter's design, is counted once with the set-up). Target: <= 60 s.

One core: the corner's and the vehicle's numba kernels are single-threaded (no
``parallel``); what numpy does runs under ``single_threaded_blas``. The kernels are
compiled (or loaded from numba's on-disk cache) before the timed span: the corner
benchmark's warm-up steps and the full-car run's first steps. The machine is shared,
so each side is timed a few times and the fastest run counts; the details add the main thread's CPU
time over the same spans (``time.thread_time``: what a loaded machine's wall time hides) and the load
average at the start.
"""

from __future__ import annotations

import math
import os
import time
from typing import Any

import numpy as np

from regen_suspension.benchmarks.harness import Check, Measurement, benchmark

__all__ = ["batch_corner_rate", "batch_full_car_wall"]

_DT = 0.002
_REPEATS = 2


def _excitation(k: int, phase: np.ndarray, amp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A sum of sines of 1-12 Hz (±20 mm), one phase and amplitude per lane: (x, v, a)."""
    t = (k + 0.5) * _DT
    x = np.zeros_like(phase)
    v = np.zeros_like(phase)
    a = np.zeros_like(phase)
    for a0, f in ((0.012, 1.1), (0.005, 3.7), (0.002, 11.3)):
        w = 2.0 * math.pi * f
        s, c = np.sin(w * t + phase), np.cos(w * t + phase)
        x += amp * a0 * s
        v += amp * a0 * w * c
        a -= amp * a0 * w * w * s
    return x, v, a


def _corners() -> list[Any]:
    from regen_suspension.plant.corner import Corner

    out = []
    for cal in ("prototype", "design"):
        c = Corner.from_config(cal, "fast")
        c.set_damping("constant_ceq", ceq_mA_per_rpm=6.0)
        c.command("enable")
        out.append(c)
    return out


def _batch_rate(B: int, n_steps: int) -> tuple[float, float]:
    from regen_suspension.physics._blas import single_threaded_blas
    from regen_suspension.plant.batch_corner import BatchCorner

    rng = np.random.default_rng(1)
    phase, amp = rng.uniform(0.0, 2.0 * math.pi, B), rng.uniform(0.5, 1.5, B)
    exc = [_excitation(k, phase, amp) for k in range(n_steps + 20)]
    best = best_cpu = math.inf
    with single_threaded_blas():
        for _ in range(_REPEATS):
            batch = BatchCorner.from_corners(_corners(), (np.arange(B) % 2).tolist())
            for k in range(20):  # warm-up: the first steps locate every lane's table intervals
                batch.step(exc[k][0], exc[k][1], _DT, stroke_acceleration_mps2=exc[k][2])
            t0, c0 = time.perf_counter(), time.thread_time()
            for k in range(20, n_steps + 20):
                x, v, a = exc[k]
                batch.step(x, v, _DT, stroke_acceleration_mps2=a)
            best = min(best, time.perf_counter() - t0)
            best_cpu = min(best_cpu, time.thread_time() - c0)
    return B * n_steps / best, B * n_steps / best_cpu


def _scalar_rate(n_steps: int) -> float:
    phase, amp = np.array([0.3]), np.array([1.0])
    exc = [tuple(float(e[0]) for e in _excitation(k, phase, amp)) for k in range(n_steps)]
    best = math.inf
    for _ in range(_REPEATS):
        c = _corners()[0]
        t0 = time.perf_counter()
        for x, v, a in exc:
            c.step(x, v, _DT, stroke_acceleration_mps2=a)
        best = min(best, time.perf_counter() - t0)
    return n_steps / best


@benchmark(
    "plant.batch_corner",
    description="batched fast corner, B = 10,000 lanes on one core: corner-steps/s vs the scalar corner "
    "(target >= 2e6 corner-steps/s)",
    target_ratio=None,
)
def batch_corner_rate(quick: bool) -> Measurement:
    B = 10_000
    n = 30 if quick else 150
    load = os.getloadavg()[0]
    rate, rate_cpu = _batch_rate(B, n)
    ref = _scalar_rate(2000 if quick else 10000)
    return Measurement(
        value=rate,
        reference=ref,
        unit="corner-steps/s",
        reference_name="scalar Corner.step (fast), same excitation",
        extra_checks=[Check("batched corner-steps/s (B = 10,000)", rate, ">=", 2.0e6)],
        details={"lanes": B, "steps": n, "corner_steps_per_cpu_s": rate_cpu, "load_average_1min": load},
    )


def _cars(n: int, duration_s: float) -> list[Any]:
    from regen_suspension.plant.run import RunConfig

    return [
        RunConfig(
            road_class="CD"[j % 2],
            speed_kmh=50.0 + 10.0 * (j % 4),
            duration_s=duration_s,
            seed=1 + j,
            damping={"damping.mode": "constant_ceq", "damping.ceq": 2.0 + (j % 10)},
        )
        for j in range(n)
    ]


@benchmark(
    "plant.batch_full_car",
    description="1,000 full cars (4 fast corners each) through the batched run loop: wall time of 60 s sim "
    "at 2 ms (loop cost per step measured over a shorter span, plus set-up and 60-s roads), vs run_batch "
    "of the cars one by one (target <= 60 s)",
    target_ratio=None,
)
def batch_full_car_wall(quick: bool) -> Measurement:
    from regen_suspension.physics._blas import single_threaded_blas
    from regen_suspension.plant.batch_run import run_batched
    from regen_suspension.plant.run import RoadBlocks, build_vehicle, build_vehicle_road, run_batch

    n_cars = 1000
    span = 0.2 if quick else 1.5
    # steps before the loop is timed: past the recorder's first block of 256 steps (its buffers'
    # first touch, page by page, and the ISO 2631 filter's design are one-time costs: they go to
    # the set-up below, the excess of those steps over the timed per-step cost)
    warm = 10 if quick else 270

    def timed_run(cfgs: list[Any]) -> tuple[float, float, int, float]:
        """(set-up s: until the first step plus the warm-up's one-time excess, loop s per step after
        the warm-up, steps timed, main-thread CPU s per step over the same steps)."""
        marks: dict[str, float] = {}
        t0 = time.perf_counter()

        def on_step(st: Any) -> None:
            if st.k == 0:
                marks["first"] = time.perf_counter()
            if st.k == warm:
                marks["warm"] = time.perf_counter()
                marks["warm_cpu"] = time.thread_time()
            marks["last"] = time.perf_counter()
            marks["last_cpu"] = time.thread_time()
            marks["k"] = st.k

        run_batched(cfgs, on_step=on_step)
        n = int(marks["k"]) - warm
        per_step = (marks["last"] - marks["warm"]) / n
        excess = max(0.0, (marks["warm"] - marks["first"]) - warm * per_step)
        return marks["first"] - t0 + excess, per_step, n, (marks["last_cpu"] - marks["warm_cpu"]) / n

    def best_of(f: Any) -> float:
        best = math.inf
        for _ in range(_REPEATS):
            t0 = time.perf_counter()
            f()
            best = min(best, time.perf_counter() - t0)
        return best

    load = os.getloadavg()[0]
    with single_threaded_blas():
        runs = [timed_run(_cars(n_cars, span)) for _ in range(_REPEATS)]
        setup_short = min(r[0] for r in runs)
        per_step = min(r[1] for r in runs)
        cpu_per_step = min(r[3] for r in runs)
        steps = runs[0][2]
        # the roads of a 60-s run: their set-up, and the wheel-height blocks (RoadBlocks.BLOCK + 1 steps
        # each) after the first one, which the timed span does not reach: read in order on new roads
        # (a road's stream caches what it generated: a second read of the same block is nearly free)
        veh = build_vehicle(_cars(1, 60.0)[0])
        road60 = best_of(lambda: [build_vehicle_road(c, veh) for c in _cars(5, 60.0)]) / 5
        road_short = best_of(lambda: [build_vehicle_road(c, veh) for c in _cars(5, span)]) / 5
        n60 = round(60.0 / _DT)
        extra_blocks = -(-(n60 + 1) // (RoadBlocks.BLOCK + 1)) - 1

        def later_blocks() -> float:
            """Seconds per car of the blocks after the first of a 60-s road."""
            rbs = [RoadBlocks(build_vehicle_road(c, veh)) for c in _cars(5, 60.0)]
            for rb in rbs:
                rb[0]  # the first block is in the measured set-up
            t0 = time.perf_counter()
            for rb in rbs:
                for b in range(1, extra_blocks + 1):
                    rb[b * (RoadBlocks.BLOCK + 1)]
            return (time.perf_counter() - t0) / 5

        blocks = min(later_blocks() for _ in range(_REPEATS))
        setup = setup_short + n_cars * (road60 - road_short + blocks)
        wall = setup + n60 * per_step
        one = best_of(lambda: run_batch(_cars(1, span)[0]))
    ref = one / span * 60.0 * n_cars
    return Measurement(
        value=wall,
        reference=ref,
        unit="s wall for 60 s sim",
        reference_name="run_batch of the cars one after another (per sim second, scaled)",
        higher_is_better=False,
        extra_checks=[Check("1,000 full cars, 60 s sim at 2 ms (estimated)", wall, "<=", 60.0)],
        details={
            "cars": n_cars,
            "loop_s_per_step": per_step,
            "loop_cpu_s_per_step": cpu_per_step,
            "load_average_1min": load,
            "steps_timed": steps,
            "loop_s_for_60s": n60 * per_step,
            "setup_s_incl_60s_roads": setup,
            "road_60s_per_car_s": road60,
            "road_later_blocks_per_car_s": blocks,
            "road_blocks_after_the_first": extra_blocks,
            "measured_span_s": span,
        },
    )
