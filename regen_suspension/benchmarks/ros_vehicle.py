"""Benchmarks of the vehicle on ROS 2: real-time factor of the bring-up, next to the batch library.

Each runs ``regen-suspension up`` in this process (the nodes in child
processes, as a user does) on the default case for a short sim time and reads
the real-time factor of the lockstep loop (sim time over wall time while
stepping, start-up excluded) from the run summary, then times the batch library
(:func:`regen_suspension.plant.run.run_batch`, the same config: road,
vehicle, four corners) in the same call as the reference.

Targets on the 2-core machines (issue 14, docs/performance.md): distributed
(seven node processes) >= 3x real time and >= 0.3 of the batch run's real-time
factor, ``--single-process`` >= 8x and >= 0.7 of the batch run; total resident
memory of the bring-up < 1 GB; no deadline miss in either.

Two more of the issue's targets: ``ros.vehicle_bag`` (``up --bag``, lossless, no more
than 15 % slower than the same run without the bag, measured in the same call: ratio
>= 0.85, 0 dropped messages; ``ros.vehicle_single_process_bag`` the same for
``up --single-process --bag`` against ``up --single-process``) and ``ros.vehicle_paced_under_load`` (``up --pace 1``
with two CPU hogs, one per core: 0 deadline misses and 0 fail-safe steps over 60 s;
its real-time factor against the pace is reported).

The four ratio benchmarks alternate the run and its reference (:data:`PAIRS` pairs, one with
``--quick``) and report the median of each: on a shared 2-core machine one run moves by
±10-15 % against the next, a single pair's ratio by as much, and the median of alternated pairs
is neither the luckiest nor the unluckiest minute. Every pair's numbers are in the JSON
(``details["pairs"]``); the absolute checks take the worst run (most deadline misses, most memory;
the dropped messages of all the bags together).
"""

from __future__ import annotations

import io
import shutil
import statistics
import sys
import tempfile
from collections.abc import Callable
from contextlib import redirect_stdout
from pathlib import Path
from typing import Any

from regen_suspension.benchmarks.harness import Check, Measurement, benchmark

__all__ = [
    "PAIRS",
    "vehicle_bag",
    "vehicle_distributed",
    "vehicle_paced_under_load",
    "vehicle_single_process",
    "vehicle_single_process_bag",
]

#: alternated (run, reference) pairs of the ratio benchmarks without ``--quick``
PAIRS = 3


def _up(duration_s: float, single_process: bool, bag: bool = False, pace: float = 0.0) -> dict[str, Any]:
    from regen_suspension.commands.up import UpOptions, run_up

    with tempfile.TemporaryDirectory(prefix="regen-bench-up-") as d:
        opts = UpOptions(
            duration=duration_s,
            pace=pace,
            single_process=single_process,
            log_dir=d,
            quiet=True,
            bag=f"{d}/bag" if bag else None,
        )
        with redirect_stdout(io.StringIO()):
            summary = run_up(opts, progress=False)
        if bag:
            summary["extra"]["lockstep_timing"] = _lockstep_timing(f"{d}/bag")
        if summary["extra"].get("killed_nodes"):
            # a node that ignored SIGINT and SIGTERM left its threads' stacks in its log: keep the logs
            # (not the bag) past the temporary directory, for the hang to be diagnosed
            kept = Path(tempfile.mkdtemp(prefix="regen-bench-killed-"))
            for log in Path(d).glob("*.log"):
                shutil.copy2(log, kept / log.name)
            summary["extra"]["log_dir"] = str(kept)
            print(
                f"benchmark: up had to kill {', '.join(summary['extra']['killed_nodes'])}; their logs are kept in {kept}",
                file=sys.stderr,
            )
        return summary


def _lockstep_timing(bag_dir: str) -> dict[str, Any] | None:
    """Where the run's lockstep steps went (``bag lockstep``: the vehicle's send and receive times in the
    bag), for the JSON details; None if the bag has no complete lockstep."""
    from regen_suspension.bags.lockstep_timing import lockstep_timing
    from regen_suspension.bags.reader import Bag
    from regen_suspension.errors import UserError
    from regen_suspension.plant.lockstep import STARTUP_STEPS

    try:
        with Bag(bag_dir) as b:
            return lockstep_timing(b, skip_steps=STARTUP_STEPS).as_dict()
    except UserError:  # BagError: an unfinished bag, or one without the lockstep topics
        return None


def _batch_rtf(duration_s: float) -> float:
    from regen_suspension.plant.run import run_batch, run_config_from_params

    s = run_batch(run_config_from_params("nodes", {"duration": duration_s}))
    return float(s.extra["real_time_factor"])


def _alternated(
    n: int, run: Callable[[], dict[str, Any]], reference: Callable[[], float]
) -> list[tuple[dict[str, Any], float]]:
    """``n`` (run summary, reference real-time factor) pairs, run and reference alternating."""
    return [(run(), reference()) for _ in range(n)]


def _killed(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The runs that had to kill a node at shutdown: which nodes, and where their logs are kept."""
    return [
        {"run": i, "nodes": r["extra"]["killed_nodes"], "logs": r["extra"].get("log_dir")}
        for i, r in enumerate(runs)
        if r["extra"].get("killed_nodes")
    ]


def _rtf(summary: dict[str, Any]) -> float:
    return float(summary["extra"]["real_time_factor"])


def _pairs_detail(pairs: list[tuple[dict[str, Any], float]]) -> list[dict[str, Any]]:
    """Every (run, reference) pair's real-time factors and the run's CPU by node process, for the JSON details."""
    return [
        {
            "real_time_factor": _rtf(r),
            "reference_real_time_factor": b,
            "node_cpu_s": r["extra"].get("node_cpu_s"),
            "node_cpu_share": r["extra"].get("node_cpu_share"),
            "lockstep_timing": r["extra"].get("lockstep_timing"),  # the runs with a bag only
        }
        for r, b in pairs
    ]


def _measure(quick: bool, single_process: bool, target: float) -> Measurement:
    duration = 6.0 if quick else 20.0
    pairs = _alternated(1 if quick else PAIRS, lambda: _up(duration, single_process), lambda: _batch_rtf(duration))
    runs = [p[0] for p in pairs]
    rtf = statistics.median(_rtf(r) for r in runs)
    ref = statistics.median(p[1] for p in pairs)
    rss_mib = max(float(r["extra"].get("resident_memory_bytes", 0)) for r in runs) / 2**20
    pss_mib = max(float(r["extra"].get("proportional_memory_bytes", 0)) for r in runs) / 2**20
    misses = max(float(r["extra"].get("deadline_misses", 0)) for r in runs)
    checks = [
        Check("real-time factor", rtf, ">=", target),
        Check("deadline misses", misses, "<=", 0.0),
    ]
    if not single_process:
        # PSS: the sum of RSS counts each shared library (numba's LLVM in every corner) once per process
        checks.append(Check("memory of the 7 node processes, PSS [MiB]", pss_mib, "<=", 1024.0))
    summary = runs[0]
    return Measurement(
        value=rtf,
        reference=ref,
        unit="x real time",
        reference_name="run_batch of the same config (the nodes' own loop and CornerUnits, one process, no ROS)",
        extra_checks=checks,
        details={
            "sim_time_s": summary["sim_time_s"],
            "steps": summary["steps"],
            "pairs": _pairs_detail(pairs),
            "wall_time_s": [r["extra"].get("wall_time_s") for r in runs],
            "resident_memory_MiB": rss_mib,
            "proportional_memory_MiB": pss_mib,
            "failsafe_steps": [r["failsafe_steps"] for r in runs],
            "deadline_misses": misses,
            "worst_step_wall_ms": max(1e3 * float(r["extra"].get("worst_step_wall_s", float("nan"))) for r in runs),
            "clean_shutdown": all(bool(r["extra"].get("clean_shutdown")) for r in runs),
            "killed_nodes": _killed(runs),
        },
    )


@benchmark(
    "ros.vehicle_distributed",
    description="real-time factor of the 7 node processes (4 corners, 2 ECUs, road_vehicle) vs batch library",
    target_ratio=0.3,
)
def vehicle_distributed(quick: bool) -> Measurement:
    return _measure(quick, single_process=False, target=3.0)


@benchmark(
    "ros.vehicle_single_process",
    description="real-time factor of up --single-process (all nodes on one EventsExecutor, in-process lockstep) vs batch",
    target_ratio=0.7,
)
def vehicle_single_process(quick: bool) -> Measurement:
    return _measure(quick, single_process=True, target=8.0)


def _measure_bag(quick: bool, single_process: bool) -> Measurement:
    """``up --bag`` against the same ``up`` without it, alternated (the ``ros.vehicle*_bag`` benchmarks)."""
    duration = 6.0 if quick else 20.0
    references: list[dict[str, Any]] = []

    def reference() -> float:
        references.append(_up(duration, single_process=single_process))
        return _rtf(references[-1])

    pairs = _alternated(
        1 if quick else PAIRS, lambda: _up(duration, single_process=single_process, bag=True), reference
    )
    all_drops = [p[0]["extra"].get("dropped_messages") or {} for p in pairs]
    # every bag lossless: the drops of all runs together (a run that reports none as a mapping fails the check)
    dropped = sum(float(sum(int(n) for n in d.values())) if isinstance(d, dict) else float("nan") for d in all_drops)
    return Measurement(
        value=statistics.median(_rtf(p[0]) for p in pairs),
        reference=statistics.median(p[1] for p in pairs),
        unit="x real time",
        reference_name=f"the same up{' --single-process' if single_process else ''} run without --bag",
        extra_checks=[Check("dropped messages in the bags", dropped, "<=", 0.0)],
        details={
            "sim_time_s": duration,
            "pairs": _pairs_detail(pairs),
            "dropped_messages": all_drops,
            "killed_nodes": _killed([p[0] for p in pairs]),
            "killed_nodes_without_bag": _killed(references),
            "node_cpu_s_without_bag": [r["extra"].get("node_cpu_s") for r in references],
        },
    )


@benchmark(
    "ros.vehicle_bag",
    description="real-time factor of up --bag (7 node processes + the bag logger, lossless back-pressure) vs the same "
    "run without the bag: no more than 15 % slower, 0 dropped messages",
    target_ratio=0.85,
)
def vehicle_bag(quick: bool) -> Measurement:
    return _measure_bag(quick, single_process=False)


@benchmark(
    "ros.vehicle_single_process_bag",
    description="real-time factor of up --single-process --bag (the nodes and the bag logger in one process, lossless "
    "back-pressure) vs the same run without the bag: no more than 15 % slower, 0 dropped messages",
    target_ratio=0.85,
)
def vehicle_single_process_bag(quick: bool) -> Measurement:
    return _measure_bag(quick, single_process=True)


@benchmark(
    "ros.vehicle_paced_under_load",
    description="up --pace 1 (7 node processes) next to two CPU hogs: deadline misses and fail-safe steps (target 0); "
    "real-time factor vs the pace",
)
def vehicle_paced_under_load(quick: bool) -> Measurement:
    import subprocess
    import sys

    duration = 10.0 if quick else 60.0
    hogs = [subprocess.Popen([sys.executable, "-c", "while 1: pass"]) for _ in range(2)]
    try:
        summary = _up(duration, single_process=False, pace=1.0)
    finally:
        for h in hogs:
            h.kill()
        for h in hogs:
            h.wait()
    extra = summary["extra"]
    return Measurement(
        value=float(extra["real_time_factor"]),
        reference=1.0,
        unit="x real time",
        reference_name="the pace asked for (1x)",
        extra_checks=[
            Check("deadline misses", float(extra.get("deadline_misses", 0)), "<=", 0.0),
            Check("fail-safe steps", float(sum(summary["failsafe_steps"])), "<=", 0.0),
        ],
        details={
            "sim_time_s": duration,
            "worst_step_wall_ms": 1e3 * float(extra.get("worst_step_wall_s", float("nan"))),
        },
    )
