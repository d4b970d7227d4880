"""``regen-suspension simulate``: quarter car or full car on a road, time series CSV and metrics JSON."""

from __future__ import annotations

import argparse

from regen_suspension.commands.args import bounded_float, bounded_int, existing_file, law_arg
from regen_suspension.commands.road import road_class_arg

__all__ = ["damper_arg", "register", "run"]

# Peak memory per simulated step (every step is kept for the CSV): tracemalloc, 40 s runs,
# full car 3.7 kB, quarter car 3.1 kB, rounded up.
_BYTES_PER_STEP = 4000


def _nonempty(path: str, what: str) -> None:
    """Refuse a missing, unreadable or empty file in one line naming ``what``."""
    import os

    try:
        size = os.path.getsize(path)
    except OSError as exc:
        raise ValueError(f"{what}: cannot read {path!r}: {exc.strerror}") from None
    if size == 0:
        raise ValueError(f"{what}: {path!r} is empty")


def damper_arg(text: str) -> str:
    """``linear:C`` with C > 0 [N·s/m], ``map:FILE`` or ``corner:CAL``; checked here so errors name --damper."""
    import numpy as np

    from regen_suspension.studies.ride import parse_corner_damper, parse_damper

    kind, _, value = text.partition(":")
    try:
        if kind == "corner":
            parse_corner_damper(text, None, "fast")
        else:
            if kind == "map":
                _nonempty(value, "damper map")
            d = parse_damper(text)
            table = [getattr(d, a) for a in ("v", "f") if hasattr(d, a)]
            if not all(np.all(np.isfinite(x)) for x in table):
                raise ValueError(f"damper map {value!r}: every velocity_mps and force_N must be a finite number")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(" ".join(str(exc).split())) from None
    return text


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate the quarter car or full car on an ISO road or a profile file",
        description="Simulate the quarter car (Eq. 2.29-2.32, Table 2.2) or the full car with a damper on "
        "an ISO 8608 road (or a profile file) and write the time series (CSV) and the metrics (JSON). "
        "CSV columns: t_s, z_road_m, z_body_m, z_hub_m [m], v_body_mps, v_hub_mps [m/s], a_body_mps2, "
        "a_hub_mps2 [m/s^2], stroke_m, stroke_velocity_mps (positive in extension), damper_force_N "
        "(positive resisting extension), damper_power_W, tyre_force_N; the full car suffixes them "
        "_fl,_fr,_rl,_rr. JSON: damper_power_mean_W, damper_power_estimate_W (Eq. 2.43), "
        "weighted_accel_rms_mps2 (ISO 2631), road_holding_rms, lift_off_fraction, stroke_rms_m, ... "
        "(full car: per corner with the same suffixes). With the EHA corner (--damper corner:prototype) "
        "the JSON also has harvested_power_mean_W (DC side), eta_g and the per-corner powers.",
    )
    p.add_argument("--model", choices=("quarter", "full"), default="quarter", help="vehicle model (default quarter)")
    p.add_argument("--corner", choices=("front", "rear"), default="front", help="quarter-car corner (default front)")
    p.add_argument(
        "--damper",
        type=damper_arg,
        default="linear:1500",
        help="linear:C (C in N·s/m), map:FILE (CSV velocity_mps,force_N) or corner:prototype / corner:design "
        "(the EHA corner: hydraulics, machine, FOC, state machine, thermal; see --law, --fidelity); "
        "default linear:1500",
    )
    p.add_argument(
        "--law",
        type=law_arg,
        default=None,
        metavar="MODE[:VALUE]",
        help="damping law of the EHA corner: constant_ceq:C [mA/rpm], linear:C [N*s/m], shunt:R [ohm], "
        "skyhook:C / groundhook:C [N*s/m], open_circuit, short_circuit (default constant_ceq:6)",
    )
    p.add_argument(
        "--fidelity",
        choices=("fast", "detailed"),
        default="fast",
        help="EHA corner model: fast (averaged current loop) or detailed (40 kHz FOC); default fast",
    )
    p.add_argument("--road", type=road_class_arg, default="C", help="ISO class A-H (default C)")
    p.add_argument(
        "--road-file",
        type=existing_file,
        default=None,
        metavar="CSV",
        help="drive on a profile CSV "
        "(columns z_left_m [, z_right_m] and distance_m or t_s, e.g. from 'regen-suspension road')",
    )
    p.add_argument(
        "--speed",
        type=bounded_float(0.0, 500.0, lo_inclusive=False),
        default=None,
        help="vehicle speed in km/h, up to 500 (default 35; with --road-file the file's speed, from its t_s and distance_m)",
    )
    p.add_argument(
        "--duration",
        type=bounded_float(0.0, 86400.0, lo_inclusive=False),
        default=300.0,
        help="simulated time in s, up to one day (default 300)",
    )
    p.add_argument("--seed", type=bounded_int(0, 2**32 - 1), default=1, help="road seed, 0..2^32-1 (default 1)")
    p.add_argument(
        "--dt", type=bounded_float(1e-5, 0.1), default=None, help="vehicle step in s, 1e-5..0.1 (default config, 0.002)"
    )
    p.add_argument("--method", choices=("thesis", "harmonic"), default=None, help="road generator")
    p.add_argument("--out", default="run.csv", metavar="FILE", help="time-series CSV (default run.csv)")
    p.add_argument("--json", default=None, metavar="FILE", help="metrics JSON (default: print only)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json
    import sys
    import time

    import numpy as np

    from regen_suspension.commands.args import atomic_output, check_output_file
    from regen_suspension.errors import UserError
    from regen_suspension.physics.road import VehicleRoad, available_memory_bytes, iso_class
    from regen_suspension.physics.vehicle import load_vehicle_config
    from regen_suspension.progress import Progress
    from regen_suspension.studies.ride import (
        corner_summary,
        csv_table,
        file_speed_kmh,
        parse_corner_damper,
        parse_damper,
        profile_from_csv,
        run_ride,
        run_ride_corner,
        summarize,
    )

    check_output_file(args.out, "--out")  # before the work, not after it
    if args.json:
        check_output_file(args.json, "--json")
    cfg = load_vehicle_config()
    dt = cfg.dt_s if args.dt is None else args.dt
    steps = max(round(args.duration / dt), 2)
    need, have = steps * _BYTES_PER_STEP, available_memory_bytes()
    if need > have:  # refused before any work
        raise UserError(
            f"--duration/--dt: {steps} steps need ~{need / 1e9:.3g} GB of memory (every step is kept for the CSV), "
            f"more than the {have / 1e9:.3g} GB available; use a larger --dt or a shorter --duration"
        )
    if args.road_file:
        try:
            _nonempty(args.road_file, "--road-file")
        except ValueError as exc:
            raise UserError(str(exc)) from None
        try:
            file_speed = file_speed_kmh(args.road_file)
        except ValueError as exc:
            raise UserError(f"--road-file: {' '.join(str(exc).split())}") from None
        if file_speed is not None:
            if args.speed is not None and abs(args.speed / file_speed - 1.0) > 0.01:
                raise UserError(
                    f"--speed: {args.speed:g} km/h disagrees with {args.road_file}'s {file_speed:.4g} km/h "
                    "(its t_s and distance_m); leave --speed out to drive at the file's speed"
                )
            args.speed = file_speed
    if args.speed is None:
        args.speed = 35.0
    v = args.speed / 3.6
    try:
        eha = parse_corner_damper(args.damper, args.law, args.fidelity)
    except ValueError as exc:
        raise UserError(f"--damper/--law: {exc}") from None
    damper = None if eha is not None else parse_damper(args.damper)
    G_r: float | None
    if args.road_file:
        try:
            prof = profile_from_csv(args.road_file, v)
        except ValueError as exc:
            raise UserError(f"--road-file: {' '.join(str(exc).split())}") from None
        if not (np.all(np.isfinite(prof.left_m)) and np.all(np.isfinite(prof.right_m))):
            raise UserError(
                f"--road-file: {args.road_file!r}: every z_left_m and z_right_m must be a finite number "
                "(a NaN, inf or text cell)"
            )
        # the front axle replays the file from its first row; the rear wheels see its first value until they reach it
        road = VehicleRoad(prof, v, cfg.wheelbase_m, dt, start_distance_m=prof.start_m)
        G_r = None
        road_label = args.road_file
        file_s = (prof.length_m - prof.ds_m) / v
        if args.duration > file_s:
            print(f"note: --duration {args.duration:g} s cut to the road file's {file_s:.1f} s", file=sys.stderr)
            args.duration = file_s
    else:
        road = VehicleRoad.iso(
            args.road,
            v,
            args.duration,
            args.seed,
            wheelbase_m=cfg.wheelbase_m,
            track_m=cfg.track_m,
            dt_s=dt,
            method=args.method,
        )
        G_r = iso_class(args.road).G_r
        road_label = args.road
    t0 = time.perf_counter()
    n_steps = max(round(args.duration / dt), 2)
    extra: dict[str, object] = {}
    with Progress(n_steps * dt, label="simulate", unit="s sim", enabled=not args.quiet) as bar:
        if eha is not None:
            res, vehicle, plant_summary = run_ride_corner(
                args.model, args.corner, eha, road, args.duration, dt, progress=lambda k, n: bar.update(k * dt)
            )
            extra = {"law": eha.law, "fidelity": eha.fidelity, **corner_summary(plant_summary, vehicle)}
        else:
            assert damper is not None
            res, vehicle = run_ride(
                args.model, args.corner, damper, road, args.duration, dt, progress=lambda k, n: bar.update(k * dt)
            )
    wall = time.perf_counter() - t0
    summary = {
        "model": args.model,
        "corner": args.corner if args.model == "quarter" else "all",
        "damper": args.damper,
        "road": road_label,
        "G_r": G_r,
        "speed_kmh": args.speed,
        "duration_s": args.duration,
        "dt_s": dt,
        "seed": args.seed,
        "steps": int(res.t_s.shape[0]),
        "wall_time_s": wall,
        **summarize(res, vehicle, G_r, v),
        **extra,
    }
    header, data = csv_table(res, vehicle)
    with atomic_output(args.out, "--out") as tmp:  # a full disk leaves no half-written file
        np.savetxt(tmp, data, delimiter=",", header=",".join(header), comments="", fmt="%.7g")
    text = json.dumps(summary, indent=2, default=float)
    if args.json:
        with atomic_output(args.json, "--json") as tmp:
            tmp.write_text(text + "\n")
    key = "damper_power_mean_W" if args.model == "quarter" else "damper_power_total_W"
    print(
        f"wrote {args.out} ({data.shape[0]} rows){' and ' + args.json if args.json else ''}: "
        f"{key} {summary[key]:.4g} W, wall {wall:.1f} s",
        file=sys.stderr,
    )
    if not args.json:
        print(text)
    return 0
