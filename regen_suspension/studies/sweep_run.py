"""The batched run loop of a sweep: the variants of one chunk through the plant's run loop.

:func:`run_chunk` is what a Dask worker (or the sweep process itself with
``--workers 0``) executes: for each variant it builds the plant's own objects
(:class:`~regen_suspension.plant.run.VehiclePlant` on the quarter or full car, one
:class:`~regen_suspension.plant.corner_unit.CornerUnit` per corner) and steps them
with :func:`~regen_suspension.plant.run.run_plant`, the loop ``up --batch`` runs.
With the fast corner the variants of a chunk (of one duration) step **together**
through the batched run loop (:func:`run_variants_batched`:
:func:`~regen_suspension.plant.batch_run.run_batched`, one
:class:`~regen_suspension.plant.batch_corner.BatchCorner` for all their corners),
giving the rows :func:`run_variant` gives one by one (tested); a variant's result
depends only on its own values, so any chunking and any number of workers give the
same rows (to rounding: the batched vehicle model sums in another order).

Per variant only summaries are kept (a block recorder folds the time series into
running sums after ``settle_s``), so memory does not grow with the run or the chunk.
No rclpy here.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["CORNER_METRICS", "SETTINGS_KEYS", "run_chunk", "run_variant", "run_variants_batched", "variant_metrics"]

FloatArray = NDArray[np.float64]

if TYPE_CHECKING:
    from regen_suspension.plant.run import RunRecorder
# the run settings a chunk needs besides the variants (from SweepSpec)
SETTINGS_KEYS: tuple[str, ...] = ("model", "corner", "settle_s", "dt_s", "fidelity")
# per-corner metrics (the full car also gets <name>_<corner> columns)
CORNER_METRICS: tuple[str, ...] = (
    "harvested_power_W",
    "damper_power_W",
    "eta_g",
    "comfort_aw_rms_mps2",
    "road_holding_rms",
    "sws_rms_m",
    "sws_peak_m",
    "temperature_winding_peak_C",
)


#: steps per block of a variant's recorder in :func:`run_variant` and in the batched chunks
#: (:func:`run_variants_batched`: a fixed block, so a lane's sums do not depend on the batch)
_BLOCK_SCALAR, _BLOCK_BATCHED = 2048, 256


def variant_metrics(rec: RunRecorder) -> dict[str, FloatArray]:
    """Per-corner means of a variant after settling from its recorder (``k_settle``; the harvested power
    booked as the recorder's DC power): P_g, P_d [W], η_g, a_w [m/s²], η_rh RMS, stroke RMS/peak [m]."""
    e_h, e_d, _ = rec.energies()
    T = max(rec.counted, 1) * rec.dt_s
    p_h, p_d = e_h / T, e_d / T
    with np.errstate(divide="ignore", invalid="ignore"):
        # η_g = P_g / P_d (Eq. 2.44)
        eta = np.where(p_d > 0, p_h / p_d, np.nan)
    return {
        "harvested_power_W": p_h,
        "damper_power_W": p_d,
        "eta_g": eta,
        "comfort_aw_rms_mps2": rec.comfort_rms_mps2(),
        "road_holding_rms": rec.road_holding_rms(),
        "sws_rms_m": rec.stroke_rms_m(),
        "sws_peak_m": rec.stroke_peak_m,
    }


def _road(settings: Mapping[str, Any], v: Mapping[str, Any], vehicle: Any, n_steps: int) -> FloatArray:
    """Wheel heights of a quarter car ``(n_steps + 1, 1)`` (as ``simulate --damper corner:``)."""
    from regen_suspension.physics.road import VehicleRoad
    from regen_suspension.studies.ride import road_inputs

    road = VehicleRoad.iso(
        str(v["road_class"]), float(v["speed_kmh"]) / 3.6, float(v["duration_s"]), int(v["seed"]), dt_s=settings["dt_s"]
    )
    return road_inputs(vehicle, road, n_steps)


def _variant_config(settings: Mapping[str, Any], values: Mapping[str, Any]) -> tuple[Any, dict[str, Any], bool]:
    """The variant's :class:`RunConfig`, its damping parameters and whether it runs on the shunt stage."""
    from regen_suspension.plant.run import RunConfig
    from regen_suspension.studies.sweep_spec import Variant

    damping = Variant(0, dict(values)).damping()
    cfg = RunConfig(
        road_class=str(values["road_class"]),
        speed_kmh=float(values["speed_kmh"]),
        duration_s=float(values["duration_s"]),
        seed=int(values["seed"]),
        dt_s=float(settings["dt_s"]),
        calibration=str(values["calibration"]),
        fidelity=str(settings["fidelity"]),
        damping=damping,
    )
    return cfg, damping, values.get("power_stage") == "shunt"


def _corner_names(settings: Mapping[str, Any]) -> tuple[str, ...]:
    from regen_suspension.plant.run import CORNERS

    if settings["model"] == "quarter":
        return ("fl" if settings["corner"] == "front" else "rl",)
    return CORNERS


def _row(
    m: Mapping[str, FloatArray], t_peak: Sequence[Sequence[float]], summary: Any, alt_W: float | None
) -> dict[str, Any]:
    """The result row of a variant from its per-corner metrics, peak temperatures, summary and the
    loss-split alternative harvest (None: no inverter time to book)."""
    from regen_suspension.plant.run import CORNERS
    from regen_suspension.studies.uncertainty import band_from_alternative

    n = len(m["harvested_power_W"])
    row: dict[str, Any] = {}
    e_h, e_d = float(m["harvested_power_W"].sum()), float(m["damper_power_W"].sum())
    row["harvested_power_W"] = e_h
    row["damper_power_W"] = e_d
    # η_g = P_g / P_d (Eq. 2.44), of the vehicle
    row["eta_g"] = e_h / e_d if e_d > 0 else math.nan
    alt = e_h if alt_W is None else alt_W
    lo_hi = band_from_alternative(e_h, alt, e_d)
    row["harvested_power_low_W"], row["harvested_power_high_W"] = lo_hi["harvested_power_band_W"]
    row["eta_g_low"], row["eta_g_high"] = lo_hi["eta_g_band"]
    row["comfort_aw_rms_mps2"] = float(m["comfort_aw_rms_mps2"].mean())
    row["road_holding_rms"] = float(m["road_holding_rms"].mean())
    row["sws_rms_m"] = float(m["sws_rms_m"].max())
    row["sws_peak_m"] = float(m["sws_peak_m"].max())
    row["temperature_winding_peak_C"] = float(max(t_peak[0]))
    row["temperature_magnet_peak_C"] = float(max(t_peak[1]))
    row["temperature_housing_peak_C"] = float(max(t_peak[2]))
    faults = {k: v for k, v in summary.faults.items() if v}
    row["fault_count"] = int(sum(faults.values()))
    row["faults"] = ",".join(f"{k}:{v}" for k, v in sorted(faults.items()))
    row["failsafe_steps"] = int(sum(summary.failsafe_steps))
    if n == len(CORNERS):
        for j, c in enumerate(CORNERS):
            for key in CORNER_METRICS:
                row[f"{key}_{c}"] = float(m[key][j])
        for axle, (a, b) in (("front", (0, 1)), ("rear", (2, 3))):
            row[f"harvested_power_W_{axle}"] = float(m["harvested_power_W"][a] + m["harvested_power_W"][b])
    return row


def run_variant(settings: Mapping[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    """Run one variant with the scalar corner units and return its result row (factor values are
    added by the caller).

    Parameters
    ----------
    settings
        ``model``, ``corner``, ``settle_s``, ``dt_s``, ``fidelity`` of the spec.
    values
        The variant's factor values (``calibration``, ``law``, ``road_class``, ...).
    """
    from regen_suspension.physics.vehicle import load_quarter_car
    from regen_suspension.plant.corner_unit import CornerUnit
    from regen_suspension.plant.run import RunRecorder, VehiclePlant, run_plant

    t0 = time.perf_counter()
    dt = float(settings["dt_s"])
    cfg, damping, shunt_stage = _variant_config(settings, values)
    if settings["model"] == "quarter":
        vehicle = load_quarter_car(str(settings["corner"]))
        n_steps = max(round(cfg.duration_s / dt), 2)
        plant = VehiclePlant(cfg, eager_failsafe=False, vehicle=vehicle, road=_road(settings, values, vehicle, n_steps))
    else:
        plant = VehiclePlant(cfg, eager_failsafe=False)
        vehicle = plant.vehicle
    names = _corner_names(settings)
    units = [CornerUnit.from_settings(cfg.calibration, cfg.fidelity, cfg.damping_of(c), True, (), c) for c in names]
    if shunt_stage:
        for u in units:
            u.corner.set_power_stage("shunt", float(damping["damping.shunt_resistance"]))
    n = len(units)
    k_settle = round(float(settings["settle_s"]) / dt)
    rec = RunRecorder(cfg.n_steps, n, dt, vehicle, block=_BLOCK_SCALAR, k_settle=k_settle)
    from regen_suspension.studies.uncertainty import LossSplitMeter

    meter = LossSplitMeter(n, cfg.calibration)  # the loss-split band (the shunt stage has no inverter)
    t_peak = [[-math.inf] * n for _ in range(3)]
    p_h = np.zeros(n)

    def on_step(exc: Any, out: Any) -> None:
        for i, u in enumerate(units):
            o = u.out
            if o is None:
                continue
            # the shunt stage's harvest is the resistor's 3/2 R_ext |i|² (Eq. 2.41), else the DC power
            p_h[i] = o.power_load if shunt_stage else out.power_dc[i]
            tw, tm, th = o.temperature_winding, o.temperature_magnet, o.temperature_housing
            if tw > t_peak[0][i]:
                t_peak[0][i] = tw
            if tm > t_peak[1][i]:
                t_peak[1][i] = tm
            if th > t_peak[2][i]:
                t_peak[2][i] = th
        rec.record_values(exc.body_accel_mps2, exc.z_hub_m, exc.road_m, out.power_damper, p_h, stroke_m=exc.stroke_m)
        if not shunt_stage and plant.k >= k_settle:
            meter.record((u.out for u in units), dt)

    summary = run_plant(plant, units, on_step=on_step)
    m = variant_metrics(rec)
    m["temperature_winding_peak_C"] = np.array(t_peak[0])
    alt = float(np.sum(meter.alternative_power_W(m["harvested_power_W"].tolist()))) if meter.time_s > 0 else None
    row = _row(m, t_peak, summary, alt)
    row["sim_time_s"] = float(plant.k * dt)
    row["wall_time_s"] = time.perf_counter() - t0
    return row


def run_variants_batched(settings: Mapping[str, Any], variants: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The rows of :func:`run_variant` for several variants at once, through the batched run loop.

    The variants (of one duration) step together: one
    :class:`~regen_suspension.plant.batch_corner.BatchCorner` for all their corners and one
    batched vehicle model (:func:`~regen_suspension.plant.batch_run.run_batched`); the
    per-step recording is that of :func:`run_variant` on arrays of all corners. The rows
    equal those of :func:`run_variant` (tested); ``wall_time_s`` is the batch's wall time
    divided by the number of variants.
    """
    from types import SimpleNamespace

    from regen_suspension.physics.vehicle import load_quarter_car
    from regen_suspension.plant.batch_run import BatchStep, CarVariant, run_batched
    from regen_suspension.plant.run import RunRecorder, _corner_masses, build_vehicle
    from regen_suspension.studies.uncertainty import LossSplitMeter, speed_loss_W_per_radps

    t0 = time.perf_counter()
    dt = float(settings["dt_s"])
    names = _corner_names(settings)
    nc = len(names)
    quarter = settings["model"] == "quarter"
    cars, stage_lane, cals = [], [], []
    vehicle: Any = load_quarter_car(str(settings["corner"])) if quarter else None
    for values in variants:
        cfg, damping, shunt_stage = _variant_config(settings, values)
        road = None
        if quarter:
            road = _road(settings, values, vehicle, max(round(cfg.duration_s / dt), 2))
        elif vehicle is None:
            vehicle = build_vehicle(cfg)
        cars.append(
            CarVariant(
                cfg,
                vehicle=vehicle if quarter else None,
                road=road,
                corner_names=names,
                power_stage="shunt" if shunt_stage else None,
                load_resistance_ohm=float(damping["damping.shunt_resistance"]) if shunt_stage else None,
            )
        )
        stage_lane += [shunt_stage] * nc
        cals.append(cfg.calibration)
    N = len(cars)
    lanes = N * nc
    m_s, m_u = _corner_masses(vehicle)
    # one lane more when there is only one: numpy sums a single column pairwise, several row by
    # row, and a variant's sums must not depend on the batch
    pad = lanes == 1
    n_rec = lanes + 1 if pad else lanes

    def tile(a: Any) -> FloatArray:
        t = np.tile(np.broadcast_to(a, (nc,)), N)
        return np.concatenate([t, t[-1:]]) if pad else t

    shim = SimpleNamespace(
        corner_sprung_mass_kg=tile(m_s),
        corner_unsprung_mass_kg=tile(m_u),
        k_u=tile(vehicle.k_u),
        gravity_mps2=float(vehicle.gravity_mps2),
    )
    k_settle = round(float(settings["settle_s"]) / dt)
    rec = RunRecorder(cars[0].cfg.n_steps, n_rec, dt, shim, block=_BLOCK_BATCHED, k_settle=k_settle)
    shunt = np.array(stage_lane)
    t_peak = np.full((3, lanes), -np.inf)
    k_of = {c: speed_loss_W_per_radps(c) for c in set(cals)}
    k_omega = np.repeat([k_of[c] for c in cals], nc)
    e_sw = np.zeros(lanes)
    e_sp = np.zeros(lanes)
    metered = np.zeros(1)

    def on_step(st: BatchStep) -> None:
        o = st.corner
        # as run_variant: the unit's output for the shunt stage, the reply's DC power otherwise
        p_h = np.where(shunt, o["power_load"], st.power_dc)
        np.maximum(t_peak[0], o["temperature_winding"], out=t_peak[0])
        np.maximum(t_peak[1], o["temperature_magnet"], out=t_peak[1])
        np.maximum(t_peak[2], o["temperature_housing"], out=t_peak[2])
        chans = (st.body_accel_mps2, st.z_hub_m, st.road_m, st.power_damper, p_h, st.stroke_m)
        a_b, z_hub, z_road, p_d, p_g, x = (np.append(c, 0.0) for c in chans) if pad else chans
        rec.record_values(a_b, z_hub, z_road, p_d, p_g, stroke_m=x)
        if st.k >= k_settle:
            # LossSplitMeter.record on every lane: the bridge conducts (S2, non-zero dq current)
            on = (~shunt) & (o["control_state"] == 2) & ((o["current_q"] != 0.0) | (o["current_d"] != 0.0))
            e_sw[on] += o["power_loss_inverter_switching"][on] * dt
            e_sp[on] += k_omega[on] * np.abs(o["pump_speed"][on]) * dt
            metered[0] += dt

    summaries = run_batched(cars, on_step=on_step)
    m_all = variant_metrics(rec)
    wall = (time.perf_counter() - t0) / N
    rows = []
    for j, summary in enumerate(summaries):
        sl = slice(j * nc, (j + 1) * nc)
        m = {k: v[sl] for k, v in m_all.items()}
        m["temperature_winding_peak_C"] = t_peak[0, sl]
        alt = None
        if not stage_lane[j * nc] and metered[0] > 0:
            meter = LossSplitMeter(nc, cals[j])
            meter.e_switching_J, meter.e_speed_J, meter.time_s = e_sw[sl], e_sp[sl], float(metered[0])
            alt = float(np.sum(meter.alternative_power_W(m["harvested_power_W"].tolist())))
        row = _row(m, t_peak[:, sl].tolist(), summary, alt)
        row["sim_time_s"] = float(summary.sim_time_s)
        row["wall_time_s"] = wall
        rows.append(row)
    return rows


def run_chunk(
    settings: Mapping[str, Any],
    variants: Sequence[tuple[int, Mapping[str, Any]]],
    progress: Callable[[float], None] | None = None,
) -> list[dict[str, Any]]:
    """The rows of a chunk of variants ``[(index, values), ...]``, in order.

    Each row holds ``variant`` (the index), the factor values (named as the factors)
    and the metrics of :func:`run_variant`. ``progress(sim_s)`` after each variant.
    Runs on a Dask worker: only plain data in and out.
    """
    rows: list[dict[str, Any]] = []
    if settings["fidelity"] == "fast":
        # the variants of one duration step together through the batched run loop
        by_len: dict[float, list[tuple[int, Mapping[str, Any]]]] = {}
        for index, values in variants:
            by_len.setdefault(float(values["duration_s"]), []).append((index, values))
        done: dict[int, dict[str, Any]] = {}
        for group in by_len.values():
            for (index, values), out in zip(group, run_variants_batched(settings, [v for _, v in group]), strict=True):
                done[int(index)] = {"variant": int(index), **dict(values), **out}
                if progress is not None:
                    progress(float(values["duration_s"]))
        return [done[int(index)] for index, _ in variants]
    for index, values in variants:
        out = run_variant(settings, values)
        rows.append({"variant": int(index), **dict(values), **out})
        if progress is not None:
            progress(float(values["duration_s"]))
    return rows
