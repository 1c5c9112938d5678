"""``wetclutch reproduce --out DIR``: flags, checks and output (the work:
:func:`wetclutch_core.studies.reproduce.reproduce`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from wetclutch_core.commands.args import (
    add_out_argument,
    add_parameter_arguments,
    add_progress_argument,
    add_t_end_argument,
    count_type,
)
from wetclutch_core.studies.paper_targets import SWEEPS

#: cli.main leaves the checking of every flag to :func:`run` (one message for all problems)
VALIDATES_ALL_ARGUMENTS = True


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``wetclutch reproduce``."""
    add_out_argument(parser, "DIR", "output folder for results.csv and the figures (created)",
                     required=True)
    add_parameter_arguments(parser)
    parser.add_argument("--sweeps", nargs="+", choices=tuple(SWEEPS), default=None,
                        help="sweeps to run (default: all three)")
    parser.add_argument("--points-per-sweep", type=count_type(2), default=None,
                        help="reduced grid: this many points per sweep, end points kept "
                             "(default: all)")
    add_t_end_argument(parser, 4.0, "simulated time of each run [s] (default 4, the paper's)")
    parser.add_argument("--no-figures", action="store_true", help="write results.csv only")
    parser.add_argument("--report", metavar="VALIDATION.md", default=None,
                        help="also write the validation report (markdown) from this run "
                             "(its folder must exist, or be --out)")
    add_progress_argument(parser)


def validate(args: argparse.Namespace):
    """(params, output folder) after checking every argument and output path (one CliError
    naming every problem); nothing is created yet."""
    from wetclutch_core.commands.args import (
        InvalidValue,
        argument_problems,
        output_file_problems,
        output_folder_problems,
        parameters_and_problems,
        raise_problems,
        run_budget_problems,
    )
    from wetclutch_core.solver import SolverOptions
    from wetclutch_core.studies.reproduce import study_points

    problems = argument_problems(args)
    params, bad = parameters_and_problems(args)
    problems += bad
    if not isinstance(args.points_per_sweep, InvalidValue):
        try:
            study_points(tuple(args.sweeps) if args.sweeps else None, args.points_per_sweep)
        except ValueError as exc:
            problems.append(str(exc))
    problems += output_folder_problems(args.out, "--out")
    problems += output_file_problems(args.report, "--report", ["md", "markdown", "txt"])
    if params is not None and isinstance(args.t_end, float):
        problems += run_budget_problems(params, args.t_end, SolverOptions())
    raise_problems(problems, "wetclutch reproduce")
    return params, Path(args.out)


def run(args: argparse.Namespace) -> int:
    """``wetclutch reproduce``: the paper's speed, pressure and oil-temperature sweeps.

    Writes DIR/results.csv (model, paper and relative errors), the paper's Figures 4-7 as PNGs and,
    with --report, the validation report.
    """
    from wetclutch_core.commands.args import CliError, params_label
    from wetclutch_core.studies.reproduce import _fmt, reproduce, study_points

    params, out = validate(args)
    label = params_label(args)
    sweeps = tuple(args.sweeps) if args.sweeps else None
    n_runs = len(study_points(sweeps, args.points_per_sweep))
    print(f"wetclutch reproduce: {n_runs} runs, parameters {label}")
    try:
        done = reproduce(params, out, sweeps, args.points_per_sweep, t_end=args.t_end,
                         figures=not args.no_figures, report=args.report, label=label,
                         progress=not args.no_progress)
    except OSError as exc:
        raise CliError(f"cannot write in {str(out)!r}: {exc}") from None
    for r in done.rows:
        p = r.point
        print(f"  {p.sweep:16s} {p.rotation_speed_rpm:6g} rpm {p.oil_pressure_MPa:4g} MPa "
              f"{r.oil_temperature_C:4g} degC: t_e {_fmt(r.engagement_time_s)} s, "
              f"t_d {_fmt(r.disengagement_time_s)} s, U_gd {_fmt(r.gap_deviation_coefficient)}"
              f" (pairs {_fmt(r.gap_deviation_coefficient_pairs)})"
              + (f"  [{r.error}]" if r.error else ""))
    print(f"  results -> {done.results_csv}")
    for path in done.figures.values():
        print(f"  figure  -> {path}")
    if done.report is not None:
        print(f"  report  -> {done.report}")
    return 0
