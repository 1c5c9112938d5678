"""``python -m wetclutch_core.commands.docs_figures [--check] [measure-wheel WHEEL |
measure-fmus DIST | optimize-runs DIST [NAME ...]]``: re-render the figures of README.md and
docs/*.md from their result files (:mod:`wetclutch_core.studies.docs_figures`), or, with
``--check``, name those that differ (exit 1); ``measure-wheel`` first counts the numba cache a
built wheel ships into docs/measurements.json, ``measure-fmus DIST`` the sizes and parts of the
self-contained FMUs of DIST; ``optimize-runs`` first runs the documented ``wetclutch optimize``
designs (all, or the NAMEs of ``studies.optimize.docs_figures.RUNS``; the worked example with
``--ssp-check DIST``) and records their reports in docs/optimize/.  Exit status 2 when a source
is missing."""

from __future__ import annotations

import argparse
import sys
import zipfile
from pathlib import Path

from wetclutch_core.studies.docs_figures import (
    MEASUREMENTS,
    ROOT,
    FigureError,
    measure_fmus,
    measure_wheel,
    render_pages,
)
from wetclutch_core.studies.optimize.docs_figures import RUNS as OPTIMIZE_RUNS


def optimize_runs(fmu_dir: Path, names: list[str]) -> int:
    """Run the documented optimize designs ``names`` (the example with ``--ssp-check
    fmu_dir``) and record their reports and figures in the docs; 0, or the failing run's
    exit status."""
    import tempfile

    from wetclutch_core.cli import main as cli
    from wetclutch_core.studies.optimize.docs_figures import record, record_paper_check

    with tempfile.TemporaryDirectory(prefix="wetclutch_optimize_docs_") as tmp:
        for name in names:
            out = Path(tmp) / name
            extra = ["--ssp-check", str(fmu_dir)] if name == "example" else []
            status = cli(["optimize", *OPTIMIZE_RUNS[name], *extra, "--out", str(out),
                          "--no-progress"])
            if status not in (0, 1):  # 1: a finished run whose SSP check failed (recorded)
                return status
            print(f"{name}: {record(name, out, ROOT)}")
    if "example" in names:
        print(f"the paper's SSP check: {record_paper_check(fmu_dir, ROOT)}")
    return 0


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
    runs = sub.add_parser("optimize-runs", help="run the documented `wetclutch optimize` "
                                                "designs and record their reports in "
                                                "docs/optimize/ (minutes)")
    runs.add_argument("fmu_dir", type=Path, metavar="DIST",
                      help="the folder of WetClutchDrivetrain.ssp (python build_fmu.py)")
    runs.add_argument("names", nargs="*", metavar="NAME",
                      help=f"runs to make (default all: {', '.join(OPTIMIZE_RUNS)})")
    args = parser.parse_args(argv)
    if args.command == "optimize-runs":
        unknown = [n for n in args.names if n not in OPTIMIZE_RUNS]
        if unknown:
            parser.error(f"unknown run(s) {', '.join(unknown)}: known are "
                         f"{', '.join(OPTIMIZE_RUNS)}")
        names = args.names or list(OPTIMIZE_RUNS)
        if "example" in names:  # before any run: the example's SSP check needs the package
            from wetclutch_core.studies.optimize.ssp_check import SSP, package_problems

            ssp = args.fmu_dir / SSP
            bad = package_problems(ssp) if ssp.is_file() else [
                f"{ssp}: no such file (python build_fmu.py --out {args.fmu_dir})"]
            if bad:
                parser.error("; ".join(bad))
        status = optimize_runs(args.fmu_dir, names)
        if status:
            return status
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
