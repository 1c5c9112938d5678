"""``wetclutch simulate``: the paper's scenario at one operating point."""

from __future__ import annotations

import argparse
import json
import math

from wetclutch_core.commands.args import (
    CliError,
    add_operating_point_arguments,
    add_parameter_arguments,
    check_output_file,
    figure_formats,
    json_safe,
    load_parameters_from_args,
    params_label,
    positive_float,
    scenario_from_args,
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``wetclutch simulate``."""
    add_operating_point_arguments(parser)
    add_parameter_arguments(parser)
    parser.add_argument("--rtol", type=positive_float, default=None,
                        help="relative tolerance of the solver (default 1e-4)")
    parser.add_argument("--out", metavar="results.csv", default=None,
                        help="write the time series (every solver step, SI units) to CSV")
    parser.add_argument("--plot", metavar="figure.png", default=None,
                        help="draw the paper's Figure 3 panels (speeds, torques, "
                             "displacements, gaps) to a PNG")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object with the metrics and solver statistics")


def run(args: argparse.Namespace) -> int:
    """Simulate the paper's scenario (MODEL.md 8: pressure ramp 0.2-0.35 s to p_max, hold to
    2.0 s, release ramp to 2.3 s) at one operating point; print the metrics (engagement time,
    disengagement time, U_gd after separation), optionally write the time series and Figure 3."""
    from wetclutch_core.metrics import compute_metrics
    from wetclutch_core.solver import SolverError, SolverOptions, simulate

    if args.out:
        check_output_file(args.out, "--out")
    if args.plot:
        check_output_file(args.plot, "--plot", figure_formats())
    params = load_parameters_from_args(args)
    scenario = scenario_from_args(args, params)
    try:
        scenario.validate()
    except ValueError as exc:
        raise CliError(str(exc)) from None
    options = SolverOptions() if args.rtol is None else SolverOptions(rtol=args.rtol)
    try:
        options.validate()
    except ValueError as exc:
        raise CliError(str(exc)) from None
    try:
        result = simulate(params, scenario, options)
    except SolverError as exc:
        raise CliError(f"simulation failed: {exc}") from None
    metrics = compute_metrics(result)
    if args.out:
        result.to_csv(args.out)
    if args.plot:
        from wetclutch_core.studies.plotting import plot_figure3

        plot_figure3(result, args.plot)
    summary = {
        **metrics.as_dict(),
        "rotation_speed_rpm": scenario.meta["rpm"],
        "oil_pressure_MPa": scenario.meta["pressure_mpa"],
        "oil_temperature_C": scenario.meta["oil_temp_c"],
        "simulated_time_s": float(result.times[-1]),
        "wall_time_s": result.wall_time_s,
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
        print(f"  solver: {result.times[-1]:.3g} s simulated in {result.wall_time_s:.3f} s, "
              f"{result.counters['accepted_steps']} steps, "
              f"{result.counters['rhs_evaluations']} rhs evaluations")
        if result.startup_time_s > 1.0:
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
