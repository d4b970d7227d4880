"""``regen-suspension study sweep SPEC.yaml --out DIR``: a design-space sweep, in-process or on Dask."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from regen_suspension.commands.args import existing_file, positive_int

if TYPE_CHECKING:
    from regen_suspension.studies.sweep_spec import SweepSpec

__all__ = ["register", "run"]


def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}")
    return n


def register(study_sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = study_sub.add_parser(
        "sweep",
        help="design-space sweep from a YAML spec (grid, random or LHS) on the plant, in-process or on Dask",
        description="Run every variant of a sweep spec (config/sweeps/*.yaml; docs/sweeps.md) through the "
        "plant's run loop: quarter or full car with the EHA corners. Writes DIR/results.parquet (one row per "
        "variant: the factors, harvested_power_W, damper_power_W, eta_g, comfort_aw_rms_mps2, "
        "road_holding_rms, ...), DIR/plots/*.png (Pareto fronts per road class, heat map) and DIR/summary.md. "
        "Finished chunks are kept in DIR/chunks: run the same command again to resume a killed sweep.",
    )
    p.add_argument("spec", type=existing_file, metavar="SPEC.yaml", help="sweep spec (YAML)")
    p.add_argument(
        "--out", metavar="DIR", help="output directory (created; resumed if it exists); required unless --dry-run"
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=_workers,
        default=0,
        metavar="N",
        help="0: run in this process (default); N: a Dask LocalCluster of N single-threaded worker processes",
    )
    where.add_argument(
        "--scheduler", default=None, metavar="ADDRESS", help="an existing Dask cluster, e.g. tcp://10.0.0.5:8786"
    )
    p.add_argument(
        "--chunk",
        type=positive_int,
        default=None,
        metavar="N",
        help="variants per chunk (default: the spec's chunk, else about 16 chunks of 4 to 64 variants)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the plots (results and summary only)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="check the spec (and --out, if given) and print the plan: factors, variants, sim time, chunks "
        "(and those already done in --out); runs and writes nothing",
    )
    p.set_defaults(func=run)


def _values_text(values: list[Any]) -> str:
    """A factor's values for the plan: all of a short list, else the ends."""
    shown = [f"{v:g}" if isinstance(v, float) else str(v) for v in values]
    return ", ".join(shown) if len(shown) <= 6 else f"{', '.join(shown[:3])}, ..., {shown[-1]}"


def dry_run_text(spec: SweepSpec, out: str | None, chunk: int | None) -> str:
    """The plan of ``study sweep --dry-run`` (nothing runs, nothing is written)."""
    from pathlib import Path

    from regen_suspension.studies.sweep import chunks_of, default_chunk, plan_out

    plan = plan_out(spec, Path(out), chunk) if out else None
    size = plan.chunk if plan else (chunk or spec.chunk or default_chunk(len(spec.variants)))
    chunks = chunks_of(spec, size)
    model = f"{spec.corner} quarter car" if spec.model == "quarter" else "full car"
    lines = [
        f"study sweep --dry-run: {spec.source}" + (f" ({spec.title})" if spec.title else ""),
        f"  model: {model}, {spec.fidelity} corner, dt {spec.dt_s * 1e3:g} ms, settle {spec.settle_s:g} s",
        f"  sampling: {spec.sampling['method']}; {len(spec.variants)} variants, {spec.sim_seconds():g} s of sim time",
    ]
    for name in spec.swept:
        seen = list(dict.fromkeys(v.values[name] for v in spec.variants))  # in order of first use
        lines.append(f"  factor {name}: {len(seen)} values ({_values_text(seen)})")
    done = len(plan.done) if plan else 0
    where = f"; {done} of them already done in {out} (skipped on a run)" if plan and plan.resumed else ""
    lines.append(f"  chunks: {len(chunks)} of up to {size} variants{where}")
    first = spec.variants[0].values
    fixed = {k: first[k] for k in sorted(first) if k not in spec.swept}
    lines.append("  the same in every variant: " + ", ".join(f"{k}={fixed[k]}" for k in fixed))
    lines.append("nothing was run or written")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    from regen_suspension.errors import UserError
    from regen_suspension.progress import Progress
    from regen_suspension.studies.sweep import prepare_out, read_results, run_sweep
    from regen_suspension.studies.sweep_report import plot_sweep, write_summary
    from regen_suspension.studies.sweep_spec import load_spec

    spec = load_spec(args.spec)  # every problem reported here, before anything runs
    if args.dry_run:
        print(dry_run_text(spec, args.out, args.chunk))
        return 0
    if args.out is None:
        raise UserError("--out: the output directory is required (or --dry-run to see the plan)")
    n = len(spec.variants)
    prepare_out(spec, Path(args.out), args.chunk)  # another spec's sweep in --out: refused before anything runs
    print(
        f"study sweep: {n} variants ({spec.model} car, {spec.sampling['method']}), "
        f"{spec.sim_seconds():g} s of sim time -> {args.out}",
        file=sys.stderr,
    )

    with Progress(spec.sim_seconds(), label="study sweep", unit="s sim", enabled=not args.quiet) as bar:

        def dashboard(addr: str | None) -> None:
            bar.note(f"study sweep: Dask dashboard {addr or 'not available'}")

        res = run_sweep(
            spec,
            args.out,
            workers=args.workers,
            scheduler=args.scheduler,
            chunk=args.chunk,
            progress=bar.update,
            on_dashboard=dashboard,
        )
    rows = read_results(res.results_path)
    plots: list[str] = []
    if not args.no_plots:
        plots = plot_sweep(spec, rows, str(res.out / "plots"))
    write_summary(spec, rows, str(res.out / "summary.md"), plots)
    skipped = f", {len(res.skipped)} already done (skipped)" if res.skipped else ""
    print(
        f"study sweep: {len(res.computed)} of {res.n_chunks} chunks computed{skipped} in {res.wall_s:.1f} s; "
        f"wrote {res.results_path} ({len(rows)} rows), {res.out / 'summary.md'}"
        + (f" and {len(plots)} plots" if plots else ""),
        file=sys.stderr,
    )
    return 0
