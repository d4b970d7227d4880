"""``regen-suspension study sensitivity``: which calibration parameters move road η_g and comfort."""

from __future__ import annotations

import argparse
import json
import math

from regen_suspension.commands.args import positive_float

__all__ = ["register", "run"]


def register(study_sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from regen_suspension.commands.road import road_class_arg

    p = study_sub.add_parser(
        "sensitivity",
        help="rank the calibration parameters by their effect on road eta_g and comfort (one at a time, seeded)",
        description="One-at-a-time sensitivity: each fitted or assumed calibration parameter (pump losses, "
        "switching time, conduction resistance, inductance, inertia, piston friction, ambient) at the ends of "
        "its assumed range, the rest as configured, on the same seeded quarter-car ride with the plant's corner "
        "and the default damping law; the inverter-loss attribution from the base run's band. Prints the "
        "ranking, writes the rows as JSON and a tornado chart.",
    )
    p.add_argument("--calibration", choices=("prototype", "design"), default="prototype", help="(default prototype)")
    p.add_argument("--corner", choices=("front", "rear"), default="front", help="quarter car (default front)")
    p.add_argument("--road-class", type=road_class_arg, default="C", help="ISO 8608 class (default C)")
    p.add_argument("--speed", type=positive_float, default=50.0, help="km/h (default 50)")
    p.add_argument("--duration", type=positive_float, default=20.0, help="simulated s per run (default 20, > 2)")
    p.add_argument("--seed", type=int, default=1, help="road seed (default 1)")
    p.add_argument(
        "--only",
        metavar="KEYS",
        help="comma-separated parameter keys to vary (e.g. machine.inductance_H,pump_losses.torque_static_Nm); "
        "default all",
    )
    p.add_argument("--json", metavar="FILE", help="write the result (JSON) here")
    p.add_argument("--plot", metavar="PNG", help="write the tornado chart here")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from regen_suspension.commands.args import atomic_output, check_output_file
    from regen_suspension.errors import UserError
    from regen_suspension.progress import Progress
    from regen_suspension.studies.sensitivity import PARAMETERS, plot_tornado, run_sensitivity

    if not args.duration > 2.0:
        raise UserError(f"--duration: must be > 2 s, got {args.duration:g}")
    params = PARAMETERS
    if args.only:
        keys = [k.strip() for k in args.only.split(",") if k.strip()]
        known = {p.key: p for p in PARAMETERS}
        bad = [k for k in keys if k not in known]
        if bad or not keys:
            raise UserError(
                f"--only: unknown parameter {', '.join(bad) or repr(args.only)} (known: {', '.join(known)})"
            )
        params = tuple(known[k] for k in keys)
    for flag, path in (("--json", args.json), ("--plot", args.plot)):
        if path:
            check_output_file(path, flag)
    with Progress(1.0, "sensitivity", "", enabled=not args.quiet) as bar:
        res = run_sensitivity(
            args.calibration,
            corner=args.corner,
            road_class=args.road_class,
            speed_kmh=args.speed,
            duration_s=args.duration,
            seed=args.seed,
            parameters=params,
            progress=lambda f, s: bar.update(f, s),
        )
    b = res["base"]
    print(
        f"base: {args.calibration} {args.corner} quarter car, ISO {args.road_class} {args.speed:g} km/h, "
        f"{args.duration:g} s, seed {args.seed}: eta_g {b['eta_g']:.3f} (band {b['eta_g_low']:.3f}-"
        f"{b['eta_g_high']:.3f}), P_g {b['harvested_power_W']:.3g} W, comfort {b['comfort_mps2']:.3f} m/s^2"
    )
    print(
        f"{'parameter':<32}{'kind':>8}{'low':>11}{'high':>11}{'eta_g lo..hi':>16}{'swing':>8}{'a_w lo..hi':>14}{'swing':>8}"
    )
    rows = sorted(res["rows"], key=lambda r: -r["swing_eta_g"])
    for r in rows:
        lo = "" if math.isnan(r["low_value"]) else f"{r['low_value']:.4g}"
        hi = "" if math.isnan(r["high_value"]) else f"{r['high_value']:.4g}"
        print(
            f"{r['name']:<32}{r['kind']:>8}{lo:>11}{hi:>11}"
            f"{r['eta_g_at_low']:>8.3f}..{r['eta_g_at_high']:<6.3f}{r['swing_eta_g']:>8.3f}"
            f"{r['comfort_at_low_mps2']:>7.3f}..{r['comfort_at_high_mps2']:<5.3f}{r['swing_comfort_mps2']:>8.3f}"
        )
    print("ranked by comfort swing: " + ", ".join(res["rank_comfort"][:5]) + ", ...")
    if args.json:
        with atomic_output(args.json, "--json") as tmp:
            tmp.write_text(json.dumps(res, indent=2) + "\n")
    if args.plot:
        with atomic_output(args.plot, "--plot") as tmp:
            plot_tornado(res, str(tmp.with_suffix(".png")))
            tmp.with_suffix(".png").replace(tmp)
    return 0
