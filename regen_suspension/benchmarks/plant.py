"""Benchmarks of the plant layer: what the run loop and the corner unit cost on top of the physics.

* ``plant.vehicle_batch``: the batch run (``up --batch``: full car, four fast corners,
  battery, recording) against the bare physics of the same steps in the same run
  (the full car's lockstep calls and four bare :class:`~regen_suspension.plant.corner.Corner`
  objects stepped through their :class:`~regen_suspension.plant.corner.CouplingCorrector`,
  the coupling scheme being physics: each step is integrated twice, nothing else). Targets: the batch run holds >= 10x real time (issue 9)
  and keeps >= 80 % of the bare physics' speed.
* ``plant.corner_unit``: a fast corner stepped through its
  :class:`~regen_suspension.plant.corner_unit.CornerUnit` (what the node runs per
  excitation: the kernel-backed corner with the coupling correction, the velocity
  observer, the fault schedule check and the reply record) against what the node ran
  per excitation before the plant layer: one bare scalar
  :class:`~regen_suspension.plant.corner.Corner` step, uncorrected. Issue 9: the plant
  must not make the node's per-step cost worse (ratio >= 0.9). The scalar corner stepped
  through its coupling corrector (two integrations a step) is reported beside it.

The machine is shared, so each side is timed several times and the fastest run counts.
"""

from __future__ import annotations

import math
import time

from regen_suspension.benchmarks.harness import Check, Measurement, benchmark

__all__ = ["corner_unit_step", "vehicle_batch"]

_REPEATS = 3


def _bare_physics_rtf(duration_s: float) -> float:
    """The same full-car run with bare corners: the physics alone, no plant bookkeeping."""
    from regen_suspension.plant.corner import Corner, CouplingCorrector
    from regen_suspension.plant.run import build_road, build_vehicle, run_config_from_params

    cfg = run_config_from_params("nodes", {"duration": duration_s})
    vehicle = build_vehicle(cfg)
    road = build_road(cfg, vehicle)
    corners: list[CouplingCorrector] = []
    for _ in range(4):
        c = Corner.from_config(cfg.calibration, cfg.fidelity)
        c.set_damping("constant_ceq", ceq_mA_per_rpm=float(cfg.damping["damping.ceq"]))
        c.command("enable")
        corners.append(CouplingCorrector(c))
    state = vehicle.initial_state(road[0])
    dt = cfg.dt_s
    force = [0.0] * 4
    slope = [0.0] * 4
    t0 = time.perf_counter()
    for k in range(cfg.n_steps):
        exc = vehicle.corner_kinematics(state, road[k])
        s, v = exc.stroke_m.tolist(), exc.stroke_velocity_mps.tolist()
        a = (exc.body_accel_mps2 - exc.hub_accel_mps2).tolist()
        for i, cc in enumerate(corners):
            r = cc.step(s[i], v[i], dt, None, None, a[i])
            force[i], slope[i] = r.force, r.slope
        state = vehicle.advance(state, road[k], road[k + 1], force, slope, dt)
    return duration_s / (time.perf_counter() - t0)


@benchmark(
    "plant.vehicle_batch",
    description="up --batch (full car, 4 fast corners, battery, recording): real-time factor vs the bare physics "
    "of the same steps (target ratio >= 0.8, and >= 10x real time)",
    target_ratio=0.8,
)
def vehicle_batch(quick: bool) -> Measurement:
    from regen_suspension.plant.run import run_batch, run_config_from_params
    from regen_suspension.studies.uncertainty import run_batch_with_band

    duration = 4.0 if quick else 20.0
    best = ref = scalar = 0.0
    for _ in range(_REPEATS):
        # what up --batch runs: the batched loop with the compiled corner kernel (and the band)
        s = run_batch_with_band(run_config_from_params("nodes", {"duration": duration}))
        best = max(best, float(s.extra["real_time_factor"]))
        ref = max(ref, _bare_physics_rtf(duration))
        r = run_batch(run_config_from_params("nodes", {"duration": duration}))  # the nodes' loop, no ROS
        scalar = max(scalar, float(r.extra["real_time_factor"]))
    return Measurement(
        value=best,
        reference=ref,
        unit="x real time",
        reference_name="bare physics of the same run (vehicle lockstep calls + 4 bare corrected scalar corners)",
        extra_checks=[Check("batch real-time factor (full car, 4 fast corners)", best, ">=", 10.0)],
        details={"sim_time_s": duration, "run_batch_scalar_loop_rtf": scalar},
    )


def _unit_step_rate(n: int, how: str) -> float:
    """Steps/s of ``how``: ``unit`` (CornerUnit), ``scalar`` (bare Corner.step), ``scalar_coupled``
    (a scalar Corner through its CouplingCorrector); the same excitation, the fastest of a few runs."""
    from regen_suspension.plant.corner import Corner, CouplingCorrector
    from regen_suspension.plant.corner_unit import CornerUnit

    best = math.inf
    for _ in range(_REPEATS):
        unit = CornerUnit.from_settings(damping={"damping.mode": "constant_ceq", "damping.ceq": 5.0}, name="fl")
        scalar = Corner.from_config("prototype", "fast")
        scalar.set_damping("constant_ceq", ceq_mA_per_rpm=5.0)
        scalar.command("enable")
        coupled = CouplingCorrector(scalar) if how == "scalar_coupled" else None
        dt = 0.002
        t0 = time.perf_counter()
        for k in range(n):
            t = k * dt
            w1, w2 = 2 * math.pi * 1.1, 2 * math.pi * 3.7
            x = 0.012 * math.sin(w1 * t) + 0.005 * math.sin(w2 * t)
            v = 0.012 * w1 * math.cos(w1 * t) + 0.005 * w2 * math.cos(w2 * t)
            a = -0.012 * w1 * w1 * math.sin(w1 * t) - 0.005 * w2 * w2 * math.sin(w2 * t)
            if how == "unit":
                unit.step(k, dt, x, v, 0.0, a)
            elif coupled is not None:
                coupled.step(x, v, dt, None, None, a)
            else:
                scalar.step(x, v, dt)
        best = min(best, time.perf_counter() - t0)
    return n / best


@benchmark(
    "plant.corner_unit",
    description="a fast corner stepped through its CornerUnit (what corner_controller runs: kernel corner, coupling "
    "correction, observer, reply) vs the node's corner step before the plant layer (one bare scalar Corner.step): "
    "steps/s",
    target_ratio=0.9,
)
def corner_unit_step(quick: bool) -> Measurement:
    n = 2000 if quick else 10000
    coupled = _unit_step_rate(n, "scalar_coupled")
    return Measurement(
        value=_unit_step_rate(n, "unit"),
        reference=_unit_step_rate(n, "scalar"),
        unit="steps/s",
        reference_name="one bare scalar Corner.step a step (the node before the plant layer)",
        details={"scalar_corner_coupled_steps_per_s": coupled},
    )
