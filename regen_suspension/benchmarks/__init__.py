"""Benchmark harness and the registered benchmarks.

Each benchmark measures the project's code *and* its reference in the same run
(ratios on a noisy 2-core machine are only meaningful that way) and states its
target. Add a module to :data:`BENCHMARK_MODULES` and decorate functions with
:func:`regen_suspension.benchmarks.harness.benchmark`.
"""

__all__ = ["BENCHMARK_MODULES"]

BENCHMARK_MODULES: tuple[str, ...] = (
    "regen_suspension.benchmarks.interfaces",
    "regen_suspension.benchmarks.physics_vehicle",
    "regen_suspension.benchmarks.physics_corner",
    "regen_suspension.benchmarks.physics_drive",
    "regen_suspension.benchmarks.bags",
    "regen_suspension.benchmarks.ros_vehicle",
    "regen_suspension.benchmarks.plant",
    "regen_suspension.benchmarks.sweep",
    "regen_suspension.benchmarks.batch",
)
