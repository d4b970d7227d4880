"""Benchmark of ``study sweep`` on Dask: 2 workers against 1 worker on the same sweep, per-chunk overhead.

``sweep.dask_scaling`` runs one sweep (front quarter car, ``constant_ceq`` over c_eq
and road seeds, short runs) through :func:`~regen_suspension.studies.sweep.run_sweep`
on a LocalCluster of 1 worker process and on one of 2, each warmed up first (every
worker has imported the plant and run one variant, so start-up is not counted).
Throughput is simulated seconds per wall second of the whole sweep, writing of the
chunk files included. Target: 2 workers >= 1.7x one worker on a 2-core machine.

The per-chunk overhead is the 1-worker wall time minus the variants' own compute
time (their ``wall_time_s``), per chunk: scheduling, moving the chunk and its rows,
writing the Parquet file. From it and the measured cost of a full-car variant in a
chunk of 16 through the batched run loop (and, for comparison, on its own with the
scalar corners) the details give the expected wall time of a 100,000-variant full-car
sweep on 64 cores (:func:`projected_wall_s`).
"""

from __future__ import annotations

import tempfile
import time
from typing import Any

from regen_suspension.benchmarks.harness import Check, Measurement, benchmark

__all__ = ["dask_scaling", "projected_wall_s", "worker_memory"]

_REPEATS = 2


def projected_wall_s(n_variants: int, cores: int, variant_s: float, overhead_s: float, chunk: int, eff: float) -> float:
    """Wall time [s] of ``n_variants`` on ``cores`` single-threaded workers.

    Each variant costs ``variant_s`` of compute, each chunk of ``chunk`` variants
    ``overhead_s`` more; ``eff`` is the parallel efficiency per worker (measured:
    2-worker ratio / 2).
    """
    n_chunks = -(-n_variants // chunk)
    work = n_variants * variant_s + n_chunks * overhead_s
    return work / (cores * eff)


def _spec(quick: bool) -> Any:
    from regen_suspension.studies.sweep_spec import parse_spec

    return parse_spec(
        {
            "model": "quarter",
            "duration_s": 3.0,
            "settle_s": 0.5,
            "law": "constant_ceq",
            "calibration": "prototype",
            "factors": {
                "ceq_mA_per_rpm": [2.0, 5.0, 10.0, 20.0],
                "seed": [1, 2] if quick else [1, 2, 3, 4, 5, 6, 7, 8],
            },
        }
    )


def _warm(client: Any) -> None:
    from regen_suspension.studies.sweep_run import run_variant

    settings = {"model": "quarter", "corner": "front", "settle_s": 0.1, "dt_s": 0.002, "fidelity": "fast"}
    values = {"calibration": "prototype", "law": "constant_ceq:5", "road_class": "C", "speed_kmh": 35.0}
    values |= {"seed": 1, "duration_s": 0.3, "power_stage": "inverter"}
    client.run(run_variant, settings, values)  # on every worker


def _cluster(workers: int) -> tuple[Any, Any]:
    import logging

    from distributed import Client, LocalCluster

    logging.getLogger("distributed").setLevel(logging.ERROR)
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        host="127.0.0.1",
        silence_logs=logging.ERROR,
    )
    client = Client(cluster)
    _warm(client)
    return cluster, client


def _timed(spec: Any, client: Any, chunk: int) -> tuple[float, list[dict[str, Any]]]:
    from regen_suspension.studies.sweep import read_results, run_sweep

    with tempfile.TemporaryDirectory(prefix="sweep-bench-") as tmp:
        t0 = time.perf_counter()
        res = run_sweep(spec, tmp, chunk=chunk, client=client)
        wall = time.perf_counter() - t0
        return wall, read_results(res.results_path)


def _full_car_variant_s(batch: int = 1) -> float:
    """Compute time of one full-car variant of 10 s (measured on 2 s, in this process) [s].

    ``batch`` > 1: the variant's share of a chunk of ``batch`` variants through the batched
    run loop (what ``run_chunk`` does with the fast corner); 1: one variant on its own
    with the scalar corner units (:func:`run_variant`).
    """
    from regen_suspension.studies.sweep_run import run_variant, run_variants_batched

    settings = {"model": "full", "corner": "all", "settle_s": 0.5, "dt_s": 0.002, "fidelity": "fast"}
    values = {"calibration": "prototype", "law": "constant_ceq:5", "road_class": "C", "speed_kmh": 35.0}
    values |= {"seed": 1, "duration_s": 2.0, "power_stage": "inverter"}
    run_variant(settings, {**values, "duration_s": 0.2})  # imports and config caches
    if batch > 1:
        t0 = time.perf_counter()
        run_variants_batched(settings, [{**values, "seed": 1 + j} for j in range(batch)])
        return (time.perf_counter() - t0) / batch * 10.0 / 2.0
    row = run_variant(settings, values)
    return float(row["wall_time_s"]) * 10.0 / 2.0


@benchmark(
    "sweep.dask_scaling",
    description="study sweep on a Dask LocalCluster: throughput (sim s per wall s) of 2 workers vs 1 worker on the "
    "same sweep (target ratio >= 1.7 on 2 cores); per-chunk overhead and a 100,000-variant projection in details",
    target_ratio=1.7,
)
def dask_scaling(quick: bool) -> Measurement:
    spec = _spec(quick)
    chunk = 2
    sim = spec.sim_seconds()
    # both clusters up and warm; the runs alternate and the fastest of each counts (a shared machine)
    c1, k1 = _cluster(1)
    c2, k2 = _cluster(2)
    wall1 = wall2 = float("inf")
    compute = 0.0
    try:
        for _ in range(_REPEATS):
            w, rows1 = _timed(spec, k1, chunk)
            if w < wall1:
                wall1, compute = w, sum(float(r["wall_time_s"]) for r in rows1)
            wall2 = min(wall2, _timed(spec, k2, chunk)[0])
    finally:
        for k, c in ((k1, c1), (k2, c2)):
            k.close()
            c.close()
    n_chunks = -(-len(spec.variants) // chunk)
    overhead = max(wall1 - compute, 0.0) / n_chunks
    ratio = wall1 / wall2
    full_scalar_s = _full_car_variant_s()
    full_s = _full_car_variant_s(16)  # a chunk of 16 through the batched run loop
    eff = min(ratio / 2.0, 1.0)
    proj = projected_wall_s(100_000, 64, full_s, overhead, 16, eff)
    return Measurement(
        value=sim / wall2,
        reference=sim / wall1,
        unit="sim s / wall s",
        reference_name="the same sweep on a 1-worker LocalCluster",
        extra_checks=[Check("per-chunk overhead [s]", overhead, "<=", 0.5)],
        details={
            "variants": len(spec.variants),
            "chunk": chunk,
            "sim_s": sim,
            "wall_1_worker_s": wall1,
            "wall_2_workers_s": wall2,
            "variant_compute_s_mean": compute / len(spec.variants),
            "per_chunk_overhead_s": overhead,
            "full_car_10s_variant_s": full_s,
            "full_car_10s_variant_scalar_s": full_scalar_s,
            "parallel_efficiency": eff,
            "projected_100k_full_car_10s_64_cores_chunk16_h": proj / 3600.0,
        },
    )


_MEMORY_CHILD = r"""
import json, resource, sys, tempfile
from regen_suspension.studies.sweep import run_sweep
from regen_suspension.studies.sweep_spec import parse_spec

n_chunks, chunk, duration = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
spec = parse_spec({
    "model": "full", "duration_s": duration, "settle_s": 0.5, "calibration": "prototype",
    "factors": {"law": ["constant_ceq:5"], "seed": list(range(1, n_chunks * chunk + 1))},
})
with tempfile.TemporaryDirectory(prefix="sweep-mem-") as tmp:
    run_sweep(spec, tmp, chunk=chunk)
print(json.dumps({"peak_rss_MiB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}))
"""


def _sweep_peak_mib(n_chunks: int, chunk: int, duration_s: float) -> float:
    """Peak resident memory [MiB] of a fresh process that runs an in-process full-car sweep of
    ``n_chunks`` chunks of ``chunk`` variants (what one worker does with its chunks)."""
    import json
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-c", _MEMORY_CHILD, str(n_chunks), str(chunk), str(duration_s)],
        capture_output=True,
        text=True,
        check=True,
    )
    return float(json.loads(r.stdout.strip().splitlines()[-1])["peak_rss_MiB"])


@benchmark(
    "sweep.worker_memory",
    description="peak RSS of one sweep worker (in-process full-car sweep, chunks of 64 variants of 10 s): 4 chunks "
    "vs 1 chunk (summaries only: memory must not grow with the number of variants; peak < 2 GB)",
    target_ratio=0.9,
)
def worker_memory(quick: bool) -> Measurement:
    chunk, duration = (16, 2.0) if quick else (64, 10.0)
    one = _sweep_peak_mib(1, chunk, duration)
    four = _sweep_peak_mib(4, chunk, duration)
    return Measurement(
        value=four,
        reference=one,
        unit="MiB peak RSS",
        reference_name=f"the same worker with 1 chunk of {chunk}",
        higher_is_better=False,
        extra_checks=[Check("peak RSS of a worker [MiB]", four, "<=", 2048.0)],
        details={"chunk": chunk, "duration_s": duration, "peak_1_chunk_MiB": one, "peak_4_chunks_MiB": four},
    )
