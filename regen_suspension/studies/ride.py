"""Ride runs of the quarter or full car on a road: set-up, metrics summary and CSV columns.

Used by ``regen-suspension simulate`` and the studies; pure numpy (no rclpy).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from regen_suspension.physics import metrics
from regen_suspension.physics.road import TrackProfile, VehicleRoad
from regen_suspension.physics.vehicle import (
    CHANNELS,
    Damper,
    LinearDamper,
    LinearVehicle,
    MapDamper,
    QuarterCar,
    SimulationResult,
    load_full_car,
    load_quarter_car,
    simulate,
)
from regen_suspension.studies.uncertainty import LossSplitMeter, summary_band

__all__ = [
    "CSV_CHANNELS",
    "CornerDamper",
    "corner_summary",
    "csv_table",
    "file_speed_kmh",
    "parse_corner_damper",
    "parse_damper",
    "profile_from_csv",
    "road_inputs",
    "run_ride",
    "run_ride_corner",
    "summarize",
]

FloatArray = NDArray[np.float64]

# CSV column order (names are contracts; the full car adds _fl, _fr, _rl, _rr): the simulation's
# channels without the damper slope dF/dv (a coupling quantity, not a measurement)
CSV_CHANNELS: tuple[str, ...] = tuple(c for c in CHANNELS if c != "damper_slope_Nspm")


def parse_damper(spec: str) -> Damper:
    """Damper from a spec: ``linear:C`` (C in N·s/m, > 0) or ``map:FILE`` (CSV ``velocity_mps,force_N``).

    Raises
    ------
    ValueError
        With a reason, if the spec is malformed.
    """
    kind, _, value = spec.partition(":")
    if kind == "linear":
        try:
            c = float(value)
        except ValueError:
            raise ValueError(f"linear damping must be a number in N·s/m, got {value!r}") from None
        if not (math.isfinite(c) and c > 0):
            raise ValueError(f"linear damping must be > 0 N·s/m, got {value!r}")
        return LinearDamper(c)
    if kind == "map":
        try:
            data = np.genfromtxt(value, delimiter=",", names=True)
            return MapDamper(data["velocity_mps"], data["force_N"])
        except (OSError, ValueError, KeyError) as exc:
            raise ValueError(f"cannot read damper map {value!r}: {exc}") from None
    raise ValueError(f"unknown damper {spec!r} (expected linear:C or map:FILE)")


@dataclass(frozen=True)
class CornerDamper:
    """The EHA corner as the damper of a ride run (``--damper corner:CALIBRATION``)."""

    calibration: str
    fidelity: str = "fast"
    law: str = ""
    """``MODE[:VALUE]``; empty: the corners' default law."""


def parse_corner_damper(spec: str, law: str | None, fidelity: str) -> CornerDamper | None:
    """``corner:prototype`` / ``corner:design`` -> :class:`CornerDamper`; other specs -> ``None``.

    Raises
    ------
    ValueError
        An unknown calibration or law (one line), or ``law`` given for a passive damper.
    """
    from regen_suspension.plant.corner import CALIBRATIONS, FIDELITIES
    from regen_suspension.plant.corner_unit import parse_law

    kind, _, value = spec.partition(":")
    if kind != "corner":
        if law is not None:
            raise ValueError(f"a damping law needs the EHA corner (--damper corner:prototype), not {spec!r}")
        return None
    calibration = value or "prototype"
    if calibration not in CALIBRATIONS:
        raise ValueError(f"unknown corner calibration {calibration!r} (known: {', '.join(CALIBRATIONS)})")
    if fidelity not in FIDELITIES:
        raise ValueError(f"unknown fidelity {fidelity!r} (known: {', '.join(FIDELITIES)})")
    from regen_suspension.plant.corner_unit import default_law

    text = law or default_law()
    parse_law(text)
    return CornerDamper(calibration, fidelity, text)


def run_ride_corner(
    model: str,
    corner: str,
    damper: CornerDamper,
    road: VehicleRoad,
    duration_s: float,
    dt_s: float,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[SimulationResult, LinearVehicle, Any]:
    """A ride run with EHA corners: the plant's run loop on the quarter or full car.

    Returns the time series (the :func:`simulate` channels, damper power being each
    corner's own mechanical input), the vehicle and the plant's
    :class:`~regen_suspension.plant.run.Summary` (DC power, η_g per corner).
    """
    from regen_suspension.plant.corner_unit import CornerUnit, default_law, parse_law
    from regen_suspension.plant.run import CORNERS, RunConfig, VehiclePlant, run_plant

    vehicle: LinearVehicle = load_quarter_car(corner) if model == "quarter" else load_full_car()
    n_steps = max(round(duration_s / dt_s), 2)
    r = road_inputs(vehicle, road, n_steps)
    cfg = RunConfig(
        duration_s=n_steps * dt_s,
        dt_s=dt_s,
        calibration=damper.calibration,
        fidelity=damper.fidelity,
        damping=parse_law(damper.law or default_law()),
    )
    plant = VehiclePlant(cfg, eager_failsafe=False, vehicle=vehicle, road=r)
    names = CORNERS if vehicle.n_corners == len(CORNERS) else ("fl" if corner == "front" else "rl",)
    units = [CornerUnit.from_settings(cfg.calibration, cfg.fidelity, cfg.damping_of(c), True, (), c) for c in names]
    ch = {nme: np.zeros((plant.n_steps, vehicle.n_corners)) for nme in CSV_CHANNELS}
    # the two ends of the inverter-loss attribution (Table 6.2 does not separate them), studies.uncertainty
    meter = LossSplitMeter(len(units), cfg.calibration)

    def record(exc: Any, out: Any) -> None:
        k = plant.k
        meter.record((u.out for u in units), dt_s)
        ch["z_road_m"][k] = exc.road_m
        ch["z_body_m"][k] = exc.z_body_m
        ch["z_hub_m"][k] = exc.z_hub_m
        ch["v_body_mps"][k] = exc.v_body_mps
        ch["v_hub_mps"][k] = exc.v_hub_mps
        ch["a_body_mps2"][k] = exc.body_accel_mps2
        ch["a_hub_mps2"][k] = exc.hub_accel_mps2
        ch["stroke_m"][k] = exc.stroke_m
        ch["stroke_velocity_mps"][k] = exc.stroke_velocity_mps
        ch["damper_force_N"][k] = out.force
        ch["damper_power_W"][k] = out.power_damper
        ch["tyre_force_N"][k] = exc.tyre_force_N
        if progress is not None and k % 500 == 0:
            progress(k, plant.n_steps)

    summary = run_plant(plant, units, on_step=record)
    summary.extra["uncertainty"] = summary_band(summary, meter)
    res = SimulationResult(np.arange(plant.n_steps) * dt_s, ch, plant.state, dt_s)
    return res, vehicle, summary


def corner_summary(summary: Any, vehicle: LinearVehicle) -> dict[str, Any]:
    """The EHA figures of a corner ride run: DC (harvested) power, η_g, per-corner powers."""
    quarter = isinstance(vehicle, QuarterCar)
    p_dc = list(summary.mean_power_dc_W)
    p_d = list(summary.mean_power_damper_W)
    unc = summary.extra.get("uncertainty") or {}
    out: dict[str, Any] = {
        "harvested_power_mean_W": float(sum(p_dc)),
        "eta_g": float(summary.total_eta_g),
    }
    # uncertainty of the loss attribution: the same run booked with the speed-proportional loss
    for key in ("harvested_power_band_W", "eta_g_band"):
        if key in unc:
            out[key] = unc[key]
    if unc:
        out["uncertainty"] = {k: unc[k] for k in ("harvested_power_W", "eta_g", "method")}
    if quarter:
        out["damper_power_corner_W"] = float(p_d[0])
    else:
        for i, nme in enumerate(vehicle.corner_names):
            out[f"harvested_power_mean_W_{nme}"] = float(p_dc[i])
            out[f"damper_power_corner_W_{nme}"] = float(p_d[i])
            out[f"eta_g_{nme}"] = float(summary.eta_g[i])
    out["faults"] = dict(summary.faults)
    return out


def file_speed_kmh(path: str) -> float | None:
    """The speed a road CSV was made at [km/h], from its ``t_s`` and ``distance_m`` columns (else None).

    Raises
    ------
    ValueError
        Unreadable file, or time and distance that do not both increase.
    """
    try:
        data = np.genfromtxt(path, delimiter=",", names=True)
    except (OSError, ValueError) as exc:
        raise ValueError(f"cannot read {path!r}: {exc}") from None
    names = data.dtype.names or ()
    if "t_s" not in names or "distance_m" not in names:
        return None
    t = np.atleast_1d(np.asarray(data["t_s"], dtype=float))
    d = np.atleast_1d(np.asarray(data["distance_m"], dtype=float))
    if t.shape[0] < 2 or not (np.all(np.isfinite(t)) and np.all(np.isfinite(d))) or t[-1] <= t[0]:
        raise ValueError(f"{path!r}: t_s must increase over at least 2 finite rows")
    v = (d[-1] - d[0]) / (t[-1] - t[0])
    if not v > 0:
        raise ValueError(f"{path!r}: distance_m must increase with t_s")
    return float(v * 3.6)


def profile_from_csv(path: str, speed_mps: float) -> TrackProfile:
    """Two-track profile from a CSV with ``z_left_m`` (and ``z_right_m``) and ``distance_m`` or ``t_s``.

    ``t_s`` is turned into distance at ``speed_mps``. Outside the file the end values hold.
    """
    try:
        data = np.genfromtxt(path, delimiter=",", names=True)
    except (OSError, ValueError) as exc:
        raise ValueError(f"cannot read {path!r}: {exc}") from None
    names = data.dtype.names or ()
    if "z_left_m" not in names or ("distance_m" not in names and "t_s" not in names):
        raise ValueError(f"{path!r} needs columns z_left_m and distance_m or t_s (has {', '.join(names)})")
    d = data["distance_m"] if "distance_m" in names else data["t_s"] * speed_mps
    zl = data["z_left_m"]
    zr = data["z_right_m"] if "z_right_m" in names else zl
    d, zl, zr = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (d, zl, zr))
    if d.shape[0] < 2 or not np.all(np.isfinite(d)) or np.any(np.diff(d) <= 0):
        raise ValueError(f"{path!r}: distance must increase and have at least 2 rows")
    # mean spacing (rounded distances in a file would make the median drift along the grid)
    ds = float((d[-1] - d[0]) / (d.shape[0] - 1))
    grid = np.arange(d[0], d[-1] + 0.5 * ds, ds)
    return TrackProfile(
        ds, np.interp(grid, d, zl), np.interp(grid, d, zr), start_m=float(d[0]), periodic=False, description=path
    )


def road_inputs(vehicle: LinearVehicle, road: VehicleRoad, n_steps: int) -> FloatArray:
    """Road heights under the vehicle's corners, ``(n_steps + 1, n_corners)``.

    A quarter car named ``"rear"`` takes the rear-left wheel, otherwise the front-left one.
    """
    h = road.heights(n_steps)
    if isinstance(vehicle, QuarterCar):
        return h[:, 2:3] if vehicle.name == "rear" else h[:, 0:1]
    return h


def run_ride(
    model: str,
    corner: str,
    damper: Damper,
    road: VehicleRoad,
    duration_s: float,
    dt_s: float,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[SimulationResult, LinearVehicle]:
    """Simulate ``model`` (``"quarter"`` or ``"full"``) over ``duration_s`` seconds of ``road``."""
    vehicle: LinearVehicle = load_quarter_car(corner) if model == "quarter" else load_full_car()
    n_steps = max(round(duration_s / dt_s), 2)
    r = road_inputs(vehicle, road, n_steps)
    res = simulate(vehicle, damper, r, dt_s, progress=progress)
    return res, vehicle


def _corner_masses(vehicle: LinearVehicle) -> tuple[FloatArray, FloatArray]:
    if isinstance(vehicle, QuarterCar):
        return np.array([vehicle.params.m_s_kg]), np.array([vehicle.params.m_u_kg])
    return vehicle.corner_sprung_mass_kg, vehicle.corner_unsprung_mass_kg  # type: ignore[attr-defined]


def summarize(
    res: SimulationResult,
    vehicle: LinearVehicle,
    G_r: float | None,
    speed_mps: float,
    settle_s: float | None = None,
) -> dict[str, Any]:
    """Metrics of a run (after ``settle_s``, default min(5 s, 10 % of the run)).

    Quarter car: scalar values. Full car: the same keys with ``_fl``, ``_fr``, ``_rl``,
    ``_rr`` suffixes, plus ``damper_power_total_W``.
    """
    fs = 1.0 / res.dt_s
    duration = res.t_s.shape[0] * res.dt_s
    settle = min(5.0, 0.1 * duration) if settle_s is None else settle_s
    k0 = min(round(settle * fs), res.t_s.shape[0] - 1)
    ch = res.channels
    m_s, m_u = _corner_masses(vehicle)
    P = ch["damper_power_W"][k0:]
    eta = metrics.road_holding(ch["z_hub_m"][k0:], ch["z_road_m"][k0:], vehicle.k_u, m_s, m_u, vehicle.gravity_mps2)
    sws_rms, sws_peak = metrics.suspension_working_space(ch["stroke_m"][k0:])
    per: dict[str, FloatArray] = {
        "damper_power_mean_W": P.mean(axis=0),
        "weighted_accel_rms_mps2": metrics.weighted_rms(ch["a_body_mps2"], fs, settle_s=settle),
        "body_accel_rms_mps2": np.sqrt(np.mean(ch["a_body_mps2"][k0:] ** 2, axis=0)),
        "road_holding_rms": metrics.road_holding_rms(eta),
        "lift_off_fraction": metrics.lift_off_fraction(eta),
        "tyre_force_min_N": ch["tyre_force_N"][k0:].min(axis=0),
        "stroke_rms_m": sws_rms,
        "stroke_peak_m": sws_peak,
    }
    out: dict[str, Any] = {}
    if G_r is not None:
        per["damper_power_estimate_W"] = metrics.damper_power_estimate(G_r, speed_mps, vehicle.k_u)
        per["damper_power_ratio"] = per["damper_power_mean_W"] / per["damper_power_estimate_W"]
    ident_G, ident_cls = [], []
    for i in range(vehicle.n_corners):
        p_mean = float(per["damper_power_mean_W"][i])
        if p_mean > 0:
            g, c = metrics.identify_road(p_mean, speed_mps, float(vehicle.k_u[i]))
        else:
            g, c = float("nan"), ""
        ident_G.append(g)
        ident_cls.append(c)
    per["identified_G_r"] = np.array(ident_G)
    if isinstance(vehicle, QuarterCar):
        out.update({k: float(v[0]) for k, v in per.items()})
        out["identified_class"] = ident_cls[0]
    else:
        for k, v in per.items():
            for i, nme in enumerate(vehicle.corner_names):
                out[f"{k}_{nme}"] = float(v[i])
        for i, nme in enumerate(vehicle.corner_names):
            out[f"identified_class_{nme}"] = ident_cls[i]
        out["damper_power_total_W"] = float(per["damper_power_mean_W"].sum())
    out["settle_s"] = settle
    return out


def csv_table(res: SimulationResult, vehicle: LinearVehicle) -> tuple[list[str], FloatArray]:
    """Header and data of the run CSV: ``t_s`` then :data:`CSV_CHANNELS` (suffixed per corner for the full car)."""
    cols = [res.t_s]
    header = ["t_s"]
    quarter = isinstance(vehicle, QuarterCar)
    for nme in CSV_CHANNELS:
        arr = res.channels[nme]
        for i, cn in enumerate(vehicle.corner_names):
            header.append(nme if quarter else f"{nme}_{cn}")
            cols.append(arr[:, i])
    return header, np.column_stack(cols)
