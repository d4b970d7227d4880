"""``regen-suspension study co2``: Table 2.3, CO₂ saving per ISO road class (Eq. 2.48)."""

from __future__ import annotations

import argparse

from regen_suspension.commands.args import positive_float

__all__ = ["register", "run"]


def register(study_sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = study_sub.add_parser(
        "co2",
        help="CO2 saving of four regenerative dampers per road class (thesis Table 2.3)",
        description="CO2 saving S = eta_conv*eta_g/eta_a*pi^2*G_r*sum(k_u)*V_pe*C_f in g/km (Eq. 2.48) "
        "for the ISO 8608 classes, four corners of Table 2.2; compared with Table 2.3.",
    )
    p.add_argument("--eta-g", type=positive_float, default=None, help="conversion efficiency eta_g (default 0.54)")
    p.add_argument("--json", default=None, metavar="FILE", help="write the rows as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json

    from regen_suspension.errors import UserError
    from regen_suspension.studies.co2 import co2_table

    if args.eta_g is not None and args.eta_g > 1:
        raise UserError(f"--eta-g: must be <= 1, got {args.eta_g}")
    rows = co2_table(args.eta_g)
    print(f"{'class':<6}{'G_r [m/cycle]':>15}{'S_CO2 [g/km]':>14}{'thesis':>9}")
    for r in rows:
        thesis = "" if r["thesis_g_per_km"] is None else f"{r['thesis_g_per_km']:g}"
        print(f"{r['road_class']:<6}{r['G_r']:>15.3g}{r['co2_saving_g_per_km']:>14.3g}{thesis:>9}")
    if args.json:
        try:
            with open(args.json, "w") as f:
                json.dump({"eta_g": rows[0]["eta_g"], "rows": rows}, f, indent=2)
                f.write("\n")
        except OSError as exc:
            raise UserError(f"--json: cannot write {args.json!r}: {exc.strerror}") from None
    return 0
