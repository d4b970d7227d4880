"""``regen-suspension bench static|dynamic``: the virtual test benches of thesis §6.1 and §6.2."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from regen_suspension.commands.args import positive_float, positive_int

__all__ = ["register", "run_dynamic", "run_fit", "run_static"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "bench",
        help="virtual test benches of one corner (static §6.1, dynamic §6.2)",
        description="Virtual test benches of one EHA corner. 'static' sweeps the damping at "
        "constant pump flow and maps the four efficiencies (Table 6.2); 'dynamic' runs the "
        "±45 mm triangle tests and reports the efficiency per cycle and cavitation (§6.2.2). "
        "Efficiencies in the JSON are in percent.",
    )
    bsub = p.add_subparsers(dest="bench_command", metavar="BENCH")
    for name, helptext, func in (
        ("static", "static bench: efficiency maps in the force-speed plane (§6.1)", run_static),
        ("dynamic", "dynamic bench: triangle ±45 mm, 25-1000 mm/s (§6.2)", run_dynamic),
    ):
        q = bsub.add_parser(name, help=helptext, description=helptext)
        q.add_argument("--calibration", default="prototype", choices=("prototype", "design"))
        q.add_argument("--fidelity", default="fast", choices=("fast", "detailed"))
        q.add_argument("--json", metavar="FILE", help="write the results (JSON) here")
        q.add_argument("--plot", metavar="PNG", help="write the plot here")
        q.add_argument("--quiet", action="store_true", help="no progress line")
        if name == "static":
            q.add_argument(
                "--force-max",
                type=positive_float,
                default=None,
                help="force bound [N] (default 1400 for prototype as Table 6.2, 1000 for design as Fig. 6.8)",
            )
            q.add_argument("--speeds", type=positive_int, default=11, help="number of speeds in 0.3-0.8 m/s (11)")
            q.add_argument(
                "--fit-inverter-loss",
                action="store_true",
                help="instead of one run: refit the Table 6.2 inverter loss on this bench, both attributions "
                "(t_sw, the 'current' end used by the plant, and k_Omega with t_sw = 0, the 'speed' end of the "
                "uncertainty band) to the mean eta_e 78.3 % with the corner's pump losses and R(T) at the bench "
                "temperature (config/machine.yaml `bench`); prints the config values (about 30 s)",
            )
        else:
            q.add_argument(
                "--speeds-mmps",
                default="25,50,100,200,300,400,500,600,800,1000",
                help="comma-separated peak speeds [mm/s]",
            )
            q.add_argument("--ceq", default="1,2,4,8,12", help="comma-separated damping gains c_eq [mA/rpm]")
            q.add_argument("--accel", type=positive_float, default=30.0, help="reversal acceleration [m/s^2] (30)")
        q.set_defaults(func=func)

    def group_help(_args: argparse.Namespace) -> int:
        p.print_help(sys.stderr)
        return 2

    p.set_defaults(func=group_help)


def _floats(text: str, flag: str) -> list[float]:
    from regen_suspension.errors import UserError

    try:
        vals = [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise UserError(f"{flag}: expected comma-separated numbers, got {text!r}") from None
    if not vals or any(not (v > 0 and v < 1e6) for v in vals):
        raise UserError(f"{flag}: values must be > 0, got {text!r}")
    return vals


def _emit(doc: dict[str, Any], path: str | None) -> None:
    from regen_suspension.commands.args import atomic_output

    text = json.dumps(doc, indent=2, default=float)
    if path:
        with atomic_output(path, "--json") as tmp:
            tmp.write_text(text + "\n", encoding="utf-8")


def run_static(args: argparse.Namespace) -> int:
    import numpy as np

    if getattr(args, "fit_inverter_loss", False):
        return run_fit(args)

    from regen_suspension.progress import Progress
    from regen_suspension.studies.bench_static import plot_static_maps, run_static_bench

    with Progress(1.0, "bench static", "", enabled=not args.quiet) as prog:
        res = run_static_bench(
            args.calibration,
            np.linspace(0.3, 0.8, args.speeds),
            force_max_N=args.force_max,
            fidelity=args.fidelity,
            progress=lambda f, s: prog.update(f, s),
        )
    doc = res.to_json()
    _emit(doc, args.json)
    if args.plot:
        plot_static_maps(res, args.plot)
    m = doc["mean"]
    print(
        f"static bench ({args.calibration}): eta_t max {doc['eta_t_max']:.1f} % at "
        f"{doc['speed_at_max_mps']:.2f} m/s, {doc['force_at_max_N']:.0f} N "
        f"(eta_v {doc['eta_v_at_max']:.1f}, eta_hm {doc['eta_hm_at_max']:.1f}, eta_e {doc['eta_e_at_max']:.1f}); "
        f"means eta_v {m['eta_v']:.1f}, eta_hm {m['eta_hm']:.1f}, eta_e {m['eta_e']:.1f}, eta_t {m['eta_t']:.1f}; "
        f"min force at 0.5 m/s {doc['min_force_at_0p5_mps_N']:.0f} N"
    )
    if "band" in doc:
        b = doc["band"]["eta_t_max"]
        print(f"  loss-split band (current end .. speed end): eta_t max {b['low']:.1f}-{b['high']:.1f} %")
    return 0


def run_dynamic(args: argparse.Namespace) -> int:
    from regen_suspension.errors import UserError
    from regen_suspension.plant.corner_unit import check_damping
    from regen_suspension.progress import Progress
    from regen_suspension.studies.bench_dynamic import plot_loops, run_dynamic_bench

    speeds = _floats(args.speeds_mmps, "--speeds-mmps")
    ceqs = _floats(args.ceq, "--ceq")
    for c in ceqs:  # the constant_ceq law's own range, before the run
        reason = check_damping({"damping.mode": "constant_ceq", "damping.ceq": c})
        if reason:
            raise UserError(f"--ceq: {reason}")
    with Progress(1.0, "bench dynamic", "", enabled=not args.quiet) as prog:
        res = run_dynamic_bench(
            args.calibration,
            speeds,
            ceqs,
            accel_mps2=args.accel,
            fidelity=args.fidelity,
            keep_loops=bool(args.plot),
            progress=lambda f, s: prog.update(f, s),
        )
    doc = res.to_json()
    _emit(doc, args.json)
    if args.plot:
        plot_loops(res, args.plot)
    cav = ", ".join(f"{k}:{'yes' if v else 'no'}" for k, v in doc["cavitation_by_speed_mmps"].items())
    print(
        f"dynamic bench ({args.calibration}): eta_t best {doc['eta_t_best']:.1f} % "
        f"({doc['eta_t_best_speed_mmps']:g} mm/s, c_eq {doc['eta_t_best_ceq_mA_per_rpm']:g}; loss-split band "
        f"{doc['eta_t_best_band'][0]:.1f}-{doc['eta_t_best_band'][1]:.1f} %); cavitation {cav}"
    )
    return 0


def run_fit(args: argparse.Namespace) -> int:
    from regen_suspension.physics.machine import load_machine_config
    from regen_suspension.progress import Progress
    from regen_suspension.studies.bench_static import LOSS_FORMS, fit_inverter_loss

    cfg, _ = load_machine_config(args.calibration)
    current = {
        "inverter.switching_time_s": float(cfg["inverter"]["switching_time_s"]),
        "loss_split.speed_loss_W_per_radps": float(cfg.get("loss_split", {}).get("speed_loss_W_per_radps", 0.0)),
    }
    fits = []
    with Progress(1.0, "bench fit", "", enabled=not args.quiet) as prog:
        for k, form in enumerate(LOSS_FORMS):
            fits.append(fit_inverter_loss(args.calibration, form, fidelity=args.fidelity))
            prog.update((k + 1) / len(LOSS_FORMS), form)
    doc = {"calibration": args.calibration, "fits": fits, "config": current}
    _emit(doc, args.json)
    for f in fits:
        s = f["summary"]
        print(
            f"{f['form']:>7}: {f['parameter']} = {f['value']:.4g} (config {current[f['parameter']]:.4g}); "
            f"bench at {s['bench_temperature_C']:.2f} C, R {1e3 * s['phase_resistance_ohm']:.2f} mOhm: "
            f"eta_e mean {s['mean']['eta_e']:.1f} std {s['std']['eta_e']:.1f} min {s['min']['eta_e']:.1f} "
            f"at max {s['eta_e_at_max']:.1f} %; eta_t max {s['eta_t_max']:.1f} %, mean {s['mean']['eta_t']:.1f} %"
        )
    return 0
