"""``regen-suspension figures``: every figure of the project, and the gallery page that shows them."""

from __future__ import annotations

import argparse
import os

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "figures",
        help="the figures gallery: PSDs, powers, efficiency maps, loops, operating points, fault timeline",
        description="Run the gallery's seeded runs (static and dynamic bench, one full-car road run with an "
        "injected fault) and write every figure (psd, powers, efficiency_map, loops, operating_points, "
        "timeline) into OUT; with --markdown also the page that shows them (docs/gallery.md: "
        "'regen-suspension figures --out docs/figures/gallery --markdown docs/gallery.md').",
    )
    p.add_argument("--out", default="figures", help="directory of the PNGs (default ./figures)")
    p.add_argument("--markdown", metavar="FILE", help="write the gallery page here (figure links relative to it)")
    p.add_argument("--quick", action="store_true", help="short runs (a 3 s road run, fewer bench points)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from regen_suspension.commands.args import atomic_output, check_output_dir, check_output_file
    from regen_suspension.progress import Progress
    from regen_suspension.studies.gallery import gallery_markdown, make_gallery

    check_output_dir(args.out, "--out")
    if args.markdown:
        check_output_file(args.markdown, "--markdown")
    with Progress(1.0, "figures", "", enabled=not args.quiet) as bar:
        paths = make_gallery(args.out, quick=args.quick, progress=lambda f, s: bar.update(f, s))
    for path in paths:
        print(path)
    if args.markdown:
        page_dir = os.path.dirname(os.path.abspath(args.markdown))
        rel = os.path.relpath(os.path.abspath(args.out), page_dir)
        command = "regen-suspension figures --out docs/figures/gallery --markdown docs/gallery.md"
        with atomic_output(args.markdown, "--markdown") as tmp:
            tmp.write_text(gallery_markdown(rel, command) + "\n", encoding="utf-8")
        print(args.markdown)
    return 0
