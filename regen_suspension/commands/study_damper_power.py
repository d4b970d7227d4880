"""``regen-suspension study damper-power``: simulated mean damper power against Eq. 2.43."""

from __future__ import annotations

import argparse
from collections.abc import Callable

from regen_suspension.commands.args import finite_float, positive_float

__all__ = ["register", "run"]


def _float_list(check: str) -> Callable[[str], list[float]]:
    def parse(text: str) -> list[float]:
        out = []
        for part in text.split(","):
            v = finite_float(part)
            if v <= 0:
                raise argparse.ArgumentTypeError(f"{check} values must be > 0, got {part!r}")
            out.append(v)
        return out

    return parse


def _class_list(text: str) -> list[str]:
    from regen_suspension.commands.road import road_class_arg

    return [road_class_arg(p) for p in text.split(",")]


def register(study_sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = study_sub.add_parser(
        "damper-power",
        help="simulated mean damper power vs pi^2*G_r*v*k_u (Eq. 2.43) over damping, class, speed",
        description="Quarter cars (front and rear, Table 2.2) with linear dampers on ISO 8608 roads, all "
        "variants in one batch; compares the mean damper power with Eq. 2.43.",
    )
    p.add_argument(
        "--damping",
        type=_float_list("damping"),
        default=[500.0, 1000.0, 2000.0, 4000.0],
        help="damping values in N·s/m, comma-separated (default 500,1000,2000,4000)",
    )
    p.add_argument("--classes", type=_class_list, default=["A", "B", "C", "D"], help="ISO classes (default A,B,C,D)")
    p.add_argument(
        "--speeds",
        type=_float_list("speed"),
        default=[20.0, 35.0, 70.0],
        help="speeds in km/h, comma-separated (default 20,35,70)",
    )
    p.add_argument("--duration", type=positive_float, default=120.0, help="simulated time in s (default 120)")
    p.add_argument("--corner", choices=("front", "rear", "both"), default="both", help="corner(s) (default both)")
    p.add_argument("--seed", type=int, default=1, help="road seed (default 1)")
    p.add_argument("--dt", type=positive_float, default=0.002, help="vehicle step in s (default 0.002)")
    p.add_argument("--json", default=None, metavar="FILE", help="write the rows as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json

    from regen_suspension.errors import UserError
    from regen_suspension.progress import Progress
    from regen_suspension.studies.damper_power import damper_power_study

    if args.duration <= 10.0:
        raise UserError(f"--duration: must be > 10 s (5 s settling is left out), got {args.duration}")
    corners = ("front", "rear") if args.corner == "both" else (args.corner,)
    total = round(args.duration / args.dt) * len(corners)
    with Progress(total, label="damper-power", unit="steps", enabled=not args.quiet) as bar:
        rows = damper_power_study(
            args.damping,
            args.classes,
            args.speeds,
            args.duration,
            corners,
            args.seed,
            args.dt,
            progress=lambda k, n: bar.update(k),
        )
    print(
        f"{'corner':<7}{'c [N·s/m]':>10}{'class':>6}{'v [km/h]':>9}{'P_d [W]':>11}{'Eq.2.43 [W]':>12}{'ratio':>7}{'lift-off':>9}"
        "  note"
    )
    for r in rows:
        print(
            f"{r['corner']:<7}{r['damping_Nspm']:>10g}{r['road_class']:>6}{r['speed_kmh']:>9g}"
            f"{r['damper_power_mean_W']:>11.4g}{r['damper_power_estimate_W']:>12.4g}{r['ratio']:>7.3f}{r['lift_off_fraction']:>9.2%}"
            + ("  DEPARTS from Eq. 2.43 (> 5 %)" if r["departs_from_eq_2_43"] else "")
        )
    if args.json:
        try:
            with open(args.json, "w") as f:
                json.dump({"duration_s": args.duration, "seed": args.seed, "rows": rows}, f, indent=2)
                f.write("\n")
        except OSError as exc:
            raise UserError(f"--json: cannot write {args.json!r}: {exc.strerror}") from None
    return 0
