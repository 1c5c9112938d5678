"""``wetclutch discriminate``: fit, assess and compare the MODEL.md 11 variants of
``studies/variants.toml`` (the fitting framework: studies/fitting.py).

Also the flags every fit shares (:func:`add_fit_arguments`: --variant, --base, --maxiter,
--popsize, --seed, --u-gd-variant, --points, --workers), used by ``wetclutch calibrate`` too.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from wetclutch_core.commands.args import CliError, count_type, raise_problems, seed_type


def _default_out() -> Path:
    from wetclutch_core.studies.discrimination_study import default_study_dir

    study = default_study_dir()
    # a wheel's shipped study is for reading: new records go to ./docs/discrimination
    return Path("docs") / "discrimination" if "study_data" in study.parts else study


#: the study's folder: the checkout's docs/discrimination wherever the command runs
DEFAULT_OUT = _default_out()

#: cli.main leaves the checking of every flag to :func:`run` (one message for all problems)
VALIDATES_ALL_ARGUMENTS = True


def add_fit_arguments(parser: argparse.ArgumentParser, variant_help: str,
                      repeat_variant: bool) -> None:
    """The flags of a fit: which variant(s), from which set, the optimiser's budget.  A flag
    left out takes the variant's own setting (variants.toml), else FitSettings' default."""
    from wetclutch_core.studies.variants import (
        U_GD_VARIANTS,
        load_variants,
        shipped_fits,
        variant_summary,
    )

    names = tuple(load_variants())
    fits = shipped_fits()
    parser.add_argument("--variant", action="append" if repeat_variant else "store",
                        choices=names, default=None, help=variant_help + ": " + "; ".join(
                            variant_summary(v, fits) for v in load_variants().values()))
    parser.add_argument("--base", default="paper_table1", metavar="NAME_OR_FILE",
                        help="parameter set the variant starts from (default %(default)s)")
    parser.add_argument("--maxiter", type=count_type(1), default=None,
                        help="differential-evolution generations (default: the variant's)")
    parser.add_argument("--popsize", type=count_type(1), default=None,
                        help="population per free parameter (default: the variant's)")
    parser.add_argument("--seed", type=seed_type, default=None,
                        help="random seed of the global fit (default: the variant's)")
    parser.add_argument("--u-gd-variant", choices=U_GD_VARIANTS, default=None,
                        help="U_gd fitted and judged: Eq. 18 as printed (gaps 0..n) or the n "
                             "pairs (default: the variant's)")
    parser.add_argument("--points", metavar="RPM,RPM", default=None,
                        help="the Table 2 speeds fitted (default all three: 888,1688,2488)")
    parser.add_argument("--workers", type=count_type(0), default=2,
                        help="sweep-engine worker processes (default %(default)s; 0 = here)")


def settings_from_args(args: argparse.Namespace, variant, **more):
    """The variant's FitSettings with every flag given (CliError for bad --points)."""
    from wetclutch_core.studies.fitting import settings_for, table2_points

    points = None
    if args.points:
        try:
            rpms = [float(x) for x in args.points.split(",") if x.strip()]
        except ValueError:
            raise CliError(f"--points {args.points!r}: give Table 2 speeds in rpm separated by "
                           "commas, e.g. 888,2488") from None
        try:
            points = table2_points(rpms)
        except ValueError as exc:
            raise CliError(f"--points {args.points!r}: {exc}") from None
    return settings_for(variant, maxiter=args.maxiter, popsize=args.popsize, seed=args.seed,
                        u_gd_variant=args.u_gd_variant, points=points, **more)


def make_map_backend(workers: int):
    """A started sweep-engine backend: ``workers`` processes (capped at the CPUs), 0 = here."""
    from wetclutch_core.studies.sweep.engine import InProcessBackend, make_backend, worker_count

    if workers == 0:
        backend = InProcessBackend()
    else:
        count, note = worker_count(workers, points=10**9)
        if note:
            print(f"wetclutch: {note}", file=sys.stderr)
        backend = make_backend(count)
    backend.start()
    return backend


def progress_printer(total: int, label: str):
    """(progress callback, bar) for a fit: the bar counts members and shows the best cost."""
    from wetclutch_core.commands.progress import progress_bar

    bar = progress_bar(total, label, "member")
    best = [math.inf]

    def progress(n_new: int, cost: float) -> None:
        best[0] = min(best[0], cost)
        bar.update(n_new)
        bar.set_postfix(best=f"{best[0]:.3g}")

    return progress, bar


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``wetclutch discriminate``."""
    from wetclutch_core.parameters import REPRODUCTION_PARAMETER_SET as REPRODUCTION_SET_NAME

    add_fit_arguments(parser, "variant to fit (repeatable; default: all)", True)
    parser.add_argument("--fit-u-gd-trend", action="store_true", default=None,
                        help="also fit Table 2's U_gd speed trend (the relative change of "
                             "U_gd,sep from 888 to 2488 rpm against the paper's -1.1 %%, over a "
                             "5 %% tolerance; default: the variant's)")
    parser.add_argument("--check-all", action="store_true", default=None,
                        help="check the five behaviours of MODEL.md 8 at every fitted speed "
                             "(default: the variant's, else at the last) and at Table 1's "
                             "2388 rpm, and that the pack settles there and at the 1.3 MPa "
                             "engagement check")
    parser.add_argument("--leave-one-out", action="store_true",
                        help="for each fitted speed: fit on the others and predict it; prints "
                             "the predictions, writes no record")
    parser.add_argument("--start-from", metavar="RECORD.json", default=None,
                        help="instead of the global fit, continue another fit locally: "
                             "Nelder-Mead from the fitted values in this record (a "
                             "discriminate JSON holding every free parameter of the one "
                             "--variant)")
    parser.add_argument("--refine-evaluations", type=count_type(2), default=400,
                        help="members the --start-from continuation may evaluate "
                             "(default %(default)s)")
    parser.add_argument("--out", default=str(DEFAULT_OUT), metavar="FOLDER",
                        help="where the study's JSON/CSV go (default %(default)s)")
    parser.add_argument("--assess-only", action="store_true",
                        help="re-assess the fitted values already in --out, fit nothing")
    parser.add_argument("--records-only", action="store_true",
                        help="neither fit nor assess: rebuild summary.csv (and --write-set) from "
                             "the records already in --out")
    parser.add_argument("--retire", metavar="VARIANT", action="append", default=None,
                        help="neither fit nor assess: move the record of VARIANT (repeatable) "
                             "from --out into its history.csv, the search history the report "
                             "renders, e.g. once a refit replaces the shipped variant (then "
                             "remove its table from studies/variants.toml)")
    parser.add_argument("--write-set", metavar="FILE.toml", nargs="?", default=None,
                        const=f"{REPRODUCTION_SET_NAME}.toml",
                        help="write the --variant named (or else the best variant keeping all "
                             "five behaviours of MODEL.md 8) "
                             f"as the parameter set {REPRODUCTION_SET_NAME} (default file: "
                             "%(const)s in the working directory; the shipped copy lives in "
                             "wetclutch_core/parameter_sets/)")
    parser.add_argument("--force", action="store_true",
                        help="overwrite the records of the fitted variants in --out and an "
                             "existing --write-set file")


def output_problems(args: argparse.Namespace, out_dir: Path, names: list[str]) -> list[str]:
    """What is wrong with --out and --write-set, checked before any fit: --out must be a
    folder (created if missing, its parent must exist); records of the variants to fit are
    not overwritten without --force; --write-set is a .toml file in an existing folder."""
    problems = []
    if out_dir.exists() and not out_dir.is_dir():
        problems.append(f"--out {str(out_dir)!r} is a file; give a folder")
    elif not out_dir.exists() and not out_dir.parent.is_dir():
        problems.append(f"--out {str(out_dir)!r}: folder {str(out_dir.parent)!r} does not "
                        "exist (create it first)")
    elif out_dir.is_dir() and not args.force and not (args.assess_only or args.leave_one_out):
        taken = [n for n in names if (out_dir / f"{n}.json").exists()]
        if taken:
            problems.append(f"--out {str(out_dir)!r} already holds the records of "
                            f"{', '.join(taken)}; add --force to refit them, or give another "
                            "folder")
    if args.write_set:
        problems += set_file_problems(args.write_set, "--write-set", args.force)
    return problems


def set_file_problems(text: str, flag: str, force: bool) -> list[str]:
    """A parameter-set file to write: .toml, not a folder, in an existing folder, not
    overwritten without --force."""
    target = Path(text)
    if target.suffix.lower() != ".toml":
        return [f"{flag} {text!r}: a parameter set is a .toml file"]
    if target.is_dir():
        return [f"{flag} {text!r} is a folder; give a file name"]
    if not target.parent.resolve().is_dir():
        return [f"{flag} {text!r}: folder {str(target.parent)!r} does not exist (create it "
                "first)"]
    if target.exists() and not force:
        return [f"{flag} {text!r} exists; add --force to overwrite it"]
    return []


def run(args: argparse.Namespace) -> int:
    """``wetclutch discriminate``: global fit of each MODEL.md 11 variant to Table 2 only,
    then Table 3 (validation), temperature sweep (prediction), behaviours, identifiability.

    Writes one JSON per variant and summary.csv (docs/discrimination by default); the
    validation report quotes them.  With --leave-one-out: fits on all Table 2 speeds but one
    and prints the prediction of the one left out, for each.
    """
    from wetclutch_core.commands.args import argument_problems
    from wetclutch_core.parameters import ParameterError, load_parameters
    from wetclutch_core.studies import discrimination_study as study
    from wetclutch_core.studies.variants import load_variants

    variants = load_variants()
    out_dir = Path(args.out)
    names = [] if args.records_only or args.retire else (args.variant or list(variants))
    problems = argument_problems(args) + output_problems(args, out_dir, names)
    raise_problems(problems, "wetclutch discriminate")
    try:
        base = load_parameters(args.base)
    except ParameterError as exc:
        raise CliError(str(exc)) from None
    if args.retire:
        try:
            print(f"  retired {', '.join(args.retire)} -> "
                  f"{study.retire_records(out_dir, args.retire)}")
        except ValueError as exc:
            raise CliError(f"--retire: {exc}") from None
    try:
        previous = {r["variant"]: r for r in study.load_records(out_dir)} \
            if args.assess_only else {}
    except study.RecordError as exc:
        raise CliError(str(exc)) from None
    if args.assess_only and not all(n in previous for n in names):
        raise CliError(f"--assess-only: no fitted record in {out_dir} for "
                       + ", ".join(n for n in names if n not in previous))
    start, start_name = start_values(args, names)
    chosen = {name: settings_from_args(args, variants[name], u_gd_trend=args.fit_u_gd_trend,
                                       check_all=args.check_all) for name in names}
    backend = make_map_backend(args.workers) if names else None
    try:
        for name, settings in chosen.items():
            variant = variants[name]
            if args.leave_one_out:
                _leave_one_out(variant, base, settings, backend.map, out_dir)
                continue
            if args.assess_only:
                fit = study.fit_from_record(variant, previous[name])
            else:
                fit = _fit(args, variant, base, settings, backend.map, start, start_name)
            print(f"  {name}: cost {fit.cost:.4g} after {fit.evaluations} members "
                  f"({fit.wall_time_s:.0f} s); assessing ...", flush=True)
            assessment = study.assess(variant, base, fit.values, backend.map,
                                      fit.settings.u_gd_variant)
            ident = study.identifiability(fit, base, backend.map)
            path = study.write_record(study.study_record(fit, assessment, ident, args.base),
                                      out_dir)
            print(f"  {name}: {assessment['targets_met']} of {assessment['targets']} "
                  f"acceptance items met -> {path}", flush=True)
    finally:
        if backend is not None:
            backend.close()
    if args.leave_one_out:
        return 0
    try:
        return _write_outputs(args, out_dir, base)
    except study.RecordError as exc:
        raise CliError(str(exc)) from None


def _fit(args, variant, base, settings, map_fn, start, start_name):
    from wetclutch_core.studies.fitting import expected_evaluations, fit_variant, refine_variant

    if start is not None:
        progress, bar = progress_printer(args.refine_evaluations, f"refine {variant.name}")
        try:
            return refine_variant(variant, base, settings, start, args.refine_evaluations,
                                  f"{args.start_from} ({start_name})", progress)
        finally:
            bar.close()
    progress, bar = progress_printer(expected_evaluations(variant, settings),
                                     f"fit {variant.name}")
    try:
        return fit_variant(variant, base, settings, map_fn, progress)
    finally:
        bar.close()


def _leave_one_out(variant, base, settings, map_fn, out_dir: Path) -> None:
    from wetclutch_core.studies.fitting import (
        expected_evaluations,
        leave_one_out,
        leave_one_out_lines,
    )

    n = len(settings.points)
    if n < 2:
        raise CliError("--leave-one-out needs at least two --points")
    per_fit = expected_evaluations(variant, settings)
    progress, bar = progress_printer(n * per_fit, f"leave-one-out {variant.name}")
    try:
        results = leave_one_out(variant, base, settings, map_fn, progress)
    finally:
        bar.close()
    print(f"  {variant.name}, leave-one-out:")
    for line in leave_one_out_lines(results):
        print(f"    {line}")
    from wetclutch_core.studies.fitting import write_leave_one_out

    print(f"  leave-one-out -> {write_leave_one_out(results, variant.name, out_dir)}")


def _write_outputs(args: argparse.Namespace, out_dir: Path, base) -> int:
    from wetclutch_core.studies import discrimination_study as study

    records = study.load_records(out_dir)
    if not records and args.retire:
        print(f"  no records left in {out_dir}")
        return 0
    if not records:
        raise CliError(f"no study records in {out_dir}: run `wetclutch discriminate` first")
    print(f"  summary -> {study.write_summary(records, out_dir)}")
    if args.write_set:
        from wetclutch_core.studies.discrimination_report import best_variant

        chosen = [r for r in records if args.variant and r["variant"] in args.variant]
        if args.variant and len(chosen) != 1:
            raise CliError(f"--write-set with --variant needs exactly one record of those "
                           f"variants in {out_dir} (found {len(chosen)})")
        # the variant named (the set that predicts best, docs/VALIDATION.md), else the best fit
        best = chosen[0] if chosen else best_variant(records)
        if best is None:
            raise CliError("no variant is converged in its numerical bands (the true stick "
                           "of MODEL.md 11k, stick_friction = 1): "
                           f"{study.REPRODUCTION_SET_NAME} not written")
        path = study.write_reproduction_set(best, base, args.base, Path(args.write_set))
        print(f"  best variant {best['variant']} -> {path}")
    return 0


def start_values(args: argparse.Namespace, names: list[str]) -> tuple[dict | None, str]:
    """The fitted values of ``--start-from`` (and the variant they were fitted for), checked
    against the one variant to refine; (None, "") without it."""
    import json

    from wetclutch_core.studies.variants import load_variants

    if args.start_from is None:
        return None, ""
    if args.assess_only or args.records_only or args.leave_one_out or len(names) != 1:
        raise CliError("--start-from continues one fit: give exactly one --variant, without "
                       "--assess-only, --records-only or --leave-one-out")
    path = Path(args.start_from)
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
        start = {p["name"]: float(p["value"]) for p in record["free"]}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CliError(f"--start-from {args.start_from!r}: not a discriminate record "
                       f"({exc.__class__.__name__}: {exc})") from None
    missing = [fp.name for fp in load_variants()[names[0]].free if fp.name not in start]
    if missing:
        raise CliError(f"--start-from {args.start_from!r} has no value of "
                       f"{', '.join(missing)}, a free parameter of {names[0]}")
    return start, str(record.get("variant", "?"))
