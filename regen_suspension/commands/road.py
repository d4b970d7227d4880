"""``regen-suspension road``: generate an ISO 8608 road profile (front axle) as CSV."""

from __future__ import annotations

import argparse
import sys

from regen_suspension.commands.args import bounded_float, bounded_int

_CSV_ROW_BYTES = 64  # a row at its formats (56 B at 600 s, 5.8 km), up to a day and 12,000 km
_ROWS_PER_BLOCK = 65536  # rows computed and written at a time
_PSD_SAMPLES = 1 << 22  # the PSD check reads at most this many grid samples (84 km at 0.02 m)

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
    import shutil
    from pathlib import Path

    import numpy as np

    from regen_suspension.commands.args import atomic_output, check_output_file
    from regen_suspension.errors import UserError
    from regen_suspension.physics.road import StreamProfile, VehicleRoad, check_profile_memory, estimate_road_class
    from regen_suspension.physics.vehicle import load_vehicle_config

    n = max(round(args.duration / args.dt), 2)
    out = check_output_file(args.out, "--out")  # before the work, not after it
    free = shutil.disk_usage(out.parent if str(out.parent) else Path(".")).free
    need = (n + 1) * _CSV_ROW_BYTES
    if need > free:
        raise UserError(
            f"--duration/--dt: {n + 1} rows are ~{need / 1e9:.3g} GB of CSV, more than the {free / 1e9:.3g} GB "
            f"free for {args.out}; use a larger --dt or a shorter --duration"
        )
    cfg = load_vehicle_config()
    v = args.speed / 3.6
    # the same generator call as 'simulate' (same seed, same road)
    try:
        if args.method == "harmonic":  # a whole periodic profile: refused up front if too big
            check_profile_memory(v * args.duration, "harmonic")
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
        text = str(exc)
        if text.startswith("length_m:"):  # the memory estimate of a whole profile
            raise UserError("--duration/--speed:" + text[len("length_m:") :]) from None
        raise UserError(f"road: {text}") from None
    prof = road.profile
    with atomic_output(args.out, "--out") as tmp, tmp.open("w", encoding="ascii") as fh:
        # a full disk leaves no half-written CSV; rows are written a block at a time (bounded memory)
        fh.write("t_s,distance_m,z_left_m,z_right_m\n")
        for k0 in range(0, n + 1, _ROWS_PER_BLOCK):
            k1 = min(n + 1, k0 + _ROWS_PER_BLOCK)
            h = road.heights_between(k0, k1)
            t = np.arange(k0, k1) * args.dt
            rows = np.column_stack([t, road.distance_between(k0, k1), h[:, 0], h[:, 1]])
            np.savetxt(fh, rows, delimiter=",", fmt=["%.6f", "%.6f", "%.9e", "%.9e"])
    d_end = float(road.distance_between(n, n + 1)[0])
    # PSD check of the left track on the generator's grid (the first _PSD_SAMPLES of a long road)
    m = min(_PSD_SAMPLES, max(round((d_end - prof.start_m) / prof.ds_m) + 1, 64))
    z_left = prof.samples(0, m)[0] if isinstance(prof, StreamProfile) else prof.left_m[:m]
    span = m * prof.ds_m
    G_r, cls = estimate_road_class(z_left, prof.ds_m, segment_m=min(200.0, span / 4))
    over = f" (first {span / 1000:.0f} km)" if m == _PSD_SAMPLES else ""
    print(
        f"wrote {args.out}: {n + 1} samples, {d_end:.0f} m, class {args.road_class} (G_r {prof.G_r:.3g} m/cycle); "
        f"PSD check{over}: G_r {G_r:.3g} m/cycle -> class {cls}",
        file=sys.stderr,
    )
    return 0
