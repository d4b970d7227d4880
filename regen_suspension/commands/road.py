"""``regen-suspension road``: generate an ISO 8608 road profile (front axle) as CSV."""

from __future__ import annotations

import argparse
import sys

from regen_suspension.commands.args import bounded_float, bounded_int

_MAX_SAMPLES = 20_000_000  # ~0.6 GB of arrays and a 1.5 GB CSV: beyond that, ask for a coarser --dt

__all__ = ["register", "road_class_arg", "run"]


def road_class_arg(text: str) -> str:
    """An ISO 8608 class letter A–H (case-insensitive)."""
    from regen_suspension.physics.road import iso_classes

    key = text.strip().upper()
    names = list(iso_classes())
    if key not in names:
        raise argparse.ArgumentTypeError(f"unknown ISO 8608 class {text!r} (expected one of {', '.join(names)})")
    return key


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "road",
        help="generate an ISO 8608 random road profile (CSV, front axle)",
        description="Generate a two-track ISO 8608 road (thesis Eq. 2.39 filter or the standard's "
        "harmonic method) as seen by the front axle at constant speed. CSV columns: "
        "t_s [s], distance_m [m], z_left_m [m], z_right_m [m]. Prints the PSD check (G_r, class).",
    )
    p.add_argument("--class", dest="road_class", type=road_class_arg, default="C", help="ISO class A-H (default C)")
    p.add_argument(
        "--speed",
        type=bounded_float(0.0, 500.0, lo_inclusive=False),
        default=35.0,
        help="vehicle speed in km/h, up to 500 (default 35)",
    )
    p.add_argument(
        "--duration",
        type=bounded_float(0.0, 86400.0, lo_inclusive=False),
        default=600.0,
        help="duration in s, up to one day (default 600)",
    )
    p.add_argument("--seed", type=bounded_int(0, 2**32 - 1), default=1, help="random seed, 0..2^32-1 (default 1)")
    p.add_argument("--dt", type=bounded_float(1e-5, 1.0), default=0.002, help="sample step in s (default 0.002)")
    p.add_argument(
        "--method", choices=("thesis", "harmonic"), default=None, help="generator (default from config/road.yaml)"
    )
    p.add_argument(
        "--track",
        type=bounded_float(0.0, 10.0, lo_inclusive=False),
        default=1.55,
        help="track width in m for left/right coherence (default 1.55)",
    )
    p.add_argument("--out", default="road.csv", metavar="FILE", help="output CSV (default road.csv)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from regen_suspension.commands.args import atomic_output, check_output_file
    from regen_suspension.errors import UserError
    from regen_suspension.physics.road import VehicleRoad, estimate_road_class
    from regen_suspension.physics.vehicle import load_vehicle_config

    n = max(round(args.duration / args.dt), 2)
    if n > _MAX_SAMPLES:
        raise UserError(
            f"--duration/--dt: {n} samples (~{n * 32 / 1e9:.1f} GB in memory, {n * 64 / 1e9:.1f} GB of CSV) "
            f"is more than {_MAX_SAMPLES}; use a larger --dt or a shorter --duration"
        )
    check_output_file(args.out, "--out")  # before the work, not after it
    cfg = load_vehicle_config()
    v = args.speed / 3.6
    # the same generator call as 'simulate' (same seed, same road)
    try:
        road = VehicleRoad.iso(
            args.road_class,
            v,
            args.duration,
            args.seed,
            wheelbase_m=cfg.wheelbase_m,
            track_m=args.track,
            dt_s=args.dt,
            method=args.method,
        )
    except ValueError as exc:  # physics validation names the parameter
        raise UserError(f"road: {exc}") from None
    prof = road.profile
    t = np.arange(n + 1) * args.dt
    d = road.distance(n)
    h = road.heights(n)
    zl, zr = h[:, 0], h[:, 1]
    with atomic_output(args.out, "--out") as tmp:  # a full disk leaves no half-written CSV
        np.savetxt(
            tmp,
            np.column_stack([t, d, zl, zr]),
            delimiter=",",
            header="t_s,distance_m,z_left_m,z_right_m",
            comments="",
            fmt=["%.6f", "%.6f", "%.9e", "%.9e"],
        )
    G_r, cls = estimate_road_class(prof.left_m, prof.ds_m, segment_m=min(200.0, prof.length_m / 4))
    print(
        f"wrote {args.out}: {n + 1} samples, {d[-1]:.0f} m, class {args.road_class} (G_r {prof.G_r:.3g} m/cycle); "
        f"PSD check: G_r {G_r:.3g} m/cycle -> class {cls}",
        file=sys.stderr,
    )
    return 0
