"""``python -m wetclutch_core.commands.docs_figures [--check] [measure-wheel WHEEL |
measure-fmus DIST]``: re-render
the figures of README.md and docs/*.md from their result files
(:mod:`wetclutch_core.studies.docs_figures`), or, with ``--check``, name those that differ (exit
1); ``measure-wheel`` first counts the numba cache a built wheel ships into
docs/measurements.json, ``measure-fmus DIST`` the sizes and parts of the self-contained FMUs
of DIST.  Exit status 2 when a source is missing."""

from __future__ import annotations

import argparse
import sys
import zipfile
from pathlib import Path

from wetclutch_core.studies.docs_figures import (
    MEASUREMENTS,
    FigureError,
    measure_fmus,
    measure_wheel,
    render_pages,
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m wetclutch_core.commands.docs_figures",
        description="Re-render the figures of README.md and docs/*.md from their result files "
                    "(or, with --check, name those that differ).")
    parser.add_argument("--check", action="store_true",
                        help="change nothing; exit 1 if a figure differs from its source")
    sub = parser.add_subparsers(dest="command")
    wheel = sub.add_parser("measure-wheel", help="count the numba cache a built wheel ships "
                                                 "(pip wheel --no-deps -w DIR .)")
    wheel.add_argument("wheel", type=Path)
    fmus = sub.add_parser("measure-fmus", help="the sizes and parts of the self-contained FMUs "
                                               "of DIST (wetclutch build-fmu --out DIST)")
    fmus.add_argument("dist", type=Path)
    args = parser.parse_args(argv)
    try:
        if args.command == "measure-wheel":
            entry = measure_wheel(args.wheel)
            print(f"{MEASUREMENTS}: {entry['files']} cache files, {entry['bytes']} bytes")
            args.check = False
        elif args.command == "measure-fmus":
            sizes = measure_fmus(args.dist)
            print(f"{MEASUREMENTS}: " + ", ".join(
                f"{name} {e['bytes'] / 1e6:.1f} MB" for name, e in sizes.items()))
            args.check = False
        report = render_pages(check=args.check)
    except (FigureError, OSError, zipfile.BadZipFile) as exc:
        print(f"docs_figures: {exc}", file=sys.stderr)
        return 2
    for page, changes in report.items():
        for change in changes:
            print(f"{page}: {change}")
    if args.check and report:
        print("figures differ from their sources: run python -m "
              "wetclutch_core.commands.docs_figures", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
