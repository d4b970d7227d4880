"""Markdown report, PNG plots (matplotlib Agg) and JSON of a road-test analysis."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from regen_suspension.bags.analysis import AnalysisResult

__all__ = ["write_report"]


def _f(x: Any, fmt: str = ".3g") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    if isinstance(x, float | int | np.floating):
        return format(float(x), fmt)
    return str(x)


def _plots(res: AnalysisResult, out: Path, emap: dict[str, Any] | None = None) -> dict[str, str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files: dict[str, str] = {}
    corners = list(res.corners)
    # 1. powers per corner and axle: damper and harvested power on their own axes, η_g with the band
    names = corners + [f"{a} axle" for a in res.axles]
    recs = [res.corners[c] for c in corners] + [res.axles[a] for a in res.axles]
    x = np.arange(len(names))
    colours = ["tab:blue"] * len(corners) + ["tab:purple"] * len(res.axles)
    pd = [r["power_suspension_mean_W"] for r in recs]
    pg = [r["power_regen_mean_W"] for r in recs]
    bands = [r.get("uncertainty") for r in recs]
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    axes[0].bar(x, pd, color=colours)
    axes[0].set_ylabel("mean suspension power P_d [W]")
    axes[0].set_title("Suspension (damper) power")
    if all(b is not None for b in bands):
        lo = [b["harvested_power_W"]["low"] for b in bands]  # type: ignore[index]
        hi = [b["harvested_power_W"]["high"] for b in bands]  # type: ignore[index]
        axes[1].bar(x, pg, color=colours, yerr=[np.subtract(pg, lo), np.subtract(hi, pg)], capsize=4)
        axes[1].set_title("Regenerated power (own scale), loss-split band")
    else:
        axes[1].bar(x, pg, color=colours)
        axes[1].set_title("Regenerated power (own scale)")
    axes[1].set_ylabel("mean regenerated power P_g [W]")
    axes[1].axhline(0.0, color="k", lw=0.6)
    eta = [r["eta_g"] for r in recs]
    if all(b is not None for b in bands):
        e_lo = [b["eta_g"]["low"] for b in bands]  # type: ignore[index]
        e_hi = [b["eta_g"]["high"] for b in bands]  # type: ignore[index]
        yerr = [np.subtract(eta, e_lo), np.subtract(e_hi, eta)]
        axes[2].errorbar(x, eta, yerr=yerr, fmt="o", color="k", capsize=4, label="η_g with the loss-split band")
    else:
        axes[2].plot(x, eta, "o", color="k", label="η_g")
    axes[2].set_ylabel("η_g = P_g / P_d [-]")
    finite = [v for v in eta if math.isfinite(v)]
    if finite:
        axes[2].set_ylim(min(0.0, *finite) - 0.02, max(*finite, 0.0) * 1.3 + 0.05)
    axes[2].ticklabel_format(axis="y", useOffset=False)
    axes[2].set_title("Conversion efficiency")
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.set_xticks(x, names, fontsize=8)
        ax.set_xlabel("corner / axle")
        ax.grid(True, axis="y", alpha=0.4)
    fig.suptitle(f"Road test: mean powers per corner and axle ({_f(res.summary.get('duration_s'))} s recorded)")
    fig.tight_layout()
    fig.savefig(out / "powers.png", dpi=90)
    plt.close(fig)
    files["powers"] = "powers.png"
    # 2. 1-DOF model vs measurement
    if res.model:
        from scipy.signal import welch

        fig, axes = plt.subplots(len(res.model), 2, figsize=(10, 2.6 * len(res.model)), squeeze=False)
        for row, (c, m) in enumerate(res.model.items()):
            t = m["t"]
            fs = 1.0 / np.median(np.diff(t))
            mid = t.size // 2
            w = slice(mid, min(t.size, mid + int(3 * fs)))  # 3 s: the cycles stay readable
            axes[row, 0].plot(t[w], m["a_body_measured"][w], lw=0.8, label="measured")
            axes[row, 0].plot(t[w], m["a_body_model"][w], lw=0.8, ls="--", label="1-DOF model")
            axes[row, 0].set_ylabel(f"{c} z̈_s [m/s²]")
            axes[row, 0].set_xlabel("time [s]")
            axes[row, 1].set_xlabel("frequency [Hz]")
            axes[row, 0].legend(fontsize=7)
            top = 0.0
            for key, lab in (("a_body_measured", "measured"), ("a_body_model", "model")):
                f, p = welch(m[key], fs=fs, nperseg=min(m[key].size, int(fs * 8)))  # Welch, 8 s segments
                keep = (f >= 0.25) & (f <= 20.0)
                axes[row, 1].loglog(f[keep], p[keep], lw=0.8, label=lab)
                top = max(top, float(np.max(p[keep]))) if keep.any() else top
            axes[row, 1].set_xlim(0.25, 20)
            if top > 0.0:
                axes[row, 1].set_ylim(top * 1e-5, top * 3)  # five decades below the peak, not 1e-24
            axes[row, 1].set_ylabel("PSD [(m/s²)²/Hz]")
            axes[row, 1].legend(fontsize=7)
        axes[-1, 0].set_xlabel("time [s]")
        axes[-1, 1].set_xlabel("frequency [Hz]")
        fig.suptitle("1-DOF body model driven by hub acceleration (20 Hz low-pass, bias removed)")
        fig.tight_layout()
        fig.savefig(out / "one_dof_model.png", dpi=90)
        plt.close(fig)
        files["one_dof_model"] = "one_dof_model.png"
    # 3. operating points on the force–speed plane over the efficiency map
    pts = [(c, s) for c, s in res.series.items() if "force" in s and "stroke_velocity" in s]
    if pts:
        fig, ax = plt.subplots(figsize=(7, 5))
        all_v, all_f, all_pg, all_pd = [], [], [], []
        for _c, s in pts:
            v = np.interp(s["force"].t, s["stroke_velocity"].t, s["stroke_velocity"].v)
            f = s["force"].v
            nan = np.full(f.shape, np.nan)
            have = "power_regen" in s and "power_suspension" in s
            all_v.append(np.abs(v))
            all_f.append(np.abs(f))
            all_pg.append(np.interp(s["force"].t, s["power_regen"].t, s["power_regen"].v) if have else nan)
            all_pd.append(np.interp(s["force"].t, s["power_suspension"].t, s["power_suspension"].v) if have else nan)
        v = np.concatenate(all_v)
        f = np.concatenate(all_f)
        p_g = np.concatenate(all_pg)
        p_d = np.concatenate(all_pd)
        if emap is not None:
            # the map where the bench has points, triangulated (no staircase edges where it ends)
            tri, zt = emap["triangulation"], emap["eta_t_percent_tri"]
            cs = ax.tricontourf(tri, np.clip(zt, -20, 60), levels=np.arange(-20, 61, 5), cmap="viridis")
            lines = ax.tricontour(tri, zt, levels=np.arange(0, 61, 10), colors="k", linewidths=0.6)
            ax.clabel(lines, fmt="%g %%", fontsize=7)
            fig.colorbar(cs, ax=ax, label=f"η_t [%] (model, {emap['calibration']} static bench §6.1)")
        elif np.isfinite(p_d).any():
            # per bin the energy ratio sum(P_dc)/sum(P_d) (a mean of instantaneous ratios blows up
            # where the damper power passes zero); bins with fewer than 4 samples or little damper
            # power are left empty
            vb = np.linspace(0, np.nanpercentile(v, 99.9) * 1.05 + 1e-9, 25)
            fb = np.linspace(0, np.nanpercentile(f, 99.9) * 1.05 + 1e-9, 25)
            ok = np.isfinite(p_g) & np.isfinite(p_d)
            e_g, _, _ = np.histogram2d(v[ok], f[ok], [vb, fb], weights=p_g[ok])
            e_d, _, _ = np.histogram2d(v[ok], f[ok], [vb, fb], weights=p_d[ok])
            cnt, _, _ = np.histogram2d(v[ok], f[ok], [vb, fb])
            with np.errstate(invalid="ignore", divide="ignore"):
                mean = np.where((cnt > 3) & (e_d > 1.0 * cnt), e_g / e_d, np.nan)
            mesh = ax.pcolormesh(vb, fb, 100 * mean.T, cmap="viridis", shading="flat", alpha=0.85, vmin=0.0, vmax=60.0)
            fig.colorbar(mesh, ax=ax, label="η_g per bin [%] = ΣP_dc / ΣP_d of its samples (from the bag)")
        step = max(1, v.size // 8000)
        # limits from the bulk of the points: one outlier must not squash the plot
        v_top = float(np.nanpercentile(v, 99.9)) * 1.05 if v.size else 0.5
        f_top = float(np.nanpercentile(f, 99.9)) * 1.05 if f.size else 500.0
        outside = int(np.sum((v > v_top) | (f > f_top)))
        label = f"operating points ({len(pts)} corners)" + (f"; {outside} beyond the axes" if outside else "")
        ax.scatter(v[::step], f[::step], s=1, c="k", alpha=0.25, label=label)
        ax.set_xlim(0.0, max(v_top, 1e-3))
        ax.set_ylim(0.0, max(f_top, 1.0))
        ax.set_xlabel("|piston speed| [m/s]")
        ax.set_ylabel("|damper force| [N]")
        ax.set_title(f"Operating points on the force–speed plane ({', '.join(c.upper() for c, _ in pts)})")
        ax.legend(fontsize=8, loc="upper left")
        fig.tight_layout()
        fig.savefig(out / "operating_points.png", dpi=90)
        plt.close(fig)
        files["operating_points"] = "operating_points.png"
    # 4. fault timeline, written also when there were none
    fig, ax = plt.subplots(figsize=(8, 1.8 + 0.4 * max(1, len({(f["corner"], f["name"]) for f in res.faults}))))
    end = res.summary.get("duration_s", 0.0)
    lanes: dict[tuple[str, str], list[float]] = {}
    for f in res.faults:
        lane = (str(f["corner"]), str(f["name"]))
        lanes.setdefault(lane, []).append(f["t_s"] if f["active"] else -f["t_s"])
    for i, (_lane, events) in enumerate(sorted(lanes.items())):
        start = None
        for ev in events:
            if ev >= 0 and start is None:
                start = ev
            elif ev < 0 and start is not None:
                ax.barh(i, -ev - start, left=start, color="tab:red")
                start = None
        if start is not None:
            ax.barh(i, end - start, left=start, color="tab:red")
    ax.set_yticks(range(len(lanes)), [f"{c} {n}" for c, n in sorted(lanes)])
    if not lanes:
        ax.text(0.5, 0.5, "no faults", transform=ax.transAxes, ha="center", va="center", fontsize=14, alpha=0.6)
        ax.set_yticks([])
    ax.set_xlim(0, max(end, 1e-3))
    ax.set_xlabel("time [s]")
    from matplotlib.patches import Patch

    ax.legend(handles=[Patch(color="tab:red", label="fault active")], fontsize=8, loc="upper right")
    ax.set_title("Fault timeline (active intervals)")
    fig.tight_layout()
    fig.savefig(out / "faults.png", dpi=90)
    plt.close(fig)
    files["faults"] = "faults.png"
    return files


def _write_atomic(path: Path, text: str) -> None:
    """Write under a temporary name, then rename: a full disk never leaves a half-written file."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_report(
    res: AnalysisResult,
    out_dir: str | os.PathLike[str],
    json_path: str | os.PathLike[str] | None = None,
    *,
    plots: bool = True,
    emap: dict[str, Any] | None = None,
) -> Path:
    """Write ``report.md``, the PNGs and ``analysis.json`` (or ``json_path``); returns the report path.

    ``emap`` (:func:`regen_suspension.studies.bench_static.efficiency_map`) is drawn under the operating points; without it the
    η_t of the bag itself is binned on the force–speed plane.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    doc = res.to_json()
    jp = Path(json_path) if json_path else out / "analysis.json"
    jp.parent.mkdir(parents=True, exist_ok=True)
    _write_atomic(jp, json.dumps(doc, indent=2) + "\n")
    files = _plots(res, out, emap) if plots else {}
    s = res.summary
    lines = [
        "# Road-test analysis",
        "",
        f"Bag `{s['bag']}`, signals from {s['mapping']}; {s['duration_s']:.1f} s at "
        f"{_f(s['speed_kmh'], '.1f')} km/h. Method: thesis §6.3 (1-DOF model of Eq. 6.14, road from Eq. 2.43).",
        "",
        "## Road identification",
        "",
        f"- identified road roughness **G_r = {_f(s['G_r'])} m/cycle**, ISO 8608 class **{s['road_class'] or '–'}**"
        " (G_r = ΣP_d / (π²·v·Σk_u))",
        f"- total mean suspension power {_f(s['power_suspension_total_W'])} W, regenerated {_f(s['power_regen_total_W'])} W, "
        f"η_g = {_f(s['eta_g'])}",
        f"- CO₂ saving estimate (Eq. 2.47): {_f(s.get('co2_saving_g_per_km'))} g/km",
    ]
    if "battery_power_mean_W" in s:
        lines.append(
            f"- battery: mean {_f(s['battery_voltage_mean_V'])} V, mean charging power {_f(s['battery_power_mean_W'])} W"
        )
    lines += [
        "",
        "## Corners",
        "",
        "| corner | P_g [W] | E_g [J] | P_d [W] | E_d [J] | η_g | G_r [m/cycle] | class | a_w rms [m/s²] | η_rh rms | c_est [N·s/m] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c, r in res.corners.items():
        lines.append(
            f"| {c} | {_f(r['power_regen_mean_W'])} | {_f(r['energy_regen_J'])} | {_f(r['power_suspension_mean_W'])} | "
            f"{_f(r['energy_suspension_J'])} | {_f(r['eta_g'])} | {_f(r.get('G_r'))} | {r.get('road_class', '–')} | "
            f"{_f(r.get('comfort_aw_rms_mps2'))} | {_f(r.get('road_holding_rms'))} | {_f(r.get('damping_estimate_Nspm'))} |"
        )
    lines += ["", "## Axles", "", "| axle | corners | P_g [W] | E_g [J] | P_d [W] | η_g |", "|---|---|---|---|---|---|"]
    for a, r in res.axles.items():
        lines.append(
            f"| {a} | {', '.join(r['corners'])} | {_f(r['power_regen_mean_W'])} | {_f(r['energy_regen_J'])} | "
            f"{_f(r['power_suspension_mean_W'])} | {_f(r['eta_g'])} |"
        )
    if "powers" in files:
        lines += ["", "![powers](powers.png)"]
    fits = {c: r["one_dof_model"] for c, r in res.corners.items() if "one_dof_model" in r}
    if fits:
        lines += [
            "",
            "## 1-DOF body model (Eq. 6.14) against the measured body acceleration",
            "",
            "Hub acceleration in, body acceleration out; both low-passed at 20 Hz with the bias removed; "
            "damper linearised at the estimated c.",
            "",
            "| corner | R² | NRMSE | correlation | resonance measured [Hz] | model [Hz] | sqrt(k_s/m_s)/2π [Hz] | stroke R² |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for c, fit in fits.items():
            lines.append(
                f"| {c} | {_f(fit['r2'])} | {_f(fit['nrmse'])} | {_f(fit['correlation'])} | {_f(fit['resonance_measured_Hz'])} | "
                f"{_f(fit['resonance_model_Hz'])} | {_f(fit['natural_frequency_Hz'])} | {_f(fit.get('stroke_r2'))} |"
            )
        lines += ["", "![1-DOF model](one_dof_model.png)"]
    if "operating_points" in files:
        lines += ["", "## Operating points", "", "![operating points](operating_points.png)"]
    lines += ["", "## Faults", ""]
    if res.faults:
        lines += ["| t [s] | corner | fault | state | value | threshold | source |", "|---|---|---|---|---|---|---|"]
        for f in res.faults:
            lines.append(
                f"| {f['t_s']:.2f} | {f['corner']} | {f['name']} | {'raised' if f['active'] else 'cleared'} | "
                f"{_f(f['value'])} | {_f(f['threshold'])} | {f['source']} |"
            )
    else:
        lines.append("No faults recorded.")
    if "faults" in files:
        lines += ["", "![faults](faults.png)"]
    if res.parameter_changes:
        lines += [
            "",
            "## Parameters changed during the recording",
            "",
            "The statistics above mix the settings before and after these changes (from `/parameter_events`).",
            "",
            "| t [s] | node | parameter | new value |",
            "|---|---|---|---|",
        ]
        for ch in res.parameter_changes:
            value = "(deleted)" if ch["change"] == "deleted" else ch["value"]
            lines.append(f"| {ch['t_s']:.2f} | {ch['node']} | {ch['parameter']} | {value} |")
    timing = s.get("lockstep_timing")
    if timing:
        lines += [
            "",
            "## Lockstep timing",
            "",
            f"Wall time of the vehicle's lockstep steps ({timing['steps']} steps, the first "
            f"{timing['skipped_steps']} left out) from the log times of the excitations and replies "
            "(`regen-suspension bag lockstep`).",
            "",
            "| span | median [µs] | p90 [µs] | p99 [µs] | max [µs] |",
            "|---|---|---|---|---|",
        ]
        from regen_suspension.bags.lockstep_timing import timing_rows

        for name, p in timing_rows(timing):
            lines.append(
                f"| {name} | {p['median_us']:.1f} | {p['p90_us']:.1f} | {p['p99_us']:.1f} | {p['max_us']:.1f} |"
            )
    if res.warnings:
        lines += ["", "## Notes", ""] + [f"- {w}" for w in res.warnings]
    report = out / "report.md"
    _write_atomic(report, "\n".join(lines) + "\n")
    return report
