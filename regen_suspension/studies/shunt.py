"""Shunt-resistance study of the regenerative corner in a quarter car (thesis §2.3.2, Fig. 2.14).

The front quarter car of Table 2.2 runs on an ISO 8608 road (class C, 35 km/h by
default) with the EHA corner as its damper; the machine phases are closed on a
shunt ``R_ext`` (power stage ``"shunt"`` of the Drive, Eq. 2.2–2.3). For every
``R_ext`` of the sweep the study reports

- mean harvested power ``P_g = 3/2·R_ext·(i_d² + i_q²)`` (Eq. 2.41) [W],
- mean damper power ``P_d = F·(ẋ_s − ẋ_u)`` (Eq. 2.42) [W] and ``η_g = P_g/P_d`` (Eq. 2.44),
- RMS of the ISO 2631 weighted body acceleration ``a_w`` (Eq. 2.45) [m/s²],
- RMS of the road-holding index ``η_rh`` (Eq. 2.46).

All ``R_ext`` variants run together as one batch of quarter cars on the same road
(common random numbers, so the curves are smooth in ``R_ext`` even for short runs);
the corners are stepped one by one through :class:`~regen_suspension.plant.corner.DamperAdapter`.
``rext_opt_ohm`` is the harvested-power maximum, refined by a parabola in
``log R_ext`` through the best sample and its neighbours.

JSON keys (contract): ``rext_opt_ohm``, ``harvested_power_max_W``, ``eta_g_at_opt``,
``rows`` (list of {``rext_ohm``, ``harvested_power_W``, ``damper_power_W``,
``eta_g``, ``weighted_accel_rms_mps2``, ``road_holding_rms``}), plus the run settings.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from regen_suspension.studies.optimum import peak_of

__all__ = ["ShuntStudyResult", "default_resistances", "plot_shunt_study", "run_shunt_study"]

FloatArray = NDArray[np.float64]


def default_resistances(n: int = 21, lo_ohm: float = 0.01, hi_ohm: float = 1.0) -> list[float]:
    """Log-spaced shunt resistances ``lo..hi`` [Ω], ``n`` values."""
    if n < 3:
        raise ValueError(f"n: need at least 3 resistances, got {n}")
    if not (0.0 < lo_ohm < hi_ohm and math.isfinite(hi_ohm)):
        raise ValueError(f"lo_ohm/hi_ohm: need 0 < lo < hi, got {lo_ohm}, {hi_ohm}")
    return [float(r) for r in np.geomspace(lo_ohm, hi_ohm, n)]


@dataclass
class ShuntStudyResult:
    """Rows of the sweep and the summary (JSON document of ``study shunt``)."""

    rows: list[dict[str, float]] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The JSON document of ``regen-suspension study shunt``."""
        return {**self.summary, "rows": self.rows}


class _HarvestRecorder:
    """Damper-protocol wrapper that accumulates each corner's load energy after ``k_settle`` steps."""

    def __init__(self, adapter: Any, k_settle: int) -> None:
        self.adapter = adapter
        self.k_settle = k_settle
        self.k = 0
        self.e_load0 = np.zeros(len(adapter.corners))

    def step(self, stroke_m: Any, stroke_velocity_mps: Any, dt_s: float) -> tuple[Any, Any]:
        if self.k == self.k_settle:
            self.e_load0 = np.array([c.e_load for c in self.adapter.corners])
        self.k += 1
        return self.adapter.step(stroke_m, stroke_velocity_mps, dt_s)

    def harvested_energy(self) -> FloatArray:
        """Load energy of each corner since the settle step [J], shape ``(n,)``."""
        return np.array([c.e_load for c in self.adapter.corners]) - self.e_load0


def run_shunt_study(
    resistances_ohm: Sequence[float] | None = None,
    *,
    calibration: str = "design",
    road_class: str = "C",
    speed_kmh: float = 35.0,
    duration_s: float = 60.0,
    settle_s: float = 3.0,
    dt_s: float = 0.002,
    seed: int = 1,
    corner: str = "front",
    fidelity: str = "fast",
    corner_factory: Callable[..., Any] | None = None,
    progress: Callable[[float, str], None] | None = None,
) -> ShuntStudyResult:
    """Run the Fig. 2.14 sweep (see the module docstring).

    Parameters
    ----------
    resistances_ohm
        Shunt resistances [Ω] (default :func:`default_resistances`, 21 values 0.01–1 Ω).
    calibration
        Corner calibration (``"design"`` as the thesis' preliminary model, or ``"prototype"``).
    road_class, speed_kmh
        ISO 8608 class and vehicle speed [km/h].
    duration_s, settle_s
        Simulated time [s] and the initial part left out of the statistics [s].
    dt_s
        Vehicle and corner step [s].
    seed
        Road seed.
    corner
        ``"front"`` or ``"rear"`` quarter car (Table 2.2).
    fidelity
        Corner fidelity (``"fast"``).
    corner_factory
        ``corner_factory(calibration=..., fidelity=...)`` instead of :meth:`Corner.from_config`.

    Raises
    ------
    ValueError
        Bad duration, step or resistance (naming the parameter).
    """
    from regen_suspension.physics import metrics
    from regen_suspension.physics.road import VehicleRoad
    from regen_suspension.physics.vehicle import load_quarter_car, simulate
    from regen_suspension.plant.corner import Corner, DamperAdapter

    rs = default_resistances() if resistances_ohm is None else [float(r) for r in resistances_ohm]
    if len(rs) < 1 or any(not (r > 0.0 and math.isfinite(r)) for r in rs):
        raise ValueError(f"resistances_ohm: need finite values > 0, got {resistances_ohm!r}")
    if not (dt_s > 0.0 and dt_s <= 0.01):
        raise ValueError(f"dt_s: must be in (0, 0.01] s, got {dt_s!r}")
    if not (math.isfinite(duration_s) and duration_s > settle_s >= 0.0):
        raise ValueError(f"duration_s: must exceed settle_s ({settle_s} s), got {duration_s!r}")
    if not (math.isfinite(speed_kmh) and speed_kmh > 0.0):
        raise ValueError(f"speed_kmh: must be > 0, got {speed_kmh!r}")
    veh = load_quarter_car(corner)
    n_steps = round(duration_s / dt_s)
    k0 = round(settle_s / dt_s)
    col = 2 if corner == "rear" else 0
    road1 = VehicleRoad.iso(road_class, speed_kmh / 3.6, duration_s, seed, dt_s=dt_s).heights(n_steps)[:, col]
    road = np.repeat(road1[:, None, None], len(rs), axis=1)  # (n+1, B, 1)
    corners = []
    for r in rs:
        if corner_factory is not None:
            c = corner_factory(calibration=calibration, fidelity=fidelity)
        else:
            c = Corner.from_config(calibration=calibration, fidelity=fidelity)
        c.set_power_stage("shunt", r)
        corners.append(c)
    rec = _HarvestRecorder(DamperAdapter(corners), k0)

    def prog(k: int, n: int) -> None:
        if progress is not None:
            progress(k / n, f"{k * dt_s:.0f}/{duration_s:.0f} s sim")

    res = simulate(
        veh,
        rec,
        road,
        dt_s,
        record=("damper_power_W", "a_body_mps2", "z_hub_m", "z_road_m"),
        progress=prog,
        progress_every=max(1, n_steps // 100),
    )
    t_avg = (n_steps - k0) * dt_s
    p_g = rec.harvested_energy() / t_avg
    # P_d = F·(ẋ_s − ẋ_u) (Eq. 2.42), mean after settling
    p_d = res["damper_power_W"][k0:, :, 0].mean(axis=0)
    a_w = metrics.weighted_rms(res["a_body_mps2"][:, :, 0], 1.0 / dt_s, settle_s=settle_s)
    eta_rh = metrics.road_holding(
        res["z_hub_m"][k0:, :, 0], res["z_road_m"][k0:, :, 0], veh.k_u[0], veh.params.m_s_kg, veh.params.m_u_kg
    )
    rh = metrics.road_holding_rms(eta_rh)
    rows = []
    for i, r in enumerate(rs):
        rows.append(
            {
                "rext_ohm": r,
                "harvested_power_W": float(p_g[i]),
                "damper_power_W": float(p_d[i]),
                # η_g = P_g / P_d (Eq. 2.44)
                "eta_g": float(p_g[i] / p_d[i]) if p_d[i] > 0 else math.nan,
                "weighted_accel_rms_mps2": float(a_w[i]),
                "road_holding_rms": float(rh[i]),
            }
        )
    # the P_g maximum, refined in log R_ext (the grid is log-spaced)
    r_opt = peak_of(rs, p_g, log=True)
    i_best = int(np.argmax(p_g))
    eta = np.array([row["eta_g"] for row in rows])
    summary = {
        "rext_opt_ohm": r_opt,
        "harvested_power_max_W": float(p_g[i_best]),
        "rext_best_sample_ohm": float(rs[i_best]),
        "eta_g_at_opt": float(eta[i_best]),
        "rext_eta_g_max_ohm": float(rs[int(np.nanargmax(eta))]) if np.any(np.isfinite(eta)) else math.nan,
        "damper_power_estimate_W": float(
            metrics.damper_power_estimate(_g_r(road_class), speed_kmh / 3.6, float(veh.k_u[0]))
        ),
        "calibration": calibration,
        "road_class": road_class,
        "speed_kmh": speed_kmh,
        "corner": corner,
        "duration_s": duration_s,
        "settle_s": settle_s,
        "dt_s": dt_s,
        "seed": seed,
        "units": "powers in W, eta_g a fraction, a_w in m/s^2, eta_rh dimensionless",
        # the loss-split band of the inverter (studies.uncertainty) does not apply: no switching bridge
        "harvested_power_band_W": [float(p_g[i_best])] * 2,
        "eta_g_band": [float(eta[i_best])] * 2,
        "band_note": "closed: the shunt stage has no inverter, P_g = 3/2 R_ext |i|^2 (Eq. 2.41) has no loss split",
    }
    return ShuntStudyResult(rows, summary)


def _g_r(road_class: str) -> float:
    from regen_suspension.physics.road import iso_class

    return float(iso_class(road_class).G_r)


def plot_shunt_study(result: ShuntStudyResult, path: str) -> None:
    """The four indicators against ``R_ext`` (Fig. 2.14), saved to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = [row["rext_ohm"] for row in result.rows]
    panels = (
        ("harvested_power_W", "harvested power P_g [W]"),
        ("eta_g", "conversion efficiency eta_g [-]"),
        ("weighted_accel_rms_mps2", "weighted acceleration a_w RMS [m/s^2]"),
        ("road_holding_rms", "road-holding index eta_rh RMS [-]"),
    )
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    for ax, (key, label) in zip(axes.flat, panels, strict=False):
        ax.semilogx(r, [row[key] for row in result.rows], "o-")
        ax.axvline(result.summary["rext_opt_ohm"], color="k", ls="--", lw=0.8)
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.4)
    for ax in axes[1]:
        ax.set_xlabel("shunt resistance R_ext [ohm]")
    s = result.summary
    fig.suptitle(
        f"{s['corner']} quarter car, ISO {s['road_class']}, {s['speed_kmh']:g} km/h ({s['calibration']}): "
        f"P_g max at R_ext = {s['rext_opt_ohm']:.3f} ohm"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
