"""Reports of a sweep: Pareto fronts, plots and the Markdown summary (``OUT/summary.md``, ``OUT/plots``).

Design factors (calibration, law and its parameters, power stage) are what an
engineer chooses; operating factors (road class, speed, road seed, duration) are
what the car meets. Per road class every design is one point: its metrics averaged
over the operating points of the sweep (speeds, seeds; for a random/LHS sweep each
variant is its own point). On those points:

* the Pareto front of harvested power (higher is better) against ISO 2631 comfort
  a_w (lower is better), and against road holding η_rh RMS (lower is better);
* the best compromise: the front point nearest the utopia point (highest power,
  lowest a_w) after scaling both to [0, 1] over the road class.

No rclpy here; matplotlib with the Agg backend.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from regen_suspension.studies.optimum import peak_of
from regen_suspension.studies.sweep_spec import FACTORS, SweepSpec, Variant

__all__ = [
    "DESIGN_FACTORS",
    "best_compromise",
    "design_points",
    "pareto_front",
    "plot_sweep",
    "write_summary",
]

DESIGN_FACTORS: tuple[str, ...] = (
    "calibration",
    "law",
    "ceq_mA_per_rpm",
    "coefficient_Nspm",
    "shunt_resistance_ohm",
    "skyhook_gain_Nspm",
    "groundhook_gain_Nspm",
    "power_stage",
)
METRICS: tuple[str, ...] = (
    "harvested_power_W",
    "harvested_power_low_W",
    "harvested_power_high_W",
    "damper_power_W",
    "eta_g",
    "eta_g_low",
    "eta_g_high",
    "comfort_aw_rms_mps2",
    "road_holding_rms",
    "sws_peak_m",
    "temperature_winding_peak_C",
    "fault_count",
)
LABELS = {
    "harvested_power_W": "harvested power P_g [W]",
    "damper_power_W": "damper power P_d [W]",
    "eta_g": "conversion efficiency eta_g [-]",
    "harvested_power_low_W": "P_g, low end of the loss-split band [W]",
    "harvested_power_high_W": "P_g, high end of the loss-split band [W]",
    "eta_g_low": "eta_g, low end of the loss-split band [-]",
    "eta_g_high": "eta_g, high end of the loss-split band [-]",
    "comfort_aw_rms_mps2": "ISO 2631 weighted acceleration a_w RMS [m/s²]",
    "road_holding_rms": "road-holding index eta_rh RMS [-]",
    "sws_peak_m": "peak |stroke| [m]",
    "calibration": "calibration",
    "law": "damping law",
    "ceq_mA_per_rpm": "c_eq [mA/rpm]",
    "coefficient_Nspm": "damping coefficient [N·s/m]",
    "shunt_resistance_ohm": "shunt resistance R_ext [ohm]",
    "skyhook_gain_Nspm": "skyhook gain [N·s/m]",
    "groundhook_gain_Nspm": "groundhook gain [N·s/m]",
    "power_stage": "power stage",
    "road_class": "ISO 8608 road class",
    "speed_kmh": "speed [km/h]",
    "seed": "road seed",
    "duration_s": "duration [s]",
}


def _design_label(values: Mapping[str, Any]) -> str:
    law = Variant(0, {k: values[k] for k in FACTORS if k in values}).law_text()
    return f"{values['calibration']} {law}"


def design_points(spec: SweepSpec, rows: Sequence[Mapping[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """Per road class, one point per design: metrics averaged over the operating points.

    For a random/LHS sweep every variant is its own point. Each point has ``label``,
    the design factor values, the mean :data:`METRICS`, ``n`` (variants averaged)
    and ``variants`` (their indices).
    """
    per: dict[str, dict[Any, list[Mapping[str, Any]]]] = {}
    grid = spec.sampling["method"] == "grid"
    for r in rows:
        key: Any = tuple(repr(r.get(f)) for f in DESIGN_FACTORS) if grid else r["variant"]
        per.setdefault(str(r["road_class"]), {}).setdefault(key, []).append(r)
    out: dict[str, list[dict[str, Any]]] = {}
    for road in sorted(per):
        pts = []
        for group in per[road].values():
            first = group[0]
            p: dict[str, Any] = {f: first[f] for f in DESIGN_FACTORS if f in first}
            if not grid:
                p.update({f: first[f] for f in ("speed_kmh", "seed", "duration_s") if f in first})
            p["label"] = _design_label(first)
            for m in METRICS:
                vals = np.array([float(g[m]) for g in group], dtype=float)
                p[m] = float(np.nanmean(vals)) if np.any(np.isfinite(vals)) else math.nan
            p["n"] = len(group)
            p["variants"] = [int(g["variant"]) for g in group]
            pts.append(p)
        out[road] = pts
    return out


def pareto_front(gain: Sequence[float] | NDArray[np.float64], cost: Sequence[float] | NDArray[np.float64]) -> list[int]:
    """Indices of the points not dominated (higher ``gain`` and lower ``cost`` are better), by cost."""
    g, c = np.asarray(gain, dtype=float), np.asarray(cost, dtype=float)
    ok = np.flatnonzero(np.isfinite(g) & np.isfinite(c))
    front = []
    for i in ok:
        dominated = np.any((g[ok] >= g[i]) & (c[ok] <= c[i]) & ((g[ok] > g[i]) | (c[ok] < c[i])))
        if not dominated:
            front.append(int(i))
    return sorted(front, key=lambda i: (c[i], -g[i]))


def best_compromise(points: Sequence[Mapping[str, Any]], cost: str = "comfort_aw_rms_mps2") -> int | None:
    """Index of the Pareto point (power vs ``cost``) nearest the utopia point after scaling to [0, 1]."""
    if not points:
        return None
    g = np.array([p["harvested_power_W"] for p in points], dtype=float)
    c = np.array([p[cost] for p in points], dtype=float)
    front = pareto_front(g, c)
    if not front:
        return None
    span_g = np.nanmax(g) - np.nanmin(g) or 1.0
    span_c = np.nanmax(c) - np.nanmin(c) or 1.0
    d = [math.hypot((np.nanmax(g) - g[i]) / span_g, (c[i] - np.nanmin(c)) / span_c) for i in front]
    return front[int(np.argmin(d))]


def _heat_axes(spec: SweepSpec) -> tuple[str, str] | None:
    """The two factors of a heat map: a grid with exactly two multi-valued factors (numbers preferred)."""
    if spec.sampling["method"] != "grid":
        return None
    multi = [f for f in spec.swept if len({repr(v.values[f]) for v in spec.variants}) > 1]
    if len(multi) == 2:
        return multi[0], multi[1]
    numeric = [f for f in multi if FACTORS[f] in ("float", "float0", "int") and f != "seed"]
    if len(numeric) == 2:
        return numeric[0], numeric[1]
    return None


def plot_sweep(spec: SweepSpec, rows: Sequence[Mapping[str, Any]], out_dir: str) -> list[str]:
    """Write the plots of a sweep into ``out_dir``; return their paths.

    ``pareto_<class>.png``: harvested power against comfort and against road holding,
    one point per design (colour: calibration), Pareto fronts marked, the best
    compromise ringed. ``heatmap.png`` for a grid over two factors (or two number
    factors; one row per combination of the others, at most 6).
    """
    import os

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(out_dir, exist_ok=True)
    paths: list[str] = []
    pts_by_road = design_points(spec, rows)
    title = spec.title or os.path.splitext(os.path.basename(spec.source or "sweep"))[0]
    model = (
        "front quarter car" if spec.corner == "front" else "rear quarter car" if spec.model == "quarter" else "full car"
    )
    cals = sorted({str(r["calibration"]) for r in rows})
    colours = {c: plt.get_cmap("tab10")(i) for i, c in enumerate(cals)}
    speeds = sorted({float(r["speed_kmh"]) for r in rows})
    sp = f"{speeds[0]:g} km/h" if len(speeds) == 1 else f"mean over {', '.join(f'{s:g}' for s in speeds)} km/h"
    if spec.sampling["method"] != "grid":
        sp = "each point one sample"
    for road, pts in pts_by_road.items():
        fig, axes = plt.subplots(1, 2, figsize=(13, 6.4))
        labelled: list[tuple[Any, list[Any]]] = []
        g = [p["harvested_power_W"] for p in pts]
        best = best_compromise(pts)
        for ax, cost in zip(axes, ("comfort_aw_rms_mps2", "road_holding_rms"), strict=True):
            c = [p[cost] for p in pts]
            for cal in cals:
                idx = [i for i, p in enumerate(pts) if str(p["calibration"]) == cal]
                ax.scatter([c[i] for i in idx], [g[i] for i in idx], s=28, color=colours[cal], label=cal, zorder=3)
            front = pareto_front(g, c)
            ax.plot(
                [c[i] for i in front], [g[i] for i in front], "k--", lw=1.2, marker="D", mfc="none", ms=9,
                label="Pareto front", zorder=4,
            )  # fmt: skip
            if best is not None and cost == "comfort_aw_rms_mps2":
                ax.scatter([c[best]], [g[best]], s=260, facecolors="none", edgecolors="red", lw=2, zorder=5,
                           label=f"best compromise: {pts[best]['label']}")  # fmt: skip
            notes = [
                ax.annotate(
                    pts[i]["label"], (c[i], g[i]), textcoords="offset points", xytext=(6, 4), fontsize=7, zorder=6
                )
                for i in (range(len(pts)) if len(pts) <= 12 else _front_labels(front, g))
            ]
            labelled.append((ax, notes))
            ax.set_xlabel(LABELS[cost] + " (lower is better)")
            ax.set_ylabel(LABELS["harvested_power_W"] + " (higher is better)")
            ax.grid(True, alpha=0.35)
            # below the axes: never over a point
            ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, frameon=False)
        axes[0].set_title("harvested power vs comfort")
        axes[1].set_title("harvested power vs road holding")
        head = title if "car" in title else f"{title}: {model}"
        fig.suptitle(f"{head}, ISO 8608 class {road}, {sp} ({len(pts)} designs)")
        fig.tight_layout()
        for ax, notes in labelled:
            _declutter(fig, ax, notes)
        path = os.path.join(out_dir, f"pareto_{road}.png")
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    one = _line_factor(spec)
    if one is not None:
        paths.append(_line_plot(spec, rows, one, os.path.join(out_dir, f"vs_{one}.png"), title, model))
    axes_pair = _heat_axes(spec)
    if axes_pair is not None:
        paths.append(_heatmap(spec, rows, axes_pair, os.path.join(out_dir, "heatmap.png"), title, model))
    return paths


def _front_labels(front: list[int], gain: Sequence[float], most: int = 12) -> list[int]:
    """The front points a crowded plot labels: all up to ``most``, else evenly spread ones with the
    highest-gain point always among them."""
    if len(front) <= most:
        return list(front)
    picks = {front[round(k * (len(front) - 1) / (most - 2))] for k in range(most - 1)}
    picks.add(max(front, key=lambda i: gain[i]))
    return sorted(picks)


def _declutter(fig: Any, ax: Any, notes: list[Any], tries: int = 20) -> None:
    """Move point labels that would overlap an earlier one upwards, each with a thin leader to its point.

    Greedy in display space, labels taken from the lowest point up: a label that overlaps one
    already placed is lifted just above it (at most ``tries`` times).
    """
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    to_pt = 72.0 / fig.dpi
    placed: list[Any] = []
    for note in sorted(notes, key=lambda n: (n.xy[1], n.xy[0])):
        dx, dy = note.xyann
        moved = False
        for _ in range(tries):
            box = note.get_window_extent(renderer)
            hit = next((p for p in placed if box.overlaps(p)), None)
            if hit is None:
                break
            dy += (hit.y1 - box.y0) * to_pt + 1.0
            note.xyann = (dx, dy)
            moved = True
        # a leader from the label's corner to its point (its own annotation: the label's box stays the text's)
        if moved:
            ax.annotate(
                "", note.xy, textcoords="offset points", xytext=(dx, dy), zorder=5,
                arrowprops={"arrowstyle": "-", "lw": 0.5, "color": "0.45", "shrinkA": 0, "shrinkB": 3},
            )  # fmt: skip
        placed.append(note.get_window_extent(renderer))


def _line_factor(spec: SweepSpec) -> str | None:
    """The design number factor (c_eq, R_ext, a gain) of a grid over it and at most two others, else None."""
    if spec.sampling["method"] != "grid":
        return None
    multi = [f for f in spec.swept if len({repr(v.values[f]) for v in spec.variants}) > 1]
    numeric = [f for f in multi if FACTORS[f] in ("float", "float0") and f in DESIGN_FACTORS]
    return numeric[0] if len(numeric) == 1 and len(multi) <= 3 else None


def _line_groups(spec: SweepSpec, rows: Sequence[Mapping[str, Any]], f: str) -> dict[str, list[Mapping[str, Any]]]:
    rest = [g for g in spec.swept if g != f and g != "seed"]
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault(", ".join(f"{r[g]}" for g in rest) or "all", []).append(r)
    return groups


def _line_plot(spec: SweepSpec, rows: Sequence[Mapping[str, Any]], f: str, path: str, title: str, model: str) -> str:
    import matplotlib.pyplot as plt

    shown = ("harvested_power_W", "eta_g", "comfort_aw_rms_mps2", "road_holding_rms")
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True)
    notes = []
    for name, group in sorted(_line_groups(spec, rows, f).items()):
        xs = sorted({float(r[f]) for r in group})
        means = {m: [float(np.mean([r[m] for r in group if float(r[f]) == x])) for x in xs] for m in shown}
        x_opt = peak_of(xs, means["harvested_power_W"])
        label = LABELS.get(f, f)
        at = f"P_g max at {label.split(' [')[0].split()[-1]} = {x_opt:.3g} {label.partition('[')[2].rstrip(']')}"
        notes.append(f"{name}: {at}" if name != "all" else at)
        unit = label.partition("[")[2].rstrip("]")
        for ax, m in zip(axes.flat, shown, strict=True):
            (line,) = ax.plot(xs, means[m], "o-", ms=4, label=name if name != "all" else "sweep (mean over its runs)")
            ax.axvline(
                x_opt,
                color=line.get_color() if name != "all" else "k",
                ls="--",
                lw=0.8,
                label=f"P_g maximum{f' ({name})' if name != 'all' else ''}: {x_opt:.3g} {unit}".rstrip(),
            )
    logx = min(float(r[f]) for r in rows) > 0 and max(float(r[f]) for r in rows) / min(float(r[f]) for r in rows) >= 20
    for ax, m in zip(axes.flat, shown, strict=True):
        ax.set_ylabel(LABELS[m])
        ax.grid(True, which="both", alpha=0.35)
        if logx:
            ax.set_xscale("log")
        ax.legend(fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel(LABELS.get(f, f))
    head = title if "car" in title else f"{title}: {model}"
    fig.suptitle(f"{head}\n{'; '.join(notes)} (dashed)", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _heatmap(
    spec: SweepSpec, rows: Sequence[Mapping[str, Any]], pair: tuple[str, str], path: str, title: str, model: str
) -> str:
    import matplotlib.pyplot as plt

    fx, fy = pair
    xs = sorted({r[fx] for r in rows}, key=lambda v: (isinstance(v, str), v))
    ys = sorted({r[fy] for r in rows}, key=lambda v: (isinstance(v, str), v))
    rest = [f for f in spec.swept if f not in pair and f != "seed"]
    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r[f] for f in rest), []).append(r)
    keys = sorted(groups, key=repr)[:6]
    shown = ("harvested_power_W", "comfort_aw_rms_mps2", "eta_g")
    fig, axes = plt.subplots(len(keys), len(shown), figsize=(5.2 * len(shown), 3.6 * len(keys) + 0.8), squeeze=False)
    for gi, key in enumerate(keys):
        for mi, m in enumerate(shown):
            grid = np.full((len(ys), len(xs)), np.nan)
            for yi, yv in enumerate(ys):
                for xi, xv in enumerate(xs):
                    vals = [float(r[m]) for r in groups[key] if r[fx] == xv and r[fy] == yv]
                    if vals:
                        grid[yi, xi] = float(np.nanmean(vals))
            ax = axes[gi][mi]
            cmap = "viridis_r" if m == "comfort_aw_rms_mps2" else "viridis"
            im = ax.imshow(grid, origin="lower", aspect="auto", cmap=cmap)
            lo, hi = np.nanmin(grid), np.nanmax(grid)
            for yi in range(len(ys)):
                for xi in range(len(xs)):
                    if np.isfinite(grid[yi, xi]):
                        # dark text on the bright end of the colour map, white on the dark end
                        u = (grid[yi, xi] - lo) / (hi - lo) if hi > lo else 0.5
                        bright = u > 0.55 if cmap == "viridis" else u < 0.45
                        ax.text(xi, yi, f"{grid[yi, xi]:.3g}", ha="center", va="center", fontsize=8,
                                color="k" if bright else "w")  # fmt: skip
            ax.set_xticks(range(len(xs)), [f"{v:g}" if isinstance(v, float) else str(v) for v in xs], fontsize=8)
            ax.set_yticks(range(len(ys)), [f"{v:g}" if isinstance(v, float) else str(v) for v in ys], fontsize=8)
            ax.set_xlabel(LABELS.get(fx, fx))
            ax.set_ylabel(LABELS.get(fy, fy))
            cb = fig.colorbar(im, ax=ax)
            cb.set_label(LABELS[m].replace(" (lower is better)", ""), fontsize=8)
            where = ", ".join(f"{f} {v}" for f, v in zip(rest, key, strict=True))
            ax.set_title(f"{LABELS[m].split(' [')[0]}" + (f"\n{where}" if where else ""), fontsize=9)
    head = title if "car" in title else f"{title}: {model}"
    fig.suptitle(f"{head}: yellow is better in every panel (a_w scale reversed); mean over road seeds", fontsize=12)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.5 / (3.6 * len(keys) + 0.8)))
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _fmt(v: Any, digits: int = 3) -> str:
    if isinstance(v, float):
        return "–" if not math.isfinite(v) else f"{v:.{digits}g}"
    return str(v)


def write_summary(spec: SweepSpec, rows: Sequence[Mapping[str, Any]], path: str, plots: Sequence[str] = ()) -> str:
    """The Markdown summary: the sweep, then per road class the best designs (returned and written)."""
    import os

    title = spec.title or os.path.splitext(os.path.basename(spec.source or "sweep"))[0]
    model = f"{spec.corner} quarter car" if spec.model == "quarter" else "full car"
    lines = [
        f"# Sweep: {title}",
        "",
        f"{len(rows)} variants, {model}, {spec.sampling['method']} sampling over "
        f"{', '.join(spec.swept)}; settle {spec.settle_s:g} s left out, dt {spec.dt_s * 1e3:g} ms, "
        f"{spec.fidelity} corner. Metrics after settling: P_g harvested (DC) power, P_d damper power "
        "[W], eta_g = P_g/P_d, a_w ISO 2631 weighted body acceleration RMS [m/s²], eta_rh road-holding "
        "RMS (full car: vehicle sums of power, corner means of a_w and eta_rh). Per road class each design "
        "is averaged over the sweep's speeds and road seeds.",
        "",
    ]
    counts: dict[str, int] = {}
    for r in rows:
        for item in filter(None, str(r["faults"]).split(",")):
            name, _, n = item.partition(":")
            counts[name] = counts.get(name, 0) + int(n or 1)
    if counts:
        listed = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
        hit = sum(1 for r in rows if int(r["fault_count"]))
        lines += [f"Fault flags raised in {hit} of {len(rows)} variants: {listed} (column `faults`).", ""]
    header = "| design | P_g [W] | P_d [W] | eta_g | a_w [m/s²] | eta_rh | peak stroke [mm] | variants |"
    rule = "|---|---:|---:|---:|---:|---:|---:|---:|"

    def row(p: Mapping[str, Any], note: str = "") -> str:
        return (
            f"| {p['label']}{note} | {_fmt(p['harvested_power_W'])} | {_fmt(p['damper_power_W'])} | "
            f"{_fmt(p['eta_g'])} | {_fmt(p['comfort_aw_rms_mps2'])} | {_fmt(p['road_holding_rms'])} | "
            f"{_fmt(1e3 * p['sws_peak_m'])} | {p['n']} |"
        )

    for road, pts in design_points(spec, rows).items():
        lines += [f"## ISO 8608 class {road}", ""]
        g = [p["harvested_power_W"] for p in pts]
        best = best_compromise(pts)
        top = int(np.nanargmax(g)) if np.any(np.isfinite(g)) else None
        comfy = int(np.nanargmin([p["comfort_aw_rms_mps2"] for p in pts]))
        holding = int(np.nanargmin([p["road_holding_rms"] for p in pts]))
        lines += [header, rule]
        if best is not None:
            lines.append(row(pts[best], " — **best compromise** (P_g vs a_w)"))
        if top is not None:
            lines.append(row(pts[top], " — most power"))
        lines.append(row(pts[comfy], " — most comfort"))
        cals = sorted({str(p["calibration"]) for p in pts})
        if len(cals) > 1:
            for cal in cals:
                sub = [p for p in pts if str(p["calibration"]) == cal]
                b = best_compromise(sub)
                if b is not None:
                    lines.append(row(sub[b], f" — best compromise of the {cal} corner"))
        lines.append(row(pts[holding], " — best road holding"))
        front = pareto_front(g, [p["comfort_aw_rms_mps2"] for p in pts])
        lines += ["", f"Pareto front, P_g vs a_w ({len(front)} of {len(pts)} designs):", "", header, rule]
        lines += [row(pts[i]) for i in front[:12]]
        lines.append("")
    one = _line_factor(spec)
    if one is not None:
        lines += [f"## Optimum over {one}", ""]
        for name, group in sorted(_line_groups(spec, rows, one).items()):
            xs = sorted({float(r[one]) for r in group})
            pg = [float(np.mean([r["harvested_power_W"] for r in group if float(r[one]) == x])) for x in xs]
            where = "" if name == "all" else f" ({name})"
            lines.append(
                f"- harvested power maximum{where}: {max(pg):.3g} W at {one} = {peak_of(xs, pg):.3g} "
                f"(best sample {xs[int(np.argmax(pg))]:.3g}; parabola through it and its neighbours)"
            )
        lines.append("")
    if plots:
        lines += ["## Plots", ""] + [f"- [{os.path.basename(p)}](plots/{os.path.basename(p)})" for p in plots] + [""]
    text = "\n".join(lines)
    tmp = f"{path}.tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)
    return text
