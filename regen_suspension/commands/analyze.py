"""``regen-suspension analyze BAG``: the road-test analysis of thesis §6.3 with a report."""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Mapping
from typing import Any

from regen_suspension.commands.args import non_negative_float

__all__ = ["loss_split_deltas", "register", "run", "summary_band_from_bag"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "analyze",
        help="road-test analysis of a bag: powers, η_g, 1-DOF model fit, G_r/ISO class, comfort, CO₂, faults",
        description="Analyse a recorded road run (thesis §6.3): per corner and axle mean regenerated and "
        "suspension power, energy, η_g; the 1-DOF body model driven by hub acceleration against the measured "
        "body acceleration; G_r and ISO class from the mean suspension power (Eq. 2.43); ISO 2631 comfort, "
        "road holding, CO₂; operating points; fault timeline. Writes report.md, PNGs and analysis.json.",
    )
    p.add_argument("bag", help="bag directory or .mcap file")
    p.add_argument("--out", default="analysis", help="report directory (default ./analysis)")
    p.add_argument("--json", dest="json_path", metavar="FILE", help="JSON results file (default OUT/analysis.json)")
    p.add_argument(
        "--mapping",
        metavar="YAML",
        help="topic-mapping file pointing the analysis at other topics/fields; its key 'time' chooses the time "
        "base: header (default, the messages' header stamps) or log (receive times)",
    )
    p.add_argument("--vehicle", default="vehicle", help="vehicle config with the quarter-car values (default vehicle)")
    p.add_argument("--skip", type=non_negative_float, default=0.0, metavar="S", help="leave out the first S seconds")
    p.add_argument("--no-plots", action="store_true", help="JSON and Markdown only")
    p.add_argument(
        "--efficiency-map",
        choices=("prototype", "design", "bag"),
        default="prototype",
        help="background of the operating-point plot: the modelled η_t map of a calibration (static bench, "
        "~2 s) or, with 'bag', the bag's own η_g per force-speed bin (sum of DC power over sum of damper power "
        "of the samples in the bin; default prototype)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from regen_suspension.bags.analysis import analyze_bag, default_mapping, load_mapping
    from regen_suspension.bags.reader import Bag
    from regen_suspension.bags.report import write_report
    from regen_suspension.commands.args import check_output_dir, check_output_file
    from regen_suspension.errors import UserError
    from regen_suspension.studies.bench_static import efficiency_map

    t0 = time.perf_counter()
    mapping = load_mapping(args.mapping) if args.mapping else default_mapping()
    # output paths are checked before the analysis runs, not after it
    check_output_dir(args.out, "--out")
    if args.json_path:
        check_output_file(args.json_path, "--json")
    with Bag(args.bag) as bag:
        span_s = (bag.end_ns - bag.start_ns) * 1e-9
        if args.skip and args.skip >= span_s:
            raise UserError(f"--skip: {args.skip:g} s leaves nothing of the bag ({span_s:.3f} s long)")
        try:
            res = analyze_bag(bag, mapping, vehicle_config=args.vehicle, skip_s=args.skip)
        except ValueError as exc:
            raise UserError(f"analyze: {exc}") from None
        _add_band(bag, mapping, res, args.skip)
        _add_lockstep_timing(bag, res)
    emap = None
    if not args.no_plots and args.efficiency_map != "bag" and any("force" in s for s in res.series.values()):
        # the map covers the recorded operating points (99.5 % of them)
        import numpy as np

        sv = [s for s in res.series.values() if "force" in s and "stroke_velocity" in s]
        v_all = np.concatenate([np.abs(s["stroke_velocity"].v) for s in sv]) if sv else np.zeros(1)
        f_all = np.concatenate([np.abs(s["force"].v) for s in sv]) if sv else np.zeros(1)
        emap = efficiency_map(args.efficiency_map, float(np.quantile(v_all, 0.995)), float(np.quantile(f_all, 0.995)))
    try:
        report = write_report(res, args.out, args.json_path, plots=not args.no_plots, emap=emap)
    except OSError as exc:
        raise UserError(f"--out: cannot write the report to {args.out}: {exc.strerror or exc}") from None
    s = res.summary
    g = s["G_r"]
    print(
        f"road class {s['road_class'] or '?'} (G_r = {g:.3g} m/cycle), "
        if isinstance(g, float) and math.isfinite(g)
        else "road class ? (no speed or suspension power), ",
        end="",
    )
    print(f"P_g {s['power_regen_total_W']:.3g} W, P_d {s['power_suspension_total_W']:.3g} W, η_g {s['eta_g']:.3g}")
    if "uncertainty" in s:
        lo, hi = s["uncertainty"]["harvested_power_band_W"]
        print(f"loss-split band: P_g {lo:.3g}-{hi:.3g} W, η_g {s['uncertainty']['eta_g']['low']:.3g}-", end="")
        print(f"{s['uncertainty']['eta_g']['high']:.3g}")
    if res.parameter_changes:
        print(
            f"note: {len(res.parameter_changes)} parameter change(s) while recording (first: "
            f"{res.parameter_changes[0]['node']} {res.parameter_changes[0]['parameter']} at "
            f"{res.parameter_changes[0]['t_s']:.2f} s): the statistics mix the settings, listed in the report"
        )
    print(f"report: {report} ({time.perf_counter() - t0:.1f} s)")
    if args.json_path:
        print(f"json: {args.json_path}")
    return 0


def loss_split_deltas(bag: object, mapping: object, skip_s: float = 0.0) -> dict[str, float]:
    """Per corner the mean DC-power difference speed end - current end [W] from a bag's corner states.

    The mean of P_sw - k_Ω·|Ω| over the recorded samples where the bridge conducts
    (:func:`regen_suspension.studies.uncertainty.band_from_samples`); corners whose state
    lacks the fields are left out (empty for a bag without them).
    """
    from regen_suspension.bags.analysis import Signal, TopicMapping, _load
    from regen_suspension.bags.reader import BagError
    from regen_suspension.studies.uncertainty import band_from_samples, conducting_mask, speed_loss_W_per_radps

    assert isinstance(mapping, TopicMapping)
    k = speed_loss_W_per_radps("prototype")  # loss_split is common to both calibrations (one power stage)
    fields = {
        "p_sw": "power_loss_inverter_switching",
        "w": "pump_speed",
        "i_q": "current_q",
        "i_d": "current_d",
        "state": "control_state.value",
    }
    sigs: dict[str, dict[str, Signal]] = {}
    for c, m in mapping.corners.items():
        src = m.get("power_regen")
        if src is not None:
            sigs[c] = {n: Signal(src.topic, f) for n, f in fields.items()}
    try:
        loaded = _load(bag, TopicMapping(corners=sigs, source=mapping.source))[0]  # type: ignore[arg-type]
    except BagError:  # a mapped bag without the corner-state fields: no band, the analysis stands
        return {}
    out: dict[str, float] = {}
    for c, s in loaded.items():
        if set(s) != set(fields):
            continue
        keep = s["p_sw"].t >= skip_s
        on = conducting_mask(s["state"].v[keep], s["i_q"].v[keep], s["i_d"].v[keep])
        out[c] = band_from_samples(s["p_sw"].v[keep], s["w"].v[keep], on, k)
    return out


def summary_band_from_bag(bag_dir: str, summary: Mapping[str, Any]) -> dict[str, Any] | None:
    """The loss-split band of an ``up`` run summary, its deltas from the run's bag (None without them).

    The summary's own (exact) DC and damper powers per corner, plus the speed-end
    difference sampled from the recorded corner states.
    """
    from regen_suspension.bags.analysis import default_mapping
    from regen_suspension.bags.reader import Bag
    from regen_suspension.studies.uncertainty import band_document, speed_loss_W_per_radps
    from regen_suspension.topics import CORNERS

    with Bag(bag_dir) as bag:
        deltas = loss_split_deltas(bag, default_mapping())
    p_dc = [float(v) for v in summary.get("mean_power_dc_W", [])]
    p_d = [float(v) for v in summary.get("mean_power_damper_W", [])]
    if len(p_dc) != len(CORNERS) or set(deltas) != set(CORNERS):
        return None
    alt = [p + deltas[c] for p, c in zip(p_dc, CORNERS, strict=True)]
    how = "speed-end difference sampled from the bag's corner states"
    return band_document(p_dc, p_d, alt, speed_loss_W_per_radps("prototype"), how)


def _add_lockstep_timing(bag: Any, res: Any) -> None:
    """A bag of the vehicle's lockstep (its eight topics, one vehicle): where its steps went (``bag lockstep``)."""
    from regen_suspension.bags.lockstep_timing import lockstep_prefixes, lockstep_timing
    from regen_suspension.bags.reader import BagError
    from regen_suspension.plant.lockstep import STARTUP_STEPS

    if len(lockstep_prefixes(bag)) != 1:
        return
    try:
        timing = lockstep_timing(bag, skip_steps=STARTUP_STEPS)
    except BagError as exc:  # the physics above stands without it
        res.warnings.append(f"lockstep timing left out: {exc}")
        return
    if timing.steps:
        res.summary["lockstep_timing"] = timing.as_dict()


def _add_band(bag: object, mapping: object, res: object, skip_s: float) -> None:
    """The loss-split band of P_g and η_g (studies.uncertainty) per corner, axle and car from the bag."""
    import numpy as np

    from regen_suspension.studies.uncertainty import band_from_alternative, speed_loss_W_per_radps

    deltas = loss_split_deltas(bag, mapping, skip_s)
    summary, corners, axles = res.summary, res.corners, res.axles  # type: ignore[attr-defined]
    alt: dict[str, float] = {}
    for c, delta in deltas.items():
        if c not in corners:
            continue
        r = corners[c]
        alt[c] = r["power_regen_mean_W"] + delta
        r["uncertainty"] = band_from_alternative(r["power_regen_mean_W"], alt[c], r["power_suspension_mean_W"])
    if not alt:
        return
    for r in axles.values():
        members = [c for c in r["corners"] if c in alt]
        if members and len(members) == len(r["corners"]):
            r["uncertainty"] = band_from_alternative(
                r["power_regen_mean_W"], float(np.sum([alt[c] for c in members])), r["power_suspension_mean_W"]
            )
    if len(alt) == len(corners):
        k = speed_loss_W_per_radps("prototype")
        summary["uncertainty"] = band_from_alternative(
            summary["power_regen_total_W"], float(sum(alt.values())), summary["power_suspension_total_W"]
        )
        summary["uncertainty"]["method"] = (
            f"loss attribution of Table 6.2: current end (switching time) vs speed end (k_Omega = {k:g} W s/rad)"
        )
