"""The figures gallery (``regen-suspension figures``): every figure of the project from one set of runs.

Runs (all seeded, all through the same corner and run loop as every other command):

* the static bench (:func:`regen_suspension.studies.bench_static.run_static_bench`) →
  ``efficiency_map.png`` (labelled contours, η_t 20-50 % colour range, optimum marked);
* the dynamic bench (:func:`regen_suspension.studies.bench_dynamic.run_dynamic_bench`)
  for several c_eq → ``loops.png`` (cavitating cycles dashed, η_t with its band);
* the one-at-a-time sensitivity (:func:`regen_suspension.studies.sensitivity.run_sensitivity`)
  → ``sensitivity.png`` (tornado of the η_g and comfort swings);
* one full-car road run (:func:`regen_suspension.plant.run.run_plant`, ISO class, speed,
  seed, the default law, one injected fault so the timeline has something to show) →
  ``powers.png`` (damper and harvested power on their own axes per corner and axle, η_g
  with the loss-split band), ``operating_points.png`` (one corner's force-speed points
  on an η_t map that covers them), ``timeline.png`` (control state and faults per
  corner; always written, "no faults" when there were none) and ``psd.png`` (road
  displacement PSD, Welch, log-log, with the ISO 8608 class bands; body-acceleration
  PSD, Welch, log-log).

:func:`make_gallery` writes each PNG under a temporary name and renames it;
:func:`gallery_markdown` is the page that shows them (``docs/gallery.md``).
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["FIGURES", "GalleryRun", "gallery_markdown", "make_gallery", "record_road_run"]

#: file name -> caption, in the gallery's order
FIGURES: dict[str, str] = {
    "psd.png": "Road displacement PSD (Welch, log-log) against the ISO 8608 class bands, and the body "
    "acceleration PSD above each corner, of the road run.",
    "powers.png": "Road run: mean damper power and harvested (DC) power per corner and axle on their own "
    "axes, and η_g = P_g/P_d with the loss-split band (switching-time end vs speed-proportional end).",
    "efficiency_map.png": "Static bench (§6.1, Table 6.2 map): η_v, η_hm, η_e, η_t with labelled contours, "
    "each on a colour range that resolves it, the η_t optimum marked.",
    "loops.png": "Dynamic bench (§6.2, Fig. 6.14): force-displacement loops for several c_eq (cavitating cycles "
    "dashed) and η_t per test with its loss-split band.",
    "operating_points.png": "Road run: one corner's force-speed operating points on the modelled η_t map, the "
    "map computed over the range the points cover.",
    "timeline.png": "Road run: control state of each corner (S1 READY, S2 EXECUTING, S3 FAULT) and the faults, "
    "over time; written also when there were none.",
    "sensitivity.png": "study sensitivity: the swing of road η_g and comfort when each calibration parameter goes "
    "to the ends of its assumed range, one at a time (front quarter car, ISO C, 50 km/h, 10 s, seed 1).",
}


@dataclass
class GalleryRun:
    """What the road-run figures need from one full-car run."""

    cfg: Any
    summary: Any
    t_s: np.ndarray
    velocity_mps: np.ndarray  # (n, 4) stroke velocity
    force_N: np.ndarray  # (n, 4)
    body_accel_mps2: np.ndarray  # (n, 4)
    state: np.ndarray  # (n, 4) control state 1/2/3
    faults: list[tuple[float, int, str]] = field(default_factory=list)  # (t, corner, name) when raised
    inject: tuple[str, ...] = ()


def record_road_run(
    road_class: str = "C",
    speed_kmh: float = 50.0,
    duration_s: float = 10.0,
    seed: int = 1,
    inject: tuple[str, ...] = ("rr:overcurrent@4+0.5",),
) -> GalleryRun:
    """The full-car run of the gallery with the per-step series its figures need."""
    from regen_suspension.faults import FAULT_NAMES
    from regen_suspension.plant.run import VehiclePlant, build_units, run_config_from_params, run_plant
    from regen_suspension.studies.uncertainty import LossSplitMeter, summary_band

    rv = {"road.class": road_class, "speed_kmh": speed_kmh, "duration": duration_s, "road.seed": seed}
    cfg = run_config_from_params("nodes", rv, {"fault_schedule": ",".join(inject)} if inject else None)
    plant = VehiclePlant(cfg, eager_failsafe=False)
    units = build_units(cfg)
    n, c = plant.n_steps, len(units)
    rec = {k: np.zeros((n, c)) for k in ("v", "f", "a", "s")}
    meter = LossSplitMeter(c, cfg.calibration)
    flags = [0] * c
    faults: list[tuple[float, int, str]] = []

    def on_step(exc: Any, out: Any) -> None:
        k = plant.k
        # the corners' step means (v̄, F̄): the reply's force is a linearisation at v_k
        rec["v"][k] = [u.out.stroke_velocity_mean if u.out is not None else math.nan for u in units]
        rec["f"][k] = [u.out.force_mean if u.out is not None else math.nan for u in units]
        rec["a"][k] = exc.body_accel_mps2
        for i, u in enumerate(units):
            o = u.out
            rec["s"][k, i] = o.control_state if o is not None else 1
            f = o.fault_flags if o is not None else 0
            if f & ~flags[i]:
                for code in range(32):
                    if f & ~flags[i] & (1 << code):
                        faults.append((k * plant.dt, i, FAULT_NAMES.get(code, str(code))))
            flags[i] = f
        meter.record((u.out for u in units), plant.dt)

    summary = run_plant(plant, units, on_step=on_step)
    summary.extra["uncertainty"] = summary_band(summary, meter)
    t = np.arange(n) * plant.dt
    return GalleryRun(cfg, summary, t, rec["v"], rec["f"], rec["a"], rec["s"], faults, tuple(inject))


def _save(fig: Any, path: Path) -> None:
    """Save a figure under a temporary name and rename it onto ``path``."""
    import matplotlib.pyplot as plt

    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}.png")
    try:
        fig.savefig(tmp, dpi=110)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
        plt.close(fig)


def _run_label(run: GalleryRun) -> str:
    cfg = run.cfg
    return (
        f"full car, ISO {cfg.road_class} at {cfg.speed_kmh:g} km/h, {cfg.duration_s:g} s, seed {cfg.seed}, "
        f"{cfg.calibration}, {cfg.damping['damping.mode']}"
    )


def plot_psd(run: GalleryRun, path: Path) -> None:
    """Road displacement PSD with the ISO 8608 bands, and the body-acceleration PSD (both Welch, log-log)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.signal import welch

    from regen_suspension.physics.road import estimate_psd, generate_profile, iso_classes

    cfg = run.cfg
    prof = generate_profile(cfg.road_class, max(300.0, cfg.speed_mps * cfg.duration_s), cfg.seed)
    n, G = estimate_psd(prof.left_m, prof.ds_m, segment_m=50.0)
    sel = (n >= 0.02) & (n <= 10.0)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5))
    classes = sorted(iso_classes().values(), key=lambda c: c.G_r)
    nn = np.geomspace(0.01, 10.0, 50)
    bounds = [math.sqrt(a.G_r * b.G_r) for a, b in itertools.pairwise(classes)]
    lo_edges = [classes[0].G_r / 2.0, *bounds]
    hi_edges = [*bounds, classes[-1].G_r * 2.0]
    cmap = plt.get_cmap("Greys")
    for j, (c, lo, hi) in enumerate(zip(classes, lo_edges, hi_edges, strict=True)):
        ax1.fill_between(nn, lo * nn**-2, hi * nn**-2, color=cmap(0.1 + 0.06 * (j % 2)), lw=0)
        ax1.text(0.0125, math.sqrt(lo * hi) * 0.0125**-2, c.name, fontsize=8, va="center", ha="center")
    ax1.loglog(n[sel], G[sel], color="tab:blue", lw=1.0, label=f"generated ISO {cfg.road_class}, Welch (50 m segments)")
    own = next(c for c in classes if c.name == cfg.road_class)
    ax1.loglog(nn, own.G_r * nn**-2, "k--", lw=1, label=f"class {own.name} G_d(n) = G_r n⁻²")
    ax1.set_xlim(0.01, 10.0)
    ax1.set_ylim(1e-10, 1e1)
    ax1.set_xlabel("spatial frequency n [cycle/m]")
    ax1.set_ylabel("displacement PSD G_d [m³/cycle]")
    ax1.set_title(f"Road profile (seed {cfg.seed}) against the ISO 8608 classes A-H")
    ax1.legend(fontsize=8, loc="upper right")
    ax1.grid(True, which="both", alpha=0.3)
    fs = 1.0 / (run.t_s[1] - run.t_s[0]) if run.t_s.size > 1 else 500.0
    names = ("FL", "FR", "RL", "RR")
    nper = int(min(run.body_accel_mps2.shape[0], 2 ** round(math.log2(max(fs * 4.0, 64)))))
    for i in range(run.body_accel_mps2.shape[1]):
        f, P = welch(run.body_accel_mps2[:, i], fs=fs, nperseg=nper)
        keep = (f >= 0.25) & (f <= 50.0)
        ax2.loglog(f[keep], P[keep], lw=1.0, label=names[i])
    ax2.axvspan(4.0, 8.0, color="tab:red", alpha=0.08, label="4-8 Hz (ISO 2631 most sensitive)")
    ax2.set_xlabel("frequency [Hz]")
    ax2.set_ylabel("body acceleration PSD [(m/s²)²/Hz]")
    ax2.set_title("Body acceleration above each corner (Welch, 4 s segments)")
    ax2.legend(fontsize=8)
    ax2.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"PSDs of the road run: {_run_label(run)}", fontsize=10)
    fig.tight_layout()
    _save(fig, path)


def plot_powers(run: GalleryRun, path: Path) -> None:
    """Damper and harvested power on their own axes, per corner and axle, and η_g with its band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = run.summary
    u = s.extra["uncertainty"]
    labels = ["FL", "FR", "RL", "RR", "front", "rear", "total"]
    p_d = [*s.mean_power_damper_W]
    p_d += [p_d[0] + p_d[1], p_d[2] + p_d[3], sum(p_d[:4])]
    bands = [c for c in u["corners"]] + [u["axles"]["front"], u["axles"]["rear"], u]
    p_g = [b["harvested_power_W"]["value"] for b in bands]
    p_lo = [b["harvested_power_W"]["low"] for b in bands]
    p_hi = [b["harvested_power_W"]["high"] for b in bands]
    e = [b["eta_g"]["value"] for b in bands]
    e_lo = [b["eta_g"]["low"] for b in bands]
    e_hi = [b["eta_g"]["high"] for b in bands]
    x = np.arange(len(labels))
    colours = ["tab:blue"] * 4 + ["tab:purple"] * 2 + ["tab:gray"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8))
    axes[0].bar(x, p_d, color=colours)
    axes[0].set_ylabel("mean damper power P_d [W]")
    axes[0].set_title("Damper (mechanical) power")
    yerr = [np.subtract(p_g, p_lo), np.subtract(p_hi, p_g)]
    axes[1].bar(x, p_g, color=colours, yerr=yerr, capsize=4, ecolor="k")
    axes[1].set_ylabel("mean harvested (DC) power P_g [W]")
    axes[1].set_title("Harvested power (own scale), loss-split band")
    axes[1].axhline(0.0, color="k", lw=0.6)
    axes[2].errorbar(
        x, e, yerr=[np.subtract(e, e_lo), np.subtract(e_hi, e)], fmt="o", capsize=4, color="k",
        label="η_g (plant: switching-time end) with the band",
    )  # fmt: skip
    axes[2].set_ylabel("η_g = P_g / P_d [-]")
    axes[2].set_title("Conversion efficiency η_g")
    axes[2].set_ylim(bottom=min(0.0, *e_lo) - 0.02)
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.set_xticks(x, labels)
        ax.set_xlabel("corner / axle / car")
        ax.grid(True, axis="y", alpha=0.4)
    from matplotlib.patches import Patch

    axes[0].legend(
        handles=[
            Patch(color=c, label=lab)
            for c, lab in (("tab:blue", "corner"), ("tab:purple", "axle"), ("tab:gray", "car"))
        ],
        fontsize=8,
    )
    fig.suptitle(f"Powers of the road run: {_run_label(run)}", fontsize=10)
    fig.tight_layout()
    _save(fig, path)


def plot_operating_points(run: GalleryRun, path: Path, corner: int = 0) -> None:
    """One corner's |F|-|v| points over an η_t map computed on the range they cover."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from regen_suspension.studies.bench_static import map_triangulation, run_static_bench

    v = np.abs(run.velocity_mps[:, corner])
    f = np.abs(run.force_N[:, corner])
    on = run.state[:, corner] == 2
    v_max = float(np.quantile(v, 0.995)) if v.size else 0.5
    f_max = float(np.quantile(f, 0.995)) if f.size else 500.0
    v_max, f_max = max(v_max, 0.05), max(f_max, 100.0)
    bench = run_static_bench(
        run.cfg.calibration,
        speeds_mps=np.linspace(0.02, v_max, 10),
        force_max_N=f_max,
        force_step_N=f_max / 40.0,
        n_ceq=24,
        ceq_max_mA_per_rpm=80.0,
    )
    fig, ax = plt.subplots(figsize=(8.5, 6))
    z = 100 * bench.maps["eta_t"]
    tri, zt = map_triangulation(bench.speeds_mps, bench.forces_N, z)
    levels = np.arange(-20, 61, 5)
    cs = ax.tricontourf(tri, np.clip(zt, -20, 60), levels=levels, cmap="viridis")
    lines = ax.tricontour(tri, zt, levels=np.arange(0, 61, 10), colors="k", linewidths=0.6)
    ax.clabel(lines, fmt="%g %%", fontsize=7)
    fig.colorbar(cs, ax=ax, label="modelled total efficiency η_t [%]")
    step = max(1, v.size // 4000)
    ax.plot(v[on][::step], f[on][::step], ".", ms=1.5, color="tab:red", alpha=0.5, label="S2 EXECUTING")
    if np.any(~on):
        ax.plot(v[~on][::step], f[~on][::step], ".", ms=2, color="white", alpha=0.8, label="bridge off (S1/S3)")
    # share of the points where the bench has a map (between its minimum and largest force)
    finder = tri.get_trifinder()
    inside = float(np.mean(finder(v, f) >= 0)) if v.size else math.nan
    ax.set_xlim(0.0, v_max * 1.02)
    ax.set_ylim(0.0, f_max * 1.02)
    ax.set_xlabel("|piston speed| [m/s]")
    ax.set_ylabel("|damper force| [N]")
    names = ("FL", "FR", "RL", "RR")
    ax.set_title(
        f"Operating points of {names[corner]}: {100 * inside:.1f} % inside the static-bench map "
        f"(drawn from its zero-current force up)\n{_run_label(run)}",
        fontsize=9,
    )
    ax.legend(fontsize=8, loc="upper left", markerscale=6)
    fig.tight_layout()
    _save(fig, path)


def plot_timeline(run: GalleryRun, path: Path) -> None:
    """Control state per corner over time with the faults marked; written also with no faults."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = ("FL", "FR", "RL", "RR")
    fig, ax = plt.subplots(figsize=(11, 3.8))
    colours = {1: "tab:gray", 2: "tab:green", 3: "tab:red"}
    labels = {1: "S1 READY (bridge off)", 2: "S2 EXECUTING", 3: "S3 FAULT"}
    seen: set[int] = set()
    dt = run.t_s[1] - run.t_s[0] if run.t_s.size > 1 else 0.002
    for i in range(run.state.shape[1]):
        s = run.state[:, i].astype(int)
        edges = np.flatnonzero(np.diff(s)) + 1
        starts = np.concatenate(([0], edges))
        ends = np.concatenate((edges, [s.size]))
        for a, b in zip(starts, ends, strict=True):
            st = int(s[a])
            ax.barh(
                i, (b - a) * dt, left=a * dt, color=colours.get(st, "k"), height=0.6,
                label=labels.get(st) if st not in seen else None,
            )  # fmt: skip
            seen.add(st)
    for t, i, name in run.faults:
        ax.plot([t], [i], marker="v", color="k", ms=9, ls="none")
        ax.annotate(name, (t, i + 0.35), fontsize=8, ha="left")
    if run.faults:
        ax.plot([], [], marker="v", color="k", ls="none", label="fault raised")
    else:
        ax.text(
            0.5, 0.5, "no faults", transform=ax.transAxes, ha="center", va="center", fontsize=14, alpha=0.6
        )  # fmt: skip
    ax.set_yticks(range(len(names)), names)
    ax.set_ylim(-0.6, len(names) - 0.2)
    ax.set_xlim(0.0, run.t_s[-1] + dt if run.t_s.size else 1.0)
    ax.set_xlabel("sim time [s]")
    ax.set_ylabel("corner")
    injected = f", injected {', '.join(run.inject)}" if run.inject else ""
    ax.set_title(f"State and fault timeline: {_run_label(run)}{injected}", fontsize=9)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=4)
    fig.tight_layout()
    _save(fig, path)


def make_gallery(
    out_dir: str | os.PathLike[str],
    *,
    quick: bool = False,
    calibration: str = "prototype",
    progress: Callable[[float, str], None] | None = None,
    inject: tuple[str, ...] = ("rr:overcurrent@4+0.5",),
) -> list[Path]:
    """Run the gallery's runs and write every figure of :data:`FIGURES` into ``out_dir``.

    ``quick`` shortens the runs (a 3 s road run, fewer bench points) for tests.
    Returns the paths written, in :data:`FIGURES` order.
    """
    from regen_suspension.studies.bench_dynamic import plot_loops, run_dynamic_bench
    from regen_suspension.studies.bench_static import plot_static_maps, run_static_bench

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    def tick(f: float, s: str) -> None:
        if progress is not None:
            progress(f, s)

    duration = 3.0 if quick else 12.0
    if quick:
        inject = tuple(i.replace("@4+", "@1+") for i in inject)
    tick(0.0, "road run")
    run = record_road_run(duration_s=duration, inject=inject)
    plot_psd(run, out / "psd.png")
    plot_powers(run, out / "powers.png")
    tick(0.3, "static bench")
    static = run_static_bench(calibration, np.linspace(0.3, 0.8, 6 if quick else 11))
    plot_static_maps(static, str(out / "efficiency_map.png.tmp.png"))
    (out / "efficiency_map.png.tmp.png").replace(out / "efficiency_map.png")
    tick(0.45, "dynamic bench")
    speeds = (100, 500, 1000) if quick else (50, 100, 200, 300, 500, 600, 800, 1000)
    ceqs = (4.0, 12.0) if quick else (1.0, 4.0, 12.0, 20.0)
    dyn = run_dynamic_bench(calibration, speeds, ceqs)
    plot_loops(dyn, str(out / "loops.png.tmp.png"))
    (out / "loops.png.tmp.png").replace(out / "loops.png")
    tick(0.8, "operating points")
    plot_operating_points(run, out / "operating_points.png")
    plot_timeline(run, out / "timeline.png")
    tick(0.85, "sensitivity")
    from regen_suspension.studies.sensitivity import PARAMETERS, plot_tornado, run_sensitivity

    params = [p for p in PARAMETERS if p.key in ("machine.inductance_H", "pump_losses.torque_viscous_Nmspr")]
    sens = run_sensitivity(calibration, duration_s=3.0 if quick else 10.0, parameters=params if quick else PARAMETERS)
    plot_tornado(sens, str(out / "sensitivity.png.tmp.png"))
    (out / "sensitivity.png.tmp.png").replace(out / "sensitivity.png")
    tick(1.0, "done")
    return [out / name for name in FIGURES]


def gallery_markdown(figure_dir: str, command: str) -> str:
    """The gallery page: each figure with its caption, paths relative to the page."""
    lines = [
        "<!-- generated by regen-suspension figures: do not edit, rerun the command -->",
        "# Figures gallery",
        "",
        f"Every figure of the project from one set of seeded runs, regenerated with `{command}`",
        "(the runs: `regen_suspension/studies/gallery.py`). Units are on every axis; each",
        "title says what was run. The road-run figures share one full-car run with one",
        "injected fault, so the timeline has an event to show.",
        "",
    ]
    for name, caption in FIGURES.items():
        title = name.removesuffix(".png").replace("_", " ")
        lines += [f"## {title}", "", caption, "", f"![{title}]({figure_dir}/{name})", ""]
    return "\n".join(lines)
