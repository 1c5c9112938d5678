"""``wetclutch sensitivity``: flags, checks and output (the work:
:mod:`wetclutch_core.studies.sensitivity`)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from wetclutch_core.commands.args import (
    add_force_argument,
    add_json_argument,
    add_out_argument,
    add_resume_argument,
    add_seed_argument,
    count_type,
)
from wetclutch_core.commands.sweep import (
    _max_points,
    add_axis_arguments,
    add_execution_arguments,
    base_parameters,
    check_execution_args,
    collect_axis_specs,
    execute,
)
from wetclutch_core.studies.sensitivity import (
    DEFAULT_METRICS,
    SensitivityResult,
    analyse,
    check_factors,
    plot_indices,
    saltelli_points,
    write_indices_csv,
)
from wetclutch_core.studies.sweep.design import PAPER_RANGES


# ---------------------------------------------------------------------------------------
# wetclutch sensitivity
# ---------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``wetclutch sensitivity``."""
    add_axis_arguments(parser, hypercube_only=True)
    parser.add_argument("--samples", type=count_type(2), default=64,
                        help="base sample size N of Saltelli's design, a power of 2; the "
                             "study runs N (D + 2) points for D factors (default 64)")
    add_seed_argument(parser, "the scrambled Sobol' sequence and of the bootstrap")
    parser.add_argument("--second-order", action="store_true",
                        help="also second-order indices S2 (N (2D + 2) runs)")
    parser.add_argument("--resamples", type=count_type(1), default=200,
                        help="bootstrap resamples of the confidence intervals (default 200)")
    parser.add_argument("--metrics", default=",".join(DEFAULT_METRICS),
                        help="comma list of metrics (default: %(default)s)")
    add_execution_arguments(parser)
    add_out_argument(parser, "FILE", "keep the model runs in a .csv / .parquet sweep file "
                                     "(with --resume: compute only the runs missing from it)",
                     flag="--points-out")
    add_resume_argument(parser, "reuse the runs in --points-out")
    add_force_argument(parser, "--points-out, --out or --plot", "--resume rewrites --out "
                                                                "and --plot from the study")
    add_out_argument(parser, "indices.csv", "write the indices to CSV (the folder must exist)")
    parser.add_argument("--plot", metavar="bars.png", default=None,
                        help="bar chart of S1 and ST per factor and metric (.png, .pdf, .svg "
                             "...)")
    add_json_argument(parser, "print the indices as JSON")


def factors_from_args(args: argparse.Namespace) -> tuple[dict, dict, dict, list[str]]:
    """(factors, fixed axes, fixed parameters, problems) from the flags."""
    from wetclutch_core.studies.sweep.design import OPERATING_CONDITIONS

    specs, problems = collect_axis_specs(args)
    factors: dict[str, tuple[float, float]] = {}
    fixed_axes: dict[str, Any] = {}
    fixed_params: dict[str, Any] = {}
    for name in OPERATING_CONDITIONS:
        if getattr(args, name) is None:
            factors[name] = PAPER_RANGES[name]
    for name, spec in specs.items():
        if spec.span is not None:
            factors[name] = spec.span
        elif len(spec.values) == 1:
            target = fixed_axes if name in OPERATING_CONDITIONS else fixed_params
            target[name] = spec.values[0]
        else:
            problems.append(f"{name}: give a range start:stop (a factor) or one value (held), "
                            f"not a list of {len(spec.values)}")
    return factors, fixed_axes, fixed_params, problems


#: cli.main leaves the checking of every flag to :func:`run` (one message for all problems)
VALIDATES_ALL_ARGUMENTS = True


def validate(args: argparse.Namespace):
    """(factors, fixed axes, params, metrics) after checking every argument and output path
    (CliError naming every problem); nothing has run yet."""
    import importlib.util

    from wetclutch_core.commands.args import (
        InvalidValue,
        argument_problems,
        existing_file_problems,
        figure_formats,
        output_file_problems,
        raise_problems,
        same_path_problems,
    )
    from wetclutch_core.commands.sweep import output_problems
    from wetclutch_core.studies.sweep.metric_names import NUMERIC_METRICS

    problems = argument_problems(args)
    if importlib.util.find_spec("SALib") is None:
        problems.append("wetclutch sensitivity needs SALib, which is not installed: pip "
                        "install 'wetclutch[sensitivity]'")
    factors, fixed_axes, fixed_params, bad = factors_from_args(args)
    problems += bad
    if not isinstance(args.samples, InvalidValue):
        problems += check_factors(factors, args.samples)
    metrics = [m.strip() for m in args.metrics.split(",") if m.strip()]
    unknown = [m for m in metrics if m not in NUMERIC_METRICS]
    if unknown or not metrics:
        problems.append(f"--metrics: unknown {', '.join(unknown) or '(none given)'}; choose "
                        "from " + ", ".join(NUMERIC_METRICS))
    params, bad_params = base_parameters(args, fixed_params)
    problems += bad_params
    runs = (args.samples * (2 * len(factors) + 2 if args.second_order else len(factors) + 2)
            if isinstance(args.samples, int) else 1)
    problems += check_execution_args(args, params, runs)
    if runs > _max_points(args):
        problems.append(f"the design has {runs} runs, more than --max-points "
                        f"{_max_points(args)}; raise --max-points deliberately")
    problems += output_problems(args, "--points-out", args.points_out, args.resume)
    if args.resume and args.points_out is None:
        problems.append("--resume needs --points-out (the runs to reuse)")
    problems += output_file_problems(args.out, "--out", ["csv"])
    problems += output_file_problems(args.plot, "--plot", figure_formats())
    problems += same_path_problems(out=args.out, plot=args.plot, points_out=args.points_out)
    # --resume completes the same study: its indices and chart are rewritten from it
    problems += existing_file_problems((("--out", args.out), ("--plot", args.plot)),
                                       args.force or args.resume, "--force (or --resume)")
    raise_problems(problems, "wetclutch sensitivity")
    return factors, fixed_axes, fixed_params, params, metrics


def run(args: argparse.Namespace) -> int:
    """``wetclutch sensitivity``: Sobol indices (SALib) of the metrics with respect to the
    operating conditions and chosen parameters, from a Saltelli design run as a sweep.

    The operating conditions not given are factors over the paper's ranges (888..2488 rpm,
    1.3..1.7 MPa, 25..85 degC); give one value to hold one fixed."""
    from wetclutch_core.commands.args import json_safe

    factors, fixed_axes, fixed_params, params, metrics = validate(args)
    points = saltelli_points(factors, args.samples, args.seed, args.second_order, fixed_axes)
    sweep = execute(points, args, params, args.points_out, resume=args.resume)
    indices, skipped = analyse(factors, sweep.design_rows(), metrics, args.samples,
                               args.second_order, args.resamples, args.seed)
    result = SensitivityResult(factors, args.samples, args.second_order, indices, skipped,
                               sweep, len(points), {**fixed_axes, **fixed_params})
    if args.out:
        write_indices_csv(result, args.out)
    if args.plot and indices:
        plot_indices(result, args.plot)
    summary = {
        "factors": {n: list(v) for n, v in factors.items()}, "fixed": result.fixed,
        "samples": args.samples, "runs": len(points), "computed": sweep.n_computed,
        "failed": sweep.n_failed, "second_order": args.second_order,
        "throughput_points_per_s": sweep.throughput_points_per_s,
        "indices": indices, "skipped_metrics": skipped,
        "out": args.out, "plot": args.plot if indices else None,
        "points_out": args.points_out,
    }
    if args.json:
        print(json.dumps(json_safe(summary), allow_nan=False))
    else:
        print_summary(summary)
    return 0 if indices else 1


def print_summary(summary: dict) -> None:
    from wetclutch_core.studies.sweep.metric_names import metric_display

    names = list(summary["factors"])
    print(f"wetclutch sensitivity: {len(names)} factor(s), N = {summary['samples']}, "
          f"{summary['runs']} runs ({summary['computed']} computed, {summary['failed']} "
          "failed)")
    for n, (lo, hi) in summary["factors"].items():
        print(f"  factor {n:16s} {lo:g} .. {hi:g}")
    width = max(len(n) for n in names)
    for metric, entry in summary["indices"].items():
        print(f"  {metric_display(metric)[0]}")
        for n in names:
            print(f"    {n:{width}s}  S1 {entry['S1'][n]:6.3f} +- {entry['S1_conf'][n]:.3f}"
                  f"   ST {entry['ST'][n]:6.3f} +- {entry['ST_conf'][n]:.3f}")
    for metric, why in summary["skipped_metrics"].items():
        print(f"  {metric}: no indices: {why}", file=sys.stderr)
    for key in ("out", "plot", "points_out"):
        if summary[key]:
            print(f"  {key.replace('_', ' ')} -> {summary[key]}")
