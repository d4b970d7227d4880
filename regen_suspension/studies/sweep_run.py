"""The batched run loop of a sweep: the variants of one chunk through the plant's run loop.

:func:`run_chunk` is what a Dask worker (or the sweep process itself with
``--workers 0``) executes: for each variant it builds the plant's own objects
(:class:`~regen_suspension.plant.run.VehiclePlant` on the quarter or full car, one
:class:`~regen_suspension.plant.corner_unit.CornerUnit` per corner) and steps them
with :func:`~regen_suspension.plant.run.run_plant`, the loop ``up --batch`` runs.
The variants of a chunk step **one after another** with the scalar corner units
(there is no array-first corner yet); a variant's result depends only on its own
values, so any chunking and any number of workers give the same rows.

Per variant only summaries are kept (a block recorder folds the time series into
running sums after ``settle_s``), so memory does not grow with the run or the chunk.
No rclpy here.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["CORNER_METRICS", "SETTINGS_KEYS", "VariantRecorder", "run_chunk", "run_variant"]

FloatArray = NDArray[np.float64]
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


class VariantRecorder:
    """Block recorder of one variant: energies, ISO 2631 a_w, η_rh and stroke after ``k_settle``.

    The ISO 2631 filter runs from step 0 (its state carried across blocks), so a_w
    after settling equals ``metrics.weighted_rms(..., settle_s=settle_s)`` of the whole record.
    """

    BLOCK = 2048

    def __init__(self, n_corners: int, dt_s: float, k_settle: int, vehicle: Any) -> None:
        from regen_suspension.physics.metrics import weighted_acceleration_filter

        self.n = n_corners
        self.dt = dt_s
        self.k_settle = k_settle
        self.k = 0
        self._i = 0
        shape = (self.BLOCK, n_corners)
        self._buf = {c: np.zeros(shape) for c in ("a_body", "z_hub", "z_road", "stroke", "p_d", "p_h")}
        self._b, self._a = weighted_acceleration_filter(1.0 / dt_s)
        self._zi = np.zeros((max(len(self._a), len(self._b)) - 1, n_corners))
        if hasattr(vehicle, "corner_sprung_mass_kg"):
            m_s, m_u = vehicle.corner_sprung_mass_kg, vehicle.corner_unsprung_mass_kg
        else:
            m_s, m_u = np.array([vehicle.params.m_s_kg]), np.array([vehicle.params.m_u_kg])
        self._rh = (vehicle.k_u, m_s, m_u, float(getattr(vehicle, "gravity_mps2", 9.81)))
        self.counted = 0
        z = np.zeros(n_corners)
        self.e_d, self.e_h, self.aw2, self.eta2, self.x2 = z.copy(), z.copy(), z.copy(), z.copy(), z.copy()
        self.x_peak = z.copy()

    def record(self, a_body: Any, z_hub: Any, z_road: Any, stroke: Any, p_d: Any, p_h: Any) -> None:
        """One step's per-corner values (arrays of ``n_corners``)."""
        i = self._i
        b = self._buf
        b["a_body"][i] = a_body
        b["z_hub"][i] = z_hub
        b["z_road"][i] = z_road
        b["stroke"][i] = stroke
        b["p_d"][i] = p_d
        b["p_h"][i] = p_h
        self._i = i + 1
        if self._i == self.BLOCK:
            self.flush()

    def flush(self) -> None:
        """Fold the buffered steps into the running sums."""
        from scipy.signal import lfilter

        from regen_suspension.physics.metrics import road_holding

        m = self._i
        if m == 0:
            return
        b = self._buf
        aw, self._zi = lfilter(self._b, self._a, b["a_body"][:m], axis=0, zi=self._zi)
        j = max(0, self.k_settle - self.k)  # first buffered row after settling
        self.k += m
        self._i = 0
        if j >= m:
            return
        sl = slice(j, m)
        self.counted += m - j
        self.e_d += b["p_d"][sl].sum(axis=0) * self.dt
        self.e_h += b["p_h"][sl].sum(axis=0) * self.dt
        self.aw2 += (np.asarray(aw)[sl] ** 2).sum(axis=0)
        # η_rh = k_u (x_u − x_r) / ((m_s + m_u) g)   (Eq. 2.46)
        eta = road_holding(b["z_hub"][sl], b["z_road"][sl], *self._rh)
        self.eta2 += (eta**2).sum(axis=0)
        x = b["stroke"][sl]
        self.x2 += (x**2).sum(axis=0)
        self.x_peak = np.maximum(self.x_peak, np.abs(x).max(axis=0))

    def metrics(self) -> dict[str, FloatArray]:
        """Per-corner means after settling: P_g, P_d [W], η_g, a_w [m/s²], η_rh RMS, stroke RMS/peak [m]."""
        self.flush()
        n = max(self.counted, 1)
        T = n * self.dt
        p_h, p_d = self.e_h / T, self.e_d / T
        with np.errstate(divide="ignore", invalid="ignore"):
            eta = np.where(p_d > 0, p_h / p_d, np.nan)
        return {
            "harvested_power_W": p_h,
            "damper_power_W": p_d,
            "eta_g": eta,
            "comfort_aw_rms_mps2": np.sqrt(self.aw2 / n),
            "road_holding_rms": np.sqrt(self.eta2 / n),
            "sws_rms_m": np.sqrt(self.x2 / n),
            "sws_peak_m": self.x_peak,
        }


def _road(settings: Mapping[str, Any], v: Mapping[str, Any], vehicle: Any, n_steps: int) -> FloatArray:
    """Wheel heights of a quarter car ``(n_steps + 1, 1)`` (as ``simulate --damper corner:``)."""
    from regen_suspension.physics.road import VehicleRoad
    from regen_suspension.studies.ride import road_inputs

    road = VehicleRoad.iso(
        str(v["road_class"]), float(v["speed_kmh"]) / 3.6, float(v["duration_s"]), int(v["seed"]), dt_s=settings["dt_s"]
    )
    return road_inputs(vehicle, road, n_steps)


def run_variant(settings: Mapping[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    """Run one variant and return its result row (factor values are added by the caller).

    Parameters
    ----------
    settings
        ``model``, ``corner``, ``settle_s``, ``dt_s``, ``fidelity`` of the spec.
    values
        The variant's factor values (``calibration``, ``law``, ``road_class``, ...).
    """
    from regen_suspension.physics.vehicle import load_quarter_car
    from regen_suspension.plant.corner_unit import CornerUnit
    from regen_suspension.plant.run import CORNERS, RunConfig, VehiclePlant, run_plant
    from regen_suspension.studies.sweep_spec import Variant

    t0 = time.perf_counter()
    dt = float(settings["dt_s"])
    damping = Variant(0, dict(values)).damping()
    cfg = RunConfig(
        road_class=str(values["road_class"]),
        speed_kmh=float(values["speed_kmh"]),
        duration_s=float(values["duration_s"]),
        seed=int(values["seed"]),
        dt_s=dt,
        calibration=str(values["calibration"]),
        fidelity=str(settings["fidelity"]),
        damping=damping,
    )
    if settings["model"] == "quarter":
        vehicle = load_quarter_car(str(settings["corner"]))
        n_steps = max(round(cfg.duration_s / dt), 2)
        plant = VehiclePlant(cfg, eager_failsafe=False, vehicle=vehicle, road=_road(settings, values, vehicle, n_steps))
        names: Sequence[str] = ("fl" if settings["corner"] == "front" else "rl",)
    else:
        plant = VehiclePlant(cfg, eager_failsafe=False)
        vehicle = plant.vehicle
        names = CORNERS
    units = [CornerUnit.from_settings(cfg.calibration, cfg.fidelity, cfg.damping_of(c), True, (), c) for c in names]
    shunt_stage = values.get("power_stage") == "shunt"
    if shunt_stage:
        for u in units:
            u.corner.set_power_stage("shunt", float(damping["damping.shunt_resistance"]))
    n = len(units)
    k_settle = round(float(settings["settle_s"]) / dt)
    rec = VariantRecorder(n, dt, k_settle, vehicle)
    from regen_suspension.studies.uncertainty import LossSplitMeter, band_from_alternative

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
        rec.record(exc.body_accel_mps2, exc.z_hub_m, exc.road_m, exc.stroke_m, out.power_damper, p_h)
        if not shunt_stage and plant.k >= k_settle:
            meter.record((u.out for u in units), dt)

    summary = run_plant(plant, units, on_step=on_step)
    m = rec.metrics()
    m["temperature_winding_peak_C"] = np.array(t_peak[0])
    row: dict[str, Any] = {}
    e_h, e_d = float(m["harvested_power_W"].sum()), float(m["damper_power_W"].sum())
    row["harvested_power_W"] = e_h
    row["damper_power_W"] = e_d
    # η_g = P_g / P_d (Eq. 2.44), of the vehicle
    row["eta_g"] = e_h / e_d if e_d > 0 else math.nan
    alt = float(np.sum(meter.alternative_power_W(m["harvested_power_W"].tolist()))) if meter.time_s > 0 else e_h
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
    row["sim_time_s"] = float(plant.k * dt)
    row["wall_time_s"] = time.perf_counter() - t0
    return row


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
    rows = []
    for index, values in variants:
        out = run_variant(settings, values)
        rows.append({"variant": int(index), **dict(values), **out})
        if progress is not None:
            progress(float(values["duration_s"]))
    return rows
