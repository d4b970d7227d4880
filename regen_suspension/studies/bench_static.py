"""Virtual static test bench of the motor-pump unit (thesis §6.1, Fig. 6.1–6.8, Table 6.2).

Procedure of §6.1.1: an ideal positive-displacement source drives the gerotor at a
constant flow ``Q = A_p·v_p``; the damping gain ``c_eq`` is swept from zero; at
each point, after the transient, the pressure drop, flow, rotor speed and DC
power give Eq. 6.1–6.8. The points are mapped to the force–speed plane by
Eq. 3.19 (``F = A_p·ΔP``, ``v = Q/A_p``) and interpolated, along each speed, on
a uniform force grid from the minimum (zero-current) force up to ``force_max``;
the statistics of Table 6.2 are taken over that grid.

The bench holds the machine at the bench temperature (``bench.temperature_C`` in
``config/machine.yaml``: 300 K, the oil temperature of Table 3.2, **assumed**): the
winding resistance is R(T) of the corner's drive at that temperature and the thermal
network is off (a thermostatted bench), so every bench point sees the same machine.

Inverter-loss calibration (:func:`fit_inverter_loss`): the Table 6.2 electrical
efficiency leaves a loss beyond copper and conduction that the thesis does not split
into current- and speed-proportional parts. Both extreme attributions are fitted on
this bench, with the corner's own pump-loss model and R(T):

- ``"current"``: a switching time ``t_sw`` (P_sw = 3/π·f_sw·t_sw·V_dc·|i|), the one the
  plant uses (``inverter.switching_time_s``);
- ``"speed"``: t_sw = 0 and a speed-proportional loss P_Ω = k_Ω·|Ω| (hysteresis-like,
  ``loss_split.speed_loss_W_per_radps``), used for the uncertainty band of the
  harvested power (:mod:`regen_suspension.studies.uncertainty`).

JSON keys (contract): ``eta_t_max``, ``eta_v_at_max``, ``eta_hm_at_max``,
``eta_e_at_max``, ``speed_at_max_mps``, ``force_at_max_N``, ``mean`` / ``std`` / ``min`` /
``max`` {``eta_v``, ``eta_hm``, ``eta_e``, ``eta_t``}, ``min_force_at_0p5_mps_N``,
``bench_temperature_C``, ``phase_resistance_ohm``, ``band`` ({``eta_t_max``, ``eta_t_mean``,
``eta_e_mean``, ``eta_e_min``}: each ``{value, low, high}``, the loss-split band);
efficiencies in percent.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "DEFAULT_FORCE_MAX_N",
    "LOSS_FORMS",
    "StaticBenchResult",
    "bench_conditions",
    "bench_corner",
    "efficiency_map",
    "fit_inverter_loss",
    "map_triangulation",
    "plot_static_maps",
    "run_static_bench",
    "static_point",
]

#: The two extreme attributions of the Table 6.2 inverter loss (see the module docstring).
LOSS_FORMS: tuple[str, ...] = ("current", "speed")

# Force bound of the characterised area per calibration: Table 6.2 (1400 N), Fig. 6.8 (1000 N).
DEFAULT_FORCE_MAX_N: dict[str, float] = {"prototype": 1400.0, "design": 1000.0}

FloatArray = NDArray[np.float64]


@dataclass
class StaticBenchResult:
    """Maps and statistics of a static-bench run (efficiencies in percent)."""

    calibration: str
    speeds_mps: FloatArray
    forces_N: FloatArray  # grid, (n_force,)
    maps: dict[str, FloatArray]  # eta_v, eta_hm, eta_e, eta_t, each (n_speed, n_force), NaN outside
    points: list[dict[str, float]] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The JSON document of ``regen-suspension bench static``."""
        return dict(self.summary)


def bench_conditions(calibration: str = "prototype") -> dict[str, float]:
    """Bench conditions and Table 6.2 targets of ``bench`` in ``config/machine.yaml``.

    Returns ``temperature_C`` and the targets ``target_eta_e_mean`` etc. (fractions).

    Raises
    ------
    ConfigError
        Missing or non-numeric key (naming key and file).
    """
    from regen_suspension.errors import ConfigError
    from regen_suspension.physics.machine import load_machine_config

    cfg, src = load_machine_config(calibration)
    bench = cfg.get("bench")
    if not isinstance(bench, dict):
        raise ConfigError("missing mapping", "common.bench", src)
    out: dict[str, float] = {}
    for key in ("temperature_C", "target_eta_e_mean", "target_eta_e_std", "target_eta_e_min", "target_eta_e_at_max"):
        v = bench.get(key)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(f"expected a number, got {v!r}", f"common.bench.{key}", src)
        out[key] = float(v)
    return out


def bench_corner(
    calibration: str = "prototype",
    fidelity: str = "fast",
    *,
    temperature_C: float | None = None,
    machine_changes: dict[str, float] | None = None,
) -> Any:
    """The corner of :meth:`Corner.from_config` held at the bench temperature.

    The drive's winding resistance is R(``temperature_C``) (default the configured
    bench temperature) and the thermal network is off, so the temperature stays.
    ``machine_changes`` replaces :class:`MachineParams` fields (e.g. the switching time
    of a fit).
    """
    from regen_suspension.plant.corner import Corner

    corner = Corner.from_config(calibration=calibration, fidelity=fidelity)
    if machine_changes:
        from regen_suspension.plant.drive import Drive

        assert corner.machine_params is not None
        mp = corner.machine_params.with_changes(**machine_changes)
        corner = Corner(
            corner.config,
            Drive.create(mp, fidelity),
            corner.state_machine,
            rotor_inertia_kgm2=mp.rotor_inertia_kgm2,
            fidelity=fidelity,
            thermal=None,
            machine_params=mp,
        )
    corner.thermal = None
    t = bench_conditions(calibration)["temperature_C"] if temperature_C is None else float(temperature_C)
    corner.drive.set_winding_temperature(t)
    return corner


def _band_speed_loss(calibration: str) -> float:
    from regen_suspension.studies.uncertainty import speed_loss_W_per_radps

    return speed_loss_W_per_radps(calibration)


def _make_corner(
    calibration: str,
    fidelity: str,
    corner_factory: Callable[..., Any] | None,
    machine_changes: dict[str, float] | None = None,
    temperature_C: float | None = None,
) -> Any:
    if corner_factory is not None:
        return corner_factory(calibration=calibration, fidelity=fidelity)
    return bench_corner(calibration, fidelity, temperature_C=temperature_C, machine_changes=machine_changes)


def static_point(
    corner: Any,
    speed_mps: float,
    settle_s: float,
    dt_s: float,
    average_s: float,
    speed_loss_W_per_radps: float = 0.0,
    band_speed_loss_W_per_radps: float = 0.0,
) -> dict[str, float]:
    """Run the pump-only bench at ``speed_mps`` until settled; mean outputs over ``average_s``.

    ``speed_loss_W_per_radps`` subtracts a speed-proportional loss k_Ω·|Ω| from the DC
    power while the bridge conducts current (the ``"speed"`` loss attribution).
    ``band_speed_loss_W_per_radps`` > 0 adds the point booked with the other end of the
    split (switching loss given back, k_Ω·|Ω| taken): ``eta_e_speed_end``, ``eta_t_speed_end``.
    """
    q = corner.A_r * speed_mps
    n_settle = max(1, round(settle_s / dt_s))
    n_avg = max(1, round(average_s / dt_s))
    for _ in range(n_settle):
        corner.step_pump(q, dt_s)
    acc = dict.fromkeys(("dp", "q_g", "w", "t_m", "p_dc", "i_q", "p_sw"), 0.0)
    for _ in range(n_avg):
        o = corner.step_pump(q, dt_s)
        acc["dp"] += o.pressure_pump_delta
        acc["q_g"] += o.flow_pump
        acc["w"] += o.pump_speed
        acc["t_m"] += o.torque_machine
        acc["p_dc"] += o.power_dc
        acc["i_q"] += o.current_q
        acc["p_sw"] += o.power_loss_inverter_switching
    m = {k: v / n_avg for k, v in acc.items()}
    V_g = corner.V_g
    dp, q_g, w, t_m, p_dc = m["dp"], m["q_g"], m["w"], m["t_m"], m["p_dc"]
    if speed_loss_W_per_radps and abs(m["i_q"]) > 1e-3:
        p_dc -= speed_loss_W_per_radps * abs(w)
    nan = math.nan
    # Eq. 2.16-2.19 / 6.5-6.8
    eta_v = V_g * w / q_g if q_g > 0 else nan
    eta_hm = t_m / (V_g * dp) if dp > 0 else nan
    eta_e = p_dc / (t_m * w) if t_m * w > 1e-6 else nan
    eta_t = p_dc / (dp * q_g) if dp * q_g > 0 else nan
    alt: dict[str, float] = {}
    if band_speed_loss_W_per_radps:
        p_alt = p_dc + m["p_sw"] - (band_speed_loss_W_per_radps * abs(w) if abs(m["i_q"]) > 1e-3 else 0.0)
        alt = {
            "eta_e_speed_end": p_alt / (t_m * w) if t_m * w > 1e-6 else nan,
            "eta_t_speed_end": p_alt / (dp * q_g) if dp * q_g > 0 else nan,
        }
    return {
        **alt,
        "speed_mps": speed_mps,
        "force_N": corner.A_r * dp,
        "dp_Pa": dp,
        "omega_radps": w,
        "torque_machine_Nm": t_m,
        "power_dc_W": p_dc,
        "current_q_A": m["i_q"],
        "eta_v": eta_v,
        "eta_hm": eta_hm,
        "eta_e": eta_e,
        "eta_t": eta_t,
    }


def run_static_bench(
    calibration: str = "prototype",
    speeds_mps: Any = None,
    *,
    force_max_N: float | None = None,
    force_step_N: float = 20.0,
    n_ceq: int = 36,
    ceq_max_mA_per_rpm: float = 40.0,
    settle_s: float = 0.04,
    average_s: float = 0.01,
    dt_s: float = 1e-3,
    fidelity: str = "fast",
    corner_factory: Callable[..., Any] | None = None,
    progress: Callable[[float, str], None] | None = None,
    temperature_C: float | None = None,
    machine_changes: dict[str, float] | None = None,
    speed_loss_W_per_radps: float = 0.0,
) -> StaticBenchResult:
    """Run the §6.1 procedure and compute the four efficiency maps and Table 6.2 statistics.

    Parameters
    ----------
    calibration
        ``"prototype"`` or ``"design"``.
    speeds_mps
        Piston speeds of the driving flow (default 0.3..0.8 m/s, 11 values).
    force_max_N
        Upper force bound of the characterised area (default 1400 N for the prototype as
        Table 6.2, 1000 N for the design model as Fig. 6.8).
    n_ceq, ceq_max_mA_per_rpm
        The damping sweep: 0, then geometric up to ``ceq_max`` (stops at ``force_max``).
    temperature_C
        Winding temperature of the bench (default ``bench.temperature_C``, machine.yaml).
    machine_changes, speed_loss_W_per_radps
        Machine-parameter changes and a speed-proportional loss (the inverter-loss fit,
        :func:`fit_inverter_loss`).
    """
    speeds = np.linspace(0.3, 0.8, 11) if speeds_mps is None else np.asarray(speeds_mps, dtype=float)
    if force_max_N is None:
        force_max_N = DEFAULT_FORCE_MAX_N.get(calibration, 1400.0)
    if not (math.isfinite(force_max_N) and force_max_N > 0.0):
        raise ValueError(f"force_max_N: must be > 0, got {force_max_N!r}")
    if speeds.size < 1 or not np.all(np.isfinite(speeds) & (speeds > 0.0)):
        raise ValueError(f"speeds_mps: need finite speeds > 0, got {speeds_mps!r}")
    if n_ceq < 2:
        raise ValueError(f"n_ceq: need at least 2 damping settings, got {n_ceq!r}")
    corner = _make_corner(calibration, fidelity, corner_factory, machine_changes, temperature_C)
    corner.command("enable")
    ceqs = [0.0, *list(np.geomspace(0.05, ceq_max_mA_per_rpm, n_ceq - 1))]
    points: list[dict[str, float]] = []
    f_lo = 0.0
    grid = np.arange(0.0, force_max_N + 1e-9, force_step_N)
    names = ("eta_v", "eta_hm", "eta_e", "eta_t")
    # the loss-split band (studies.uncertainty): each point booked with the speed end too, unless
    # this run is itself a fit of one end
    k_band = 0.0 if (speed_loss_W_per_radps or machine_changes) else _band_speed_loss(calibration)
    alt_names = ("eta_e_speed_end", "eta_t_speed_end") if k_band else ()
    maps = {k: np.full((speeds.size, grid.size), np.nan) for k in (*names, *alt_names)}
    for i, v in enumerate(speeds):
        row: list[dict[str, float]] = []
        for j, ceq in enumerate(ceqs):
            corner.set_damping("constant_ceq", ceq_mA_per_rpm=float(ceq))
            pt = static_point(
                corner, float(v), settle_s if j else 3 * settle_s, dt_s, average_s, speed_loss_W_per_radps, k_band
            )
            pt["ceq_mA_per_rpm"] = float(ceq)
            if pt["force_N"] > force_max_N * 1.05 or not math.isfinite(pt["force_N"]):
                row.append(pt)
                break
            row.append(pt)
        points.extend(row)
        fs = np.array([p["force_N"] for p in row])
        order = np.argsort(fs)
        fs = fs[order]
        f_lo = fs[0]
        inside = (grid >= f_lo) & (grid <= min(fs[-1], force_max_N))
        for k in (*names, *alt_names):
            ys = np.array([row[o][k] for o in order], dtype=float)
            if k in ("eta_e", "eta_e_speed_end"):
                ys = np.where(np.isfinite(ys), ys, 1.0)  # null current: eta_e -> 1 (§6.1.2)
            ok = np.isfinite(ys)
            if ok.sum() >= 2:
                maps[k][i, inside] = np.interp(grid[inside], fs[ok], ys[ok])
        if progress is not None:
            progress((i + 1) / speeds.size, f"{v:.2f} m/s")
    et = maps["eta_t"]
    if np.all(np.isnan(et)):
        raise RuntimeError("static bench produced no valid points")
    idx = np.unravel_index(np.nanargmax(et), et.shape)
    # min force at 0.5 m/s with the bridge off (S1 READY: only the loss damping, §6.1.2)
    idle = _make_corner(calibration, fidelity, corner_factory, machine_changes, temperature_C)
    f_min_05 = static_point(idle, 0.5, 3 * settle_s, dt_s, average_s)["force_N"]
    summary = {
        "calibration": calibration,
        "eta_t_max": 100 * float(et[idx]),
        "eta_v_at_max": 100 * float(maps["eta_v"][idx]),
        "eta_hm_at_max": 100 * float(maps["eta_hm"][idx]),
        "eta_e_at_max": 100 * float(maps["eta_e"][idx]),
        "speed_at_max_mps": float(speeds[idx[0]]),
        "force_at_max_N": float(grid[idx[1]]),
        "mean": {k: 100 * float(np.nanmean(maps[k])) for k in names},
        "std": {k: 100 * float(np.nanstd(maps[k])) for k in names},
        "min": {k: 100 * float(np.nanmin(maps[k])) for k in names},
        "max": {k: 100 * float(np.nanmax(maps[k])) for k in names},
        "min_force_at_0p5_mps_N": f_min_05,
        "speeds_mps": [float(s) for s in speeds],
        "force_range_N": [0.0, force_max_N],
        "n_points": len(points),
        "bench_temperature_C": float(corner.drive.winding_temperature),
        "phase_resistance_ohm": float(corner.drive.phase_resistance),
        "units": "efficiencies in percent",
    }
    if alt_names:
        from regen_suspension.studies.uncertainty import band

        alt_t, alt_e = maps["eta_t_speed_end"], maps["eta_e_speed_end"]
        summary["band"] = {
            "eta_t_max": band(100 * float(et[idx]), 100 * float(np.nanmax(alt_t))),
            "eta_t_mean": band(100 * float(np.nanmean(et)), 100 * float(np.nanmean(alt_t))),
            "eta_e_mean": band(100 * float(np.nanmean(maps["eta_e"])), 100 * float(np.nanmean(alt_e))),
            "eta_e_min": band(100 * float(np.nanmin(maps["eta_e"])), 100 * float(np.nanmin(alt_e))),
            "method": "each point booked with both ends of the inverter-loss split (studies.uncertainty)",
        }
    return StaticBenchResult(calibration, speeds, grid, maps, points, summary)


def map_triangulation(speeds_mps: Any, forces_N: Any, z: Any) -> tuple[Any, Any]:
    """A triangulation of a bench map's finite cells for ``tricontourf`` (no staircase edges) and its values.

    The map lives between each speed's minimum (zero-current) force and its largest force;
    triangles whose centroid falls outside that band (interpolated between the speeds)
    are masked, so the plot does not fill where the bench has no points.
    """
    from matplotlib.tri import Triangulation

    V, F = np.meshgrid(np.asarray(speeds_mps, dtype=float), np.asarray(forces_N, dtype=float), indexing="ij")
    ok = np.isfinite(z)
    tri = Triangulation(V[ok], F[ok])
    rows = [np.flatnonzero(ok[i]) for i in range(V.shape[0])]
    v_rows = np.array([V[i, 0] for i, r in enumerate(rows) if r.size])
    lo = np.array([F[i, r[0]] for i, r in enumerate(rows) if r.size])
    hi = np.array([F[i, r[-1]] for i, r in enumerate(rows) if r.size])
    vc = V[ok][tri.triangles].mean(axis=1)
    fc = F[ok][tri.triangles].mean(axis=1)
    tol = 0.5 * (F[0, 1] - F[0, 0]) if F.shape[1] > 1 else 0.0
    tri.set_mask((fc < np.interp(vc, v_rows, lo) - tol) | (fc > np.interp(vc, v_rows, hi) + tol))
    return tri, z[ok]


def plot_static_maps(result: StaticBenchResult, path: str) -> None:
    """The four efficiency maps in the force–speed plane (Fig. 6.3), saved to ``path``.

    Each map has its own colour range (η_t 20-50 %, where the map lives, not 0-100 %),
    labelled contour lines, the measured points' envelope (no staircase: the map is drawn
    only where the bench has points) and the η_t optimum marked on every panel.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5), sharex=True, sharey=True)
    titles = {
        "eta_v": "volumetric η_v",
        "eta_hm": "hydro-mechanical η_hm",
        "eta_e": "electrical η_e",
        "eta_t": "total η_t",
    }
    # colour ranges [%] that resolve each map (η_t: 20-50 %)
    ranges = {"eta_v": (60, 100), "eta_hm": (20, 80), "eta_e": (50, 100), "eta_t": (20, 50)}
    s = result.summary
    v_opt, f_opt = s.get("speed_at_max_mps"), s.get("force_at_max_N")
    for ax, (k, t) in zip(axes.flat, titles.items(), strict=False):
        z = 100 * result.maps[k]
        lo, hi = ranges[k]
        step = 2.5 if hi - lo <= 30 else 5.0
        levels = np.arange(lo, hi + 1e-9, step)
        tri, zt = map_triangulation(result.speeds_mps, result.forces_N, z)
        cs = ax.tricontourf(tri, np.clip(zt, lo, hi), levels=levels, cmap="viridis")
        lines = ax.tricontour(tri, zt, levels=levels[::2], colors="k", linewidths=0.6)
        ax.clabel(lines, fmt="%g %%", fontsize=7)
        fig.colorbar(cs, ax=ax, label=f"{t} [%]")
        if v_opt is not None and f_opt is not None:
            ax.plot(
                [v_opt], [f_opt], marker="*", ms=14, color="red", mec="k", ls="none",
                label=f"η_t max {s['eta_t_max']:.1f} % ({v_opt:.2f} m/s, {f_opt:.0f} N)",
            )  # fmt: skip
            ax.legend(fontsize=7, loc="lower right")
        ax.set_title(f"{t}, {result.calibration} static bench")
        ax.set_xlabel("piston speed [m/s]")
        ax.set_ylabel("damper force [N]")
    fig.suptitle(
        f"Static bench (§6.1): {result.calibration}, winding at {s.get('bench_temperature_C', float('nan')):.2f} °C, "
        f"{len(result.speeds_mps)} speeds, force 0-{result.forces_N[-1]:.0f} N",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def efficiency_map(
    calibration: str, speed_max_mps: float | None = None, force_max_N: float | None = None
) -> dict[str, Any]:
    """Modelled η_t map of one corner on the force–speed plane (static bench of §6.1, coarse grid).

    By default 0.1-0.8 m/s and the calibration's force range; ``speed_max_mps`` and
    ``force_max_N`` widen it to cover a set of operating points (from 0.02 m/s then).
    Returns ``{"speeds_mps", "forces_N", "eta_t_percent" (n_speed, n_force), "calibration",
    "triangulation", "eta_t_percent_tri"}`` (the last two: :func:`map_triangulation` of the map).
    """
    if speed_max_mps is None and force_max_N is None:
        r = run_static_bench(calibration, speeds_mps=np.linspace(0.1, 0.8, 8), n_ceq=12, force_step_N=50.0)
    else:
        v_max = max(0.1, float(speed_max_mps or 0.8))
        f_max = max(200.0, float(force_max_N or DEFAULT_FORCE_MAX_N.get(calibration, 1400.0)))
        r = run_static_bench(
            calibration,
            speeds_mps=np.linspace(0.02, v_max, 10),
            force_max_N=f_max,
            force_step_N=f_max / 40.0,
            n_ceq=16,
            ceq_max_mA_per_rpm=80.0,
        )
    eta = np.asarray(r.maps["eta_t"], dtype=float)
    if np.nanmax(eta) <= 1.0:
        eta = 100.0 * eta
    tri, eta_tri = map_triangulation(r.speeds_mps, r.forces_N, eta)
    return {
        "speeds_mps": r.speeds_mps,
        "forces_N": r.forces_N,
        "eta_t_percent": eta,
        "calibration": calibration,
        # the map's finite cells as triangles (tricontourf: no staircase edges where the map ends)
        "triangulation": tri,
        "eta_t_percent_tri": eta_tri,
    }


def fit_inverter_loss(
    calibration: str = "prototype",
    form: str = "current",
    *,
    fidelity: str = "fast",
    xtol: float = 1e-4,
) -> dict[str, Any]:
    """Fit the Table 6.2 inverter loss on this bench (the calibration of ``inverter`` in machine.yaml).

    The unknown term is solved (Brent) so the bench's mean η_e over the Table 6.2 map
    equals ``bench.target_eta_e_mean`` (78.3 %), with the corner's pump-loss model and
    R(T) at the bench temperature.

    Parameters
    ----------
    form
        ``"current"``: switching time t_sw [s] (``inverter.switching_time_s``);
        ``"speed"``: t_sw = 0 and the speed-proportional loss k_Ω [W·s/rad]
        (``loss_split.speed_loss_W_per_radps``).
    xtol
        Relative tolerance of the fitted value.

    Returns
    -------
    dict
        ``form``, ``parameter`` (the config key), ``value``, the bench ``summary``
        at the fitted value and the targets.
    """
    import scipy.optimize

    if form not in LOSS_FORMS:
        raise ValueError(f"form: must be one of {', '.join(LOSS_FORMS)}, got {form!r}")
    targets = bench_conditions(calibration)
    target = 100.0 * targets["target_eta_e_mean"]

    def bench(x: float) -> dict[str, Any]:
        if form == "current":
            return run_static_bench(calibration, fidelity=fidelity, machine_changes={"switching_time_s": x}).summary
        return run_static_bench(
            calibration, fidelity=fidelity, machine_changes={"switching_time_s": 0.0}, speed_loss_W_per_radps=x
        ).summary

    def residual(x: float) -> float:
        return float(bench(x)["mean"]["eta_e"]) - target

    hi = 5e-6 if form == "current" else 0.2
    if residual(0.0) <= 0.0:
        raise RuntimeError(f"mean eta_e without the fitted loss is already below the target {target:.1f} %")
    while residual(hi) > 0.0:
        hi *= 2.0
    x = float(scipy.optimize.brentq(residual, 0.0, hi, xtol=xtol * hi * 1e-2, rtol=xtol))
    summary = bench(x)
    key = "inverter.switching_time_s" if form == "current" else "loss_split.speed_loss_W_per_radps"
    return {"form": form, "parameter": key, "value": x, "summary": summary, "targets": targets}
