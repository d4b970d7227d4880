"""Registry, runner and reports of the benchmarks.

A benchmark is a function ``f(quick: bool) -> Measurement``. It times the
candidate and its reference itself, in the same process and run, and returns
both. The harness derives the ratio, evaluates the targets and writes a JSON
file and a plain-text table together with the machine description.
"""

from __future__ import annotations

import fnmatch
import importlib
import json
import os
import platform
import subprocess
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "REGISTRY",
    "Benchmark",
    "Check",
    "Measurement",
    "Result",
    "benchmark",
    "format_table",
    "load_all",
    "machine_info",
    "run_benchmarks",
    "timed_rate",
    "write_json",
]


@dataclass
class Check:
    """One pass/fail criterion of a benchmark, e.g. ``ratio >= 100``."""

    name: str
    measured: float
    op: str  # ">=" or "<="
    limit: float
    passed: bool = False

    def __post_init__(self) -> None:
        self.passed = self.measured >= self.limit if self.op == ">=" else self.measured <= self.limit


@dataclass
class Measurement:
    """What a benchmark function returns.

    Attributes
    ----------
    value, reference
        Candidate and reference measured in the same run, both in ``unit``.
    higher_is_better
        True for rates (steps/s), false for times (s) and memory.
    extra_checks
        Absolute criteria, e.g. ``Check("steps/s batched", 1.2e7, ">=", 1e7)``.
    details
        Any further numbers worth keeping in the JSON.
    """

    value: float
    reference: float
    unit: str
    reference_name: str
    higher_is_better: bool = True
    extra_checks: list[Check] = field(default_factory=list)
    details: dict[str, Any] = field(default_factory=dict)

    @property
    def ratio(self) -> float:
        """Speed-up of the candidate over the reference (> 1 means the candidate is better)."""
        if self.higher_is_better:
            return self.value / self.reference if self.reference else float("inf")
        return self.reference / self.value if self.value else float("inf")


@dataclass
class Benchmark:
    """A registered benchmark."""

    name: str
    description: str
    func: Callable[[bool], Measurement]
    target_ratio: float | None = None


@dataclass
class Result:
    """Outcome of one benchmark run."""

    name: str
    description: str
    seconds: float
    measurement: Measurement | None = None
    checks: list[Check] = field(default_factory=list)
    error: str | None = None

    @property
    def passed(self) -> bool:
        return self.error is None and all(c.passed for c in self.checks)


REGISTRY: dict[str, Benchmark] = {}


def benchmark(
    name: str, *, description: str, target_ratio: float | None = None
) -> Callable[[Callable[[bool], Measurement]], Callable[[bool], Measurement]]:
    """Register ``f(quick) -> Measurement`` under ``name`` with an optional minimum ratio."""

    def deco(func: Callable[[bool], Measurement]) -> Callable[[bool], Measurement]:
        if name in REGISTRY and REGISTRY[name].func is not func:
            raise ValueError(f"benchmark {name!r} registered twice")
        REGISTRY[name] = Benchmark(name, description, func, target_ratio)
        return func

    return deco


def load_all() -> dict[str, Benchmark]:
    """Import every module in BENCHMARK_MODULES so that their benchmarks register."""
    from regen_suspension.benchmarks import BENCHMARK_MODULES

    for mod in BENCHMARK_MODULES:
        importlib.import_module(mod)
    return REGISTRY


def timed_rate(func: Callable[[], int], min_seconds: float = 0.5, max_rounds: int = 1000) -> float:
    """Call ``func`` (which returns how many items it processed) until ``min_seconds`` pass.

    Returns the rate in items per second, from the best of the rounds' rates.
    """
    best = 0.0
    start = time.perf_counter()
    for _ in range(max_rounds):
        t0 = time.perf_counter()
        n = func()
        dt = time.perf_counter() - t0
        if dt > 0:
            best = max(best, n / dt)
        if time.perf_counter() - start >= min_seconds:
            break
    return best


def run_benchmarks(
    patterns: Iterable[str] = ("*",),
    quick: bool = False,
    progress: Callable[[str], None] | None = None,
) -> list[Result]:
    """Run the benchmarks whose names match any glob in ``patterns``."""
    registry = load_all()
    pats = list(patterns)
    chosen = [b for n, b in sorted(registry.items()) if any(fnmatch.fnmatch(n, p) for p in pats)]
    results: list[Result] = []
    for i, b in enumerate(chosen, 1):
        if progress:
            progress(f"[{i}/{len(chosen)}] {b.name} ...")
        t0 = time.perf_counter()
        try:
            m = b.func(quick)
        except Exception as exc:
            results.append(
                Result(b.name, b.description, time.perf_counter() - t0, error=f"{type(exc).__name__}: {exc}")
            )
            if os.environ.get("REGEN_BENCH_DEBUG"):
                traceback.print_exc()
            continue
        checks = []
        if b.target_ratio is not None:
            checks.append(Check(f"ratio vs {m.reference_name}", m.ratio, ">=", b.target_ratio))
        checks.extend(m.extra_checks)
        results.append(Result(b.name, b.description, time.perf_counter() - t0, m, checks))
    return results


def _git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            cwd=Path(__file__).resolve().parent,
        )
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def machine_info() -> dict[str, Any]:
    """CPU, core count, memory, Python and key library versions, commit and date."""
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    mem_gib = None
    try:
        mem_gib = round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30, 1)
    except (ValueError, OSError):
        pass
    versions = {}
    for mod in ("numpy", "scipy"):
        try:
            versions[mod] = importlib.import_module(mod).__version__
        except Exception:
            versions[mod] = None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "memory_GiB": mem_gib,
        "platform": platform.platform(),
        "python": platform.python_version(),
        **versions,
        "commit": _git_commit(),
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def _fmt(x: float) -> str:
    if x != x:  # NaN
        return "nan"
    a = abs(x)
    if a >= 1e5 or (0 < a < 1e-2):
        return f"{x:.3g}"
    return f"{x:.4g}"


def format_table(results: list[Result], machine: dict[str, Any] | None = None) -> str:
    """Readable table: one row per benchmark, then its checks."""
    rows = [("benchmark", "value", "reference", "ratio", "checks")]
    for r in results:
        if r.measurement is None:
            rows.append((r.name, "-", "-", "-", f"ERROR {r.error}"))
            continue
        m = r.measurement
        checks = "; ".join(
            f"{'PASS' if c.passed else 'FAIL'} {c.name} {_fmt(c.measured)} {c.op} {_fmt(c.limit)}" for c in r.checks
        )
        rows.append(
            (
                r.name,
                f"{_fmt(m.value)} {m.unit}",
                f"{_fmt(m.reference)} {m.unit} ({m.reference_name})",
                f"{m.ratio:.2f}x",
                checks or "-",
            )
        )
    widths = [max(len(row[i]) for row in rows) for i in range(4)]
    lines = []
    if machine:
        lines.append(
            f"machine: {machine.get('cpu')} | {machine.get('cores')} cores | {machine.get('memory_GiB')} GiB | "
            f"Python {machine.get('python')} | numpy {machine.get('numpy')} | commit {machine.get('commit')} | "
            f"{machine.get('date_utc')}"
        )
    for i, row in enumerate(rows):
        lines.append("  ".join(row[j].ljust(widths[j]) for j in range(4)) + "  " + row[4])
        if i == 0:
            lines.append("  ".join("-" * w for w in widths) + "  " + "-" * 6)
    n_pass = sum(r.passed for r in results)
    lines.append(f"{n_pass}/{len(results)} benchmarks met their targets")
    return "\n".join(lines)


def write_json(results: list[Result], path: str | os.PathLike[str], machine: dict[str, Any]) -> None:
    """Write machine info and every result (with ratio and checks) as JSON."""
    out = {"machine": machine, "benchmarks": []}
    for r in results:
        entry: dict[str, Any] = {
            "name": r.name,
            "description": r.description,
            "seconds": r.seconds,
            "passed": r.passed,
            "error": r.error,
            "checks": [asdict(c) for c in r.checks],
        }
        if r.measurement is not None:
            entry.update(asdict(r.measurement))
            entry.pop("extra_checks", None)
            entry["ratio"] = r.measurement.ratio
        out["benchmarks"].append(entry)  # type: ignore[attr-defined]
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as f:
        json.dump(out, f, indent=2, default=float)
        f.write("\n")
