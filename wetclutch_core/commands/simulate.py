"""``wetclutch simulate``: the paper's scenario at one operating point."""

from __future__ import annotations

import argparse
import json
import math

from wetclutch_core.commands.args import (
    CliError,
    InvalidValue,
    add_operating_point_arguments,
    add_parameter_arguments,
    argument_problems,
    count_type,
    figure_formats,
    json_safe,
    output_file_problems,
    parameters_and_problems,
    params_label,
    positive_float,
    raise_problems,
    run_budget_problems,
    same_path_problems,
    scenario_from_args,
)

#: cli.main leaves the checking of every flag to :func:`run` (one message for all problems)
VALIDATES_ALL_ARGUMENTS = True

#: time-series formats of --out, by extension
SERIES_FORMATS = ("csv", "parquet")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``wetclutch simulate``."""
    add_operating_point_arguments(parser)
    add_parameter_arguments(parser)
    parser.add_argument("--rtol", type=positive_float, default=None,
                        help="relative tolerance of the solver (default 1e-4, at most 1e-2)")
    parser.add_argument("--max-steps", type=count_type(1), default=None,
                        help="step budget of the run (default 5000000); a --t-end that needs "
                             "more is refused before the run")
    parser.add_argument("--out", metavar="results.csv", default=None,
                        help="write the time series (every solver step, SI units) to .csv or "
                             ".parquet (by the extension; the folder must exist)")
    parser.add_argument("--plot", metavar="figure.png", default=None,
                        help="draw the paper's Figure 3 panels (speeds, torques, "
                             "displacements, gaps) to an image (.png, .pdf, .svg ...)")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object with the metrics and solver statistics "
                             "(including the real-time factor)")


def validate(args: argparse.Namespace):
    """Every problem of the arguments, before any work: (params, scenario, options)."""

    problems = argument_problems(args)
    problems += output_file_problems(args.out, "--out", SERIES_FORMATS)
    if args.out and args.out.lower().endswith(".parquet"):
        problems += parquet_problems("--out")
    # matplotlib only when a figure is asked for: importing it costs ~1 s of every start
    problems += output_file_problems(args.plot, "--plot",
                                     figure_formats() if args.plot is not None else None)
    problems += same_path_problems(out=args.out, plot=args.plot)
    params, bad = parameters_and_problems(args)
    problems += bad
    options, bad = solver_options(args)
    problems += bad
    # the operating point and the run's budget are checked even when the set has problems
    # (against the default set), so that one message names them all
    reference = params if params is not None else _default_parameters()
    scenario = None
    if not any(isinstance(getattr(args, n, None), InvalidValue) for n in OPERATING_FLAGS):
        scenario = scenario_from_args(args, reference)
        try:
            scenario.validate()
        except ValueError as exc:
            problems.append(str(exc))
    if isinstance(args.t_end, float):
        from wetclutch_core.solver import SolverOptions

        steps = {"max_steps": args.max_steps} if isinstance(args.max_steps, int) else {}
        problems += run_budget_problems(reference, args.t_end, options or SolverOptions(**steps))
    raise_problems(problems, "wetclutch simulate")
    return params, scenario, options


#: destinations of the operating-point flags (add_operating_point_arguments)
OPERATING_FLAGS = ("rpm", "pressure_mpa", "oil_temp_c", "t_end")


def _default_parameters():
    from wetclutch_core.parameters import load_parameters

    return load_parameters()


def solver_options(args: argparse.Namespace):
    """SolverOptions from --rtol and --max-steps, and their problems (nothing raised)."""
    from wetclutch_core.solver import SolverOptions

    changes = {k: v for k, v in (("rtol", args.rtol), ("max_steps", args.max_steps))
               if v is not None}
    if any(isinstance(v, InvalidValue) for v in changes.values()):
        return None, []  # named by argument_problems
    options = SolverOptions(**changes)
    try:
        options.validate()
    except ValueError as exc:
        flag = f"--rtol {args.rtol:g}: " if args.rtol is not None else ""
        return None, [f"{flag}{exc}"]
    return options, []


def parquet_problems(flag: str) -> list[str]:
    """pyarrow is an optional extra: say how to get it."""
    import importlib.util

    if importlib.util.find_spec("pyarrow") is None:
        return [f"{flag}: Parquet files need pyarrow, which is not installed (pip install "
                "'wetclutch[parquet]'), or use a .csv file"]
    return []


def run(args: argparse.Namespace) -> int:
    """Simulate the paper's scenario (MODEL.md 8: pressure ramp 0.2-0.35 s to p_max, hold to
    2.0 s, release ramp to 2.3 s) at one operating point; print the metrics (engagement time,
    disengagement time, U_gd after separation), optionally write the time series and Figure 3."""
    from wetclutch_core.metrics import compute_metrics
    from wetclutch_core.solver import SolverError, simulate

    params, scenario, options = validate(args)
    try:
        result = simulate(params, scenario, options)
    except SolverError as exc:
        raise CliError(f"simulation failed: {exc}") from None
    metrics = compute_metrics(result)
    if args.out:
        write_series(result, args.out)
    if args.plot:
        from wetclutch_core.studies.plotting import plot_figure3

        plot_figure3(result, args.plot)
    summary = {
        **metrics.as_dict(),
        # the operating point under the names of its flags (interface.INPUTS' display names)
        **scenario.meta,
        "simulated_time_s": float(result.times[-1]),
        "wall_time_s": result.wall_time_s,
        # simulated seconds per wall-clock second of the integration (> 1: faster than real time)
        "real_time_factor": (float(result.times[-1]) / result.wall_time_s
                             if result.wall_time_s > 0 else None),
        "startup_time_s": result.startup_time_s,
        **result.counters,
    }
    if args.json:
        print(json.dumps(json_safe(summary)))
    else:
        print(f"wetclutch simulate: {scenario.label}, parameters {params_label(args)}")
        print(f"  engagement time      {_fmt(metrics.engagement_time_s, 's')}")
        print(f"  disengagement time   {_fmt(metrics.disengagement_time_s, 's')}")
        u_label = ("U_gd after separation" if result.times[-1] > scenario.release_time
                   else "U_gd at t_end (no release yet)")
        print(f"  {u_label} {metrics.gap_deviation_coefficient:.4f} "
              f"(printed Eq. 18, gaps 0..n)  {metrics.gap_deviation_coefficient_pairs:.4f} "
              "(pairs 1..n)")
        print(f"  peak torque          {metrics.peak_torque_Nm:.1f} N*m")
        print(f"  energy dissipated    {metrics.energy_dissipated_J / 1e3:.2f} kJ")
        print(f"  solver: {result.times[-1]:.3g} s simulated in {result.wall_time_s:.3f} s "
              f"({summary['real_time_factor'] or math.inf:.0f}x real time), "
              f"{result.counters['accepted_steps']} steps, "
              f"{result.counters['rhs_evaluations']} rhs evaluations")
        if result.startup_time_s > 5.0:  # loading the cache takes ~1-2 s, compiling 12 s+
            print(f"  (first run: {result.startup_time_s:.1f} s to compile the kernels; later "
                  "runs load them from the cache)")
        if not metrics.settled:
            print("  note: the plates were still moving at t_end; U_gd after separation and "
                  "the disengagement time refer to t_end (use a larger --t-end)")
        if args.out:
            print(f"  time series -> {args.out}")
        if args.plot:
            print(f"  figure      -> {args.plot}")
    return 0


def _fmt(value: float, unit: str) -> str:
    return f"{value:.4f} {unit}" if math.isfinite(value) else "not reached"


def write_series(result, path: str) -> None:
    """The time series to CSV or Parquet (by the extension), atomically."""
    if not path.lower().endswith(".parquet"):
        result.to_csv(path)
        return
    import pyarrow as pa
    import pyarrow.parquet as pq

    from wetclutch_core.io import write_atomic

    table = pa.table({"time": result.times, **{n: result[n] for n in result.output_names}})
    write_atomic(path, lambda tmp: pq.write_table(table, tmp))
