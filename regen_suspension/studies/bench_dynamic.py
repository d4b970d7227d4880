"""Virtual dynamic test bench of the whole damper (thesis §6.2, Fig. 6.13–6.14).

The bench imposes a triangular displacement of ±45 mm (a square-wave velocity,
Fig. 6.13) at peak speeds 25–1000 mm/s for several damping settings. The
velocity reversals are ramped at the bench actuator's acceleration limit
(``accel_mps2``, assumed 30 m/s²; the reflected rotor inertia J/τ² ≈ 28 kg makes the reversal force ∝ acceleration). For each test the force–displacement loop
is recorded; the total conversion efficiency of a cycle is the electrical
(DC) work over the mechanical work (the loop area, ∮F dx) of the last cycle;
a test cavitates if any step of that cycle reached vapour pressure. The corner is
the static bench's (:func:`~regen_suspension.studies.bench_static.bench_corner`):
winding held at the bench temperature (300 K, Table 3.2, assumed), no thermal network.

JSON keys (contract): ``eta_t_best`` [%], ``eta_t_by_test`` (list of
{``speed_mmps``, ``ceq_mA_per_rpm``, ``eta_t``, ``eta_t_band``, ``work_mech_J``, ``work_dc_J``,
``work_dc_band_J``, ``cavitation``}), ``eta_t_best_band``, ``cavitation_by_speed_mmps``
({"<speed>": bool}). The bands are the cycle booked with both ends of the inverter-loss
split (:mod:`regen_suspension.studies.uncertainty`), ``[low, high]``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["DynamicBenchResult", "run_dynamic_bench", "triangle_cycle"]

DEFAULT_SPEEDS_MMPS: tuple[float, ...] = (25, 50, 100, 200, 300, 400, 500, 600, 800, 1000)
DEFAULT_CEQ: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0, 12.0)


@dataclass
class DynamicBenchResult:
    """Loops and per-test efficiencies of a dynamic-bench run."""

    calibration: str
    tests: list[dict[str, Any]] = field(default_factory=list)
    loops: dict[tuple[float, float], tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The JSON document of ``regen-suspension bench dynamic``."""
        return dict(self.summary)


def triangle_cycle(
    speed_mps: float, amplitude_m: float, accel_mps2: float, dt_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Midpoint stroke and velocity of one triangle cycle (start at -A moving up), shape (n,).

    The velocity ramps linearly through each reversal at ``accel_mps2``; the
    displacement is its exact integral, so each half covers 2·A.
    """
    t_r = speed_mps / accel_mps2  # ramp from 0 to v_pk
    half = 2.0 * amplitude_m / speed_mps + t_r  # v_pk·(T_h − t_r) = 2A
    period = 2.0 * half
    n = max(8, round(period / dt_s))
    h = period / n
    t = (np.arange(n) + 0.5) * h
    tau = np.mod(t, half)
    mag = speed_mps * np.minimum(1.0, np.minimum(tau, half - tau) / t_r)
    sign = np.where(t < half, 1.0, -1.0)
    v = sign * mag
    x = -amplitude_m + np.concatenate(([0.0], np.cumsum(v[:-1] * h))) + 0.5 * v * h
    return x, v


def run_dynamic_bench(
    calibration: str = "prototype",
    speeds_mmps: Sequence[float] = DEFAULT_SPEEDS_MMPS,
    ceqs_mA_per_rpm: Sequence[float] = DEFAULT_CEQ,
    *,
    amplitude_m: float = 0.045,
    accel_mps2: float = 30.0,
    dt_s: float = 5e-4,
    cycles: int = 2,
    fidelity: str = "fast",
    keep_loops: bool = True,
    corner_factory: Callable[..., Any] | None = None,
    progress: Callable[[float, str], None] | None = None,
) -> DynamicBenchResult:
    """Run the §6.2 triangle tests; the last of ``cycles`` cycles is evaluated."""
    from regen_suspension.studies.bench_static import bench_corner
    from regen_suspension.studies.uncertainty import LossSplitMeter, band

    res = DynamicBenchResult(calibration)
    total = len(speeds_mmps) * len(ceqs_mA_per_rpm)
    done = 0
    cav_by_speed: dict[str, bool] = {}
    for s_mm in speeds_mmps:
        v_pk = float(s_mm) / 1000.0
        x, v = triangle_cycle(v_pk, amplitude_m, accel_mps2, min(dt_s, 2e-3))
        h = (2.0 * (2.0 * amplitude_m / v_pk + v_pk / accel_mps2)) / x.size
        cav_any = False
        for ceq in ceqs_mA_per_rpm:
            if corner_factory is not None:
                corner = corner_factory(calibration=calibration, fidelity=fidelity)
            else:
                # the bench temperature (300 K of Table 3.2), as on the static bench
                corner = bench_corner(calibration, fidelity)
            corner.command("enable")
            corner.set_damping("constant_ceq", ceq_mA_per_rpm=float(ceq))
            # settle at the bottom of the stroke, then run the cycles
            for _ in range(50):
                corner.step(float(x[0]), 0.0, h)
            fs = np.empty(x.size)
            cav = False
            meter = LossSplitMeter(1, calibration)
            for c in range(cycles):
                last = c == cycles - 1
                if last:
                    corner.reset_energies()
                for k in range(x.size):
                    o = corner.step(float(x[k]), float(v[k]), h)
                    if last:
                        fs[k] = o.force
                        cav = cav or o.cavitation
                        meter.record((o,), h)
            w_mech = o.energy_mechanical
            w_dc = o.energy_dc
            eta = 100.0 * w_dc / w_mech if w_mech > 0 else math.nan
            # the same cycle booked with the speed end of the inverter-loss split (studies.uncertainty)
            w_dc_alt = meter.alternative_power_W([w_dc / meter.time_s])[0] * meter.time_s
            eta_b = band(eta, 100.0 * w_dc_alt / w_mech if w_mech > 0 else math.nan)
            res.tests.append(
                {
                    "speed_mmps": float(s_mm),
                    "ceq_mA_per_rpm": float(ceq),
                    "eta_t": eta,
                    "work_mech_J": w_mech,
                    "work_dc_J": w_dc,
                    "work_dc_band_J": [min(w_dc, w_dc_alt), max(w_dc, w_dc_alt)],
                    "eta_t_band": [eta_b["low"], eta_b["high"]],
                    "work_loop_J": float(np.sum(fs * v) * h),
                    "peak_force_N": float(np.max(np.abs(fs))),
                    "cavitation": bool(cav),
                }
            )
            if keep_loops:
                res.loops[(float(s_mm), float(ceq))] = (x.copy(), fs)
            cav_any = cav_any or cav
            done += 1
            if progress is not None:
                progress(done / total, f"{s_mm:g} mm/s c_eq {ceq:g}")
        cav_by_speed[f"{float(s_mm):g}"] = cav_any
    etas = [t["eta_t"] for t in res.tests if math.isfinite(t["eta_t"])]
    best = max(res.tests, key=lambda t: t["eta_t"] if math.isfinite(t["eta_t"]) else -1.0)
    res.summary = {
        "calibration": calibration,
        "eta_t_best": float(best["eta_t"]),
        "eta_t_best_band": best["eta_t_band"],
        "eta_t_best_speed_mmps": best["speed_mmps"],
        "eta_t_best_ceq_mA_per_rpm": best["ceq_mA_per_rpm"],
        "eta_t_mean": float(np.mean(etas)) if etas else math.nan,
        "cavitation_by_speed_mmps": cav_by_speed,
        "eta_t_by_test": res.tests,
        "amplitude_m": amplitude_m,
        "accel_mps2": accel_mps2,
        "units": "efficiencies in percent",
    }
    return res


def plot_loops(result: DynamicBenchResult, path: str) -> None:
    """Force–displacement loops (Fig. 6.14) for several c_eq, cavitating cycles dashed, and η_t per test.

    One loop panel per damping setting (at most four: the lowest, the middle, the best and
    the highest), each with every peak speed; a cycle that reached vapour pressure is
    drawn dashed and labelled "cav.". The right panel gives η_t per test with the
    loss-split band, the cavitating tests as open markers.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ceqs = sorted({k[1] for k in result.loops})
    best = result.summary.get("eta_t_best_ceq_mA_per_rpm")
    if len(ceqs) > 4:
        pick = {ceqs[0], ceqs[-1], ceqs[len(ceqs) // 2]}
        if best in ceqs:
            pick.add(best)
        ceqs = sorted(pick)[:4]
    n = max(1, len(ceqs))
    fig = plt.figure(figsize=(4.6 * n + 5.5, 5.2))
    gs = fig.add_gridspec(1, n + 1, width_ratios=[1.0] * n + [1.15])
    cav = {(t["speed_mmps"], t["ceq_mA_per_rpm"]): t["cavitation"] for t in result.tests}
    speeds = sorted({k[0] for k in result.loops})
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.9, max(1, len(speeds))))
    for j, c in enumerate(ceqs):
        ax = fig.add_subplot(gs[0, j])
        for s_mm, col in zip(speeds, colours, strict=True):
            if (s_mm, c) not in result.loops:
                continue
            x, f = result.loops[(s_mm, c)]
            is_cav = cav.get((s_mm, c), False)
            ax.plot(
                1000 * x, f, color=col, ls="--" if is_cav else "-", lw=1.0,
                label=f"{s_mm:g} mm/s" + (" (cav.)" if is_cav else ""),
            )  # fmt: skip
        ax.set_xlabel("displacement [mm]")
        ax.set_ylabel("damper force [N] (+ rebound)")
        ax.set_title(f"c_eq = {c:g} mA/rpm" + (" (best η_t)" if c == best else ""))
        ax.grid(True, alpha=0.4)
        ax.legend(fontsize=6, loc="upper left")
    ax2 = fig.add_subplot(gs[0, n])
    for c in sorted({t["ceq_mA_per_rpm"] for t in result.tests}):
        ts = [t for t in result.tests if t["ceq_mA_per_rpm"] == c]
        xs = [t["speed_mmps"] for t in ts]
        (line,) = ax2.plot(xs, [t["eta_t"] for t in ts], "-", label=f"c_eq {c:g} mA/rpm")
        if all("eta_t_band" in t for t in ts):
            lo = [t["eta_t_band"][0] for t in ts]
            hi = [t["eta_t_band"][1] for t in ts]
            ax2.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.15)
        for t in ts:
            ax2.plot(
                [t["speed_mmps"]], [t["eta_t"]], "o", color=line.get_color(),
                mfc="none" if t["cavitation"] else line.get_color(),
            )  # fmt: skip
    ax2.plot([], [], "o", color="gray", mfc="none", label="cavitating cycle")
    ax2.fill_between([], [], [], color="gray", alpha=0.15, label="loss-split band")
    ax2.set_xlabel("peak piston speed [mm/s]")
    ax2.set_ylabel("total efficiency per cycle η_t [%]")
    ax2.set_title("η_t per test")
    ax2.legend(fontsize=7)
    ax2.grid(True, alpha=0.4)
    fig.suptitle(
        f"Dynamic bench (§6.2): {result.calibration}, triangle ±{1000 * result.summary.get('amplitude_m', 0.045):.0f} mm, "
        f"reversals at {result.summary.get('accel_mps2', 30.0):g} m/s², winding at the bench temperature (300 K)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
