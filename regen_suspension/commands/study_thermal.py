"""``regen-suspension study thermal``: the Table 4.2 thermal worst case of the corner machine."""

from __future__ import annotations

import argparse

from regen_suspension.commands.args import positive_float

__all__ = ["register", "run"]


def register(study_sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = study_sub.add_parser(
        "thermal",
        help="machine temperatures of the Table 4.2 worst case (ISO C, 120 km/h, short-circuit damping)",
        description="Quarter car (Table 2.2) with the plant's EHA corner in the short_circuit law on an "
        "ISO 8608 road; the machine's mean copper (R(T) of the winding) and iron losses drive the "
        "winding/magnet/housing network of config/machine.yaml, iterated on R(T_winding). Prints steady "
        "and transient temperatures against Table 4.2 (winding 137.7 °C, magnet 123.5 °C from 50 °C).",
    )
    p.add_argument("--calibration", default="prototype", help="machine.yaml calibration (default prototype)")
    p.add_argument("--corner", choices=("front", "rear"), default="front", help="quarter car (default front)")
    p.add_argument("--road-class", default="C", help="ISO 8608 class A-H (default C)")
    p.add_argument("--speed", type=positive_float, default=120.0, help="vehicle speed in km/h (default 120)")
    p.add_argument("--duration", type=positive_float, default=7200.0, help="transient length in s (default 7200)")
    p.add_argument(
        "--road-duration", type=positive_float, default=30.0, help="road run of the corner in s (default 30)"
    )
    p.add_argument("--seed", type=int, default=1, help="road seed (default 1)")
    p.add_argument("--json", default=None, metavar="FILE", help="write the result as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json

    from regen_suspension.errors import UserError
    from regen_suspension.progress import Progress
    from regen_suspension.studies.thermal import thermal_worst_case

    try:
        with Progress(1.0, label="thermal", unit="", enabled=not args.quiet) as bar:
            r = thermal_worst_case(
                args.calibration,
                args.corner,
                args.road_class,
                args.speed,
                args.duration,
                progress=lambda x: bar.update(x),
                road_duration_s=args.road_duration,
                seed=args.seed,
            )
    except ValueError as exc:
        raise UserError(str(exc)) from None
    ref = r["reference"]
    lo = r["losses"]
    print(
        f"thermal worst case: {r['corner']} quarter car, ISO {r['road_class']}, {r['speed_kmh']:g} km/h, "
        f"short-circuit law, equivalent damping {lo['damping_Nspm']:.0f} N·s/m, R {1e3 * lo['phase_resistance_ohm']:.2f} mOhm "
        f"at {lo['winding_C']:.1f} °C ({r['iterations']} road runs)"
    )
    print(
        f"  stroke velocity {lo['stroke_velocity_rms_mps']:.4f} m/s RMS, rotor {lo['speed_mean_rpm']:.0f} rpm mean "
        f"/ {lo['speed_rms_rpm']:.0f} rpm RMS"
    )
    print(
        f"  losses: copper {lo['copper_loss_W']:.2f} W, iron {lo['iron_loss_W']:.3f} W, magnet {lo['magnet_loss_W']:.4f} W"
    )
    print(f"  {'node':<8} {'steady °C':>10} {'Table 4.2':>10} {'after ' + format(args.duration, 'g') + ' s':>14}")
    tr = r["transient"]
    print(f"  {'winding':<8} {r['winding_C']:>10.1f} {ref['winding_C']:>10.1f} {tr['winding_C']:>14.1f}")
    print(f"  {'magnet':<8} {r['magnet_C']:>10.1f} {ref['magnet_C']:>10.1f} {tr['magnet_C']:>14.1f}")
    print(f"  {'housing':<8} {r['housing_C']:>10.1f} {'':>10} {tr['housing_C']:>14.1f}")
    print(
        f"  95 % of the winding rise after {tr['time_to_95pct_s']:.0f} s; limits 180/150 °C "
        f"{'respected' if r['within_limits'] else 'EXCEEDED'}"
    )
    if args.json:
        try:
            with open(args.json, "w", encoding="utf-8") as f:
                json.dump(r, f, indent=2)
        except OSError as exc:
            raise UserError(f"--json: cannot write {args.json!r}: {exc.strerror}") from None
    return 0
