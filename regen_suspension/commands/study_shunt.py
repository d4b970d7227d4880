"""``regen-suspension study shunt``: harvested power, η_g, comfort and road holding vs shunt R_ext (Fig. 2.14)."""

from __future__ import annotations

import argparse

from regen_suspension.commands.args import positive_float, positive_int

__all__ = ["register", "run"]


def _road_class(text: str) -> str:
    from regen_suspension.commands.road import road_class_arg

    return road_class_arg(text)


def register(study_sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = study_sub.add_parser(
        "shunt",
        help="quarter car with the corner on a shunt R_ext: P_g, eta_g, a_w, eta_rh vs R_ext (Fig. 2.14)",
        description="Front quarter car (Table 2.2) on an ISO 8608 road with the EHA corner as damper, "
        "machine phases closed on a shunt R_ext (Eq. 2.2-2.3). All resistances run as one batch on "
        "the same road; reports mean harvested power (Eq. 2.41), conversion efficiency (Eq. 2.44), "
        "weighted acceleration RMS (Eq. 2.45) and road-holding RMS (Eq. 2.46), and rext_opt_ohm, "
        "the harvested-power maximum (thesis: 0.14 ohm).",
    )
    p.add_argument("--calibration", default="design", choices=("design", "prototype"), help="corner (default design)")
    p.add_argument("--corner", choices=("front", "rear"), default="front", help="quarter car (default front)")
    p.add_argument("--road-class", type=_road_class, default="C", help="ISO 8608 class A-H (default C)")
    p.add_argument("--speed", type=positive_float, default=35.0, help="vehicle speed in km/h (default 35)")
    p.add_argument("--duration", type=positive_float, default=60.0, help="simulated time in s (default 60)")
    p.add_argument("--rext-min", type=positive_float, default=0.01, help="smallest R_ext in ohm (default 0.01)")
    p.add_argument("--rext-max", type=positive_float, default=1.0, help="largest R_ext in ohm (default 1)")
    p.add_argument("--points", type=positive_int, default=21, help="log-spaced R_ext values (default 21)")
    p.add_argument("--seed", type=int, default=1, help="road seed (default 1)")
    p.add_argument("--json", default=None, metavar="FILE", help="write the result as JSON")
    p.add_argument("--plot", default=None, metavar="PNG", help="write the four panels of Fig. 2.14 here")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json

    from regen_suspension.errors import UserError
    from regen_suspension.progress import Progress
    from regen_suspension.studies.shunt import default_resistances, plot_shunt_study, run_shunt_study

    if args.points < 3:
        raise UserError(f"--points: need at least 3, got {args.points}")
    if not args.rext_min < args.rext_max:
        raise UserError(f"--rext-min: must be below --rext-max ({args.rext_max}), got {args.rext_min}")
    settle = 3.0
    if args.duration <= 2 * settle:
        raise UserError(
            f"--duration: must be > {2 * settle:g} s ({settle:g} s settling is left out), got {args.duration}"
        )
    rs = default_resistances(args.points, args.rext_min, args.rext_max)
    try:
        with Progress(1.0, label="study shunt", unit="", enabled=not args.quiet) as bar:
            res = run_shunt_study(
                rs,
                calibration=args.calibration,
                road_class=args.road_class,
                speed_kmh=args.speed,
                duration_s=args.duration,
                settle_s=settle,
                seed=args.seed,
                corner=args.corner,
                progress=lambda f, s: bar.update(f, s),
            )
    except ValueError as exc:
        raise UserError(str(exc)) from None
    doc = res.to_json()
    print(f"{'R_ext [ohm]':>12}{'P_g [W]':>10}{'P_d [W]':>10}{'eta_g':>8}{'a_w [m/s2]':>12}{'eta_rh':>8}")
    for r in doc["rows"]:
        print(
            f"{r['rext_ohm']:>12.4g}{r['harvested_power_W']:>10.3f}{r['damper_power_W']:>10.3f}{r['eta_g']:>8.3f}"
            f"{r['weighted_accel_rms_mps2']:>12.4f}{r['road_holding_rms']:>8.4f}"
        )
    print(
        f"P_g maximum {doc['harvested_power_max_W']:.2f} W at R_ext = {doc['rext_opt_ohm']:.3f} ohm "
        f"(eta_g {doc['eta_g_at_opt']:.3f}; thesis Fig. 2.14: 0.14 ohm)"
    )
    if args.json:
        try:
            with open(args.json, "w", encoding="utf-8") as f:
                json.dump(doc, f, indent=2)
                f.write("\n")
        except OSError as exc:
            raise UserError(f"--json: cannot write {args.json!r}: {exc.strerror}") from None
    if args.plot:
        plot_shunt_study(res, args.plot)
    return 0
