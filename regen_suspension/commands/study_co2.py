"""``regen-suspension study co2``: Table 2.3, CO₂ saving per ISO road class (Eq. 2.48)."""

from __future__ import annotations

import argparse

from regen_suspension.commands.args import positive_float

__all__ = ["register", "run"]


def _eta_g_arg(text: str) -> float | str:
    if text.strip().lower() == "model":
        return "model"
    value = positive_float(text)
    if value > 1.0:
        raise argparse.ArgumentTypeError(f"must be <= 1 or 'model', got {text}")
    return value


def _classes_arg(text: str) -> tuple[str, ...]:
    """``C,E,H`` -> ``("C", "E", "H")``: ISO 8608 class letters, checked against ``config/road.yaml``."""
    from regen_suspension.physics.road import iso_classes

    known = iso_classes()
    names = tuple(dict.fromkeys(n.strip().upper() for n in text.split(",") if n.strip()))
    if not names:
        raise argparse.ArgumentTypeError("give at least one ISO 8608 class, e.g. C,E")
    unknown = [n for n in names if n not in known]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown road class {', '.join(unknown)} (known: {', '.join(known)})")
    return names


def register(study_sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = study_sub.add_parser(
        "co2",
        help="CO2 saving of four regenerative dampers per road class (thesis Table 2.3)",
        description="CO2 saving S = eta_conv*eta_g/eta_a*pi^2*G_r*sum(k_u)*V_pe*C_f in g/km (Eq. 2.48) "
        "for the ISO 8608 classes, four corners of Table 2.2; compared with Table 2.3.",
    )
    p.add_argument(
        "--eta-g",
        type=_eta_g_arg,
        default=None,
        metavar="ETA|model",
        help="conversion efficiency eta_g of Eq. 2.48 (default 0.54, the thesis's); 'model' adds the saving with "
        "the model's own eta_g per class (EHA corner, prototype, default law; 10 s per class)",
    )
    p.add_argument(
        "--no-range-check",
        action="store_true",
        help="skip the check where Eq. 2.43 holds (quarter cars, 120 s per class: the wheels must stay on the road)",
    )

    p.add_argument(
        "--classes",
        type=_classes_arg,
        default=None,
        metavar="A,B,...",
        help="only these ISO 8608 road classes, comma-separated (default: all, A-H)",
    )
    p.add_argument("--json", default=None, metavar="FILE", help="write the rows as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json

    from regen_suspension.errors import UserError
    from regen_suspension.studies.co2 import co2_table

    model = args.eta_g == "model"
    rows = co2_table(
        None if model else args.eta_g, classes=args.classes, check_range=not args.no_range_check, eta_g_model=model
    )
    head = f"{'class':<6}{'G_r [m/cycle]':>15}{'S_CO2 [g/km]':>14}{'thesis':>9}"
    if model:
        head += f"{'eta_g model':>13}{'band':>13}{'S_CO2 model':>13}"
    print(head + ("  note" if not args.no_range_check else ""))
    for r in rows:
        thesis = "" if r["thesis_g_per_km"] is None else f"{r['thesis_g_per_km']:g}"
        line = f"{r['road_class']:<6}{r['G_r']:>15.3g}{r['co2_saving_g_per_km']:>14.3g}{thesis:>9}"
        if model:
            em = r.get("eta_g_model")
            sm = r.get("co2_saving_model_eta_g_g_per_km")
            b = r.get("eta_g_model_band")
            band = "" if b is None else f"{b[0]:.3f}-{b[1]:.3f}"
            line += (
                f"{'' if em is None else format(em, '.3f'):>13}{band:>13}{'' if sm is None else format(sm, '.3g'):>13}"
            )
        if r.get("in_range") is False:
            line += (
                f"  OUTSIDE Eq. 2.43: wheels off the road {100 * r['lift_off_fraction']:.0f} % of the time, "
                f"simulated/Eq. 2.43 = {r['simulated_over_eq_2_43']:.2f}"
            )
        print(line)
    if any(r.get("in_range") is False for r in rows):
        print("rows marked OUTSIDE overstate the saving: Eq. 2.43/2.48 assume the tyre never leaves the road")
    if args.json:
        try:
            with open(args.json, "w") as f:
                json.dump({"eta_g": rows[0]["eta_g"], "rows": rows}, f, indent=2)
                f.write("\n")
        except OSError as exc:
            raise UserError(f"--json: cannot write {args.json!r}: {exc.strerror}") from None
    return 0
