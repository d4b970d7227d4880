"""``regen-suspension benchmark``: run the registered benchmarks and report ratios."""

from __future__ import annotations

import argparse
import sys

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "benchmark",
        help="run the registered benchmarks (each against its reference in the same run)",
        description="Run the registered benchmarks. Each measures the project's code and its "
        "reference in the same run and checks its target ratio; results go to a JSON file "
        "and a readable table (also printed).",
    )
    p.add_argument("names", nargs="*", default=["*"], metavar="GLOB", help="benchmarks to run (default: all)")
    p.add_argument("--list", action="store_true", help="list the registered benchmarks and exit")
    p.add_argument("--quick", action="store_true", help="shorter measurements (smoke test, noisier)")
    p.add_argument(
        "--json",
        default="bench-results/benchmarks.json",
        metavar="FILE",
        help="JSON output (default: %(default)s)",
    )
    p.add_argument(
        "--table",
        default="bench-results/benchmarks.txt",
        metavar="FILE",
        help="table output (default: %(default)s)",
    )
    p.add_argument("--strict", action="store_true", help="exit 1 if any benchmark misses its target")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from regen_suspension.benchmarks.harness import (
        format_table,
        load_all,
        machine_info,
        run_benchmarks,
        write_json,
    )
    from regen_suspension.errors import UserError

    registry = load_all()
    if args.list:
        for name, b in sorted(registry.items()):
            target = f" (target ratio >= {b.target_ratio:g})" if b.target_ratio else ""
            print(f"{name}: {b.description}{target}")
        return 0
    import fnmatch

    unknown = [p for p in args.names if not any(fnmatch.fnmatch(n, p) for n in registry)]
    if unknown:
        raise UserError(f"no benchmark matches {', '.join(unknown)} (see --list)")
    machine = machine_info()
    results = run_benchmarks(args.names, quick=args.quick, progress=lambda s: print(s, file=sys.stderr, flush=True))
    table = format_table(results, machine)
    print(table)
    write_json(results, args.json, machine)
    Path(args.table).parent.mkdir(parents=True, exist_ok=True)
    Path(args.table).write_text(table + "\n")
    print(f"wrote {args.json} and {args.table}", file=sys.stderr)
    if args.strict and not all(r.passed for r in results):
        return 1
    return 0
