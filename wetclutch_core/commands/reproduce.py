"""``wetclutch reproduce --out DIR``: flags, checks and output (the work:
:func:`wetclutch_core.studies.reproduce.reproduce`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from wetclutch_core.commands.args import (
    add_force_argument,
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
    add_force_argument(parser, "results.csv, figure or --report of this run")
    add_progress_argument(parser)


def existing_outputs(args: argparse.Namespace) -> list[tuple[str, str]]:
    """(flag, path) of every file this run would write (results.csv, the figures unless
    --no-figures, --report)."""
    from wetclutch_core.studies.reproduce import FIGURE_FILES

    folder = Path(args.out)
    names = ["results.csv"] + ([] if args.no_figures else list(FIGURE_FILES.values()))
    paths = [("--out", str(folder / n)) for n in names]
    if args.report:
        paths.append(("--report", args.report))
    return paths


def release_end_s() -> float:
    """When the paper's release ramp ends (MODEL.md 8): the disengagement starts there."""
    from wetclutch_core.scenarios import paper_scenario_si

    return float(paper_scenario_si(1.0, 1.0, 313.15).pressure_times[-1])


def t_end_problems(t_end: float) -> list[str]:
    """A --t-end that ends before the disengagement the study measures can begin."""
    end = release_end_s()
    if t_end <= end:
        return [f"--t-end {t_end:g}: the study measures the disengagement, which starts when "
                f"the release ramp ends at {end:g} s; give more than {end:g} s (the paper "
                "simulates 4 s)"]
    return []


def report_problems(report: str | None, out: str | None) -> list[str]:
    """--report's path; its folder may also be --out, which the run creates."""
    from wetclutch_core.commands.args import output_file_problems

    if (report and report.strip() and out and out.strip() and not Path(out).exists()
            and Path(report).parent.resolve() == Path(out).resolve()):
        # only the format can be checked now; --out's own checks cover the folder
        suffix = Path(report).suffix.lower().lstrip(".")
        if suffix not in REPORT_FORMATS:
            return [f"--report {report!r}: unsupported format {Path(report).suffix!r}; use "
                    "one of " + ", ".join("." + s for s in REPORT_FORMATS)]
        return []
    return output_file_problems(report, "--report", REPORT_FORMATS)


#: file formats of --report
REPORT_FORMATS = ("md", "markdown", "txt")


def unreached_metrics(rows) -> list[str]:
    """"sweep point: metric" for every metric the paper publishes that the run did not reach
    (or, for the disengagement and U_gd, reached only at t_end with the plates moving)."""
    import math

    missing = []
    for r in rows:
        for metric in ("engagement_time_s", "disengagement_time_s",
                       "gap_deviation_coefficient"):
            # plates still moving at t_end: the times after the release refer to t_end
            at_t_end = metric != "engagement_time_s" and not r.settled
            if getattr(r.point, metric) is not None and (
                    at_t_end or not math.isfinite(getattr(r, metric))):
                missing.append(f"{r.point.sweep} {r.point.rotation_speed_rpm:g} rpm "
                               f"{r.point.oil_pressure_MPa:g} MPa: {metric}")
    return missing


def validate(args: argparse.Namespace):
    """(params, output folder) after checking every argument and output path (one CliError
    naming every problem); nothing is created yet."""
    from wetclutch_core.commands.args import (
        InvalidValue,
        argument_problems,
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
    problems += report_problems(args.report, args.out)
    if args.out and args.out.strip():
        from wetclutch_core.commands.args import existing_file_problems

        problems += existing_file_problems(existing_outputs(args), args.force)
    if params is not None and isinstance(args.t_end, float):
        problems += run_budget_problems(params, args.t_end, SolverOptions())
        problems += t_end_problems(args.t_end)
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
    missing = unreached_metrics(done.rows)
    if missing:
        import sys

        print(f"wetclutch reproduce: {len(missing)} metric(s) the paper publishes were not "
              f"reached (not comparable): {'; '.join(missing[:5])}"
              + (f"; and {len(missing) - 5} more" if len(missing) > 5 else ""), file=sys.stderr)
        return 1
    return 0
