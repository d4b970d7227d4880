"""``regen-suspension bench static|dynamic``: the virtual test benches of thesis §6.1 and §6.2."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from regen_suspension.commands.args import positive_float, positive_int

__all__ = ["register", "run_dynamic", "run_static"]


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
    text = json.dumps(doc, indent=2, default=float)
    if path:
        with open(path, "w", encoding="utf-8") as f:
            f.write(text + "\n")


def run_static(args: argparse.Namespace) -> int:
    import numpy as np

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
    return 0


def run_dynamic(args: argparse.Namespace) -> int:
    from regen_suspension.progress import Progress
    from regen_suspension.studies.bench_dynamic import plot_loops, run_dynamic_bench

    speeds = _floats(args.speeds_mmps, "--speeds-mmps")
    ceqs = _floats(args.ceq, "--ceq")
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
        f"({doc['eta_t_best_speed_mmps']:g} mm/s, c_eq {doc['eta_t_best_ceq_mA_per_rpm']:g}); cavitation {cav}"
    )
    return 0
