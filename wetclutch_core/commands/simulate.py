"""``wetclutch simulate``: the paper's scenario at one operating point."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from wetclutch_core.commands.args import (
    CliError,
    InvalidValue,
    add_force_argument,
    add_json_argument,
    add_operating_point_arguments,
    add_out_argument,
    add_parameter_arguments,
    add_progress_argument,
    add_solver_arguments,
    argument_problems,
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
from wetclutch_core.summary import run_summary, unreached_after_separation

#: cli.main leaves the checking of every flag to :func:`run` (one message for all problems)
VALIDATES_ALL_ARGUMENTS = True

#: time-series formats of --out, by extension
SERIES_FORMATS = ("csv", "parquet")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``wetclutch simulate``."""
    add_operating_point_arguments(parser, envelope=True)
    add_parameter_arguments(parser)
    add_solver_arguments(parser)
    parser.add_argument("--output-interval", metavar="SECONDS", type=positive_float,
                        default=None,
                        help="record the time series every SECONDS (and at the schedule's "
                             "breakpoints) instead of at every solver step; memory then grows "
                             "with --t-end / SECONDS; the metrics come from these samples")
    parser.add_argument("--profile", metavar="FILE", default=None,
                        help="run this control-pressure profile (.toml or .csv, SI: "
                             "`wetclutch optimize` writes them; docs/OPTIMIZE.md) instead of "
                             "the paper's; --pressure-mpa is then not given")
    add_out_argument(parser, "results.csv",
                     "write the time series (SI units, FMU variable names, the unit in each "
                     "column's header: 'gap[1] [m]') to .csv or .parquet (by the extension; "
                     "the folder must exist)")
    parser.add_argument("--plot", metavar="figure.png", default=None,
                        help="draw the paper's Figure 3 panels (speeds, torques, "
                             "displacements, gaps) to an image (.png, .pdf, .svg ...)")
    add_force_argument(parser, "--out or --plot")
    add_progress_argument(parser, "no progress line for long runs (shown on a terminal "
                                  "when a run takes more than a few seconds)")
    add_json_argument(parser, "print one JSON object with the metrics and solver statistics "
                              "(including the real-time factor)")


def existing_output_problems(args: argparse.Namespace) -> list[str]:
    """--out / --plot naming an existing file without --force."""
    problems = []
    for flag, path in (("--out", args.out), ("--plot", args.plot)):
        if path and path.strip() and Path(path).is_file() and not args.force:
            problems.append(f"{flag} {path!r} exists; add --force to overwrite it, or choose "
                            "another file")
    return problems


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
    problems += existing_output_problems(args)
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
        if args.profile is not None:
            scenario, bad = profile_scenario(args, scenario)
            problems += bad
        try:
            if scenario is not None:
                scenario.validate()
        except ValueError as exc:
            problems.append(str(exc))
    if isinstance(args.t_end, float):
        from wetclutch_core.solver import SolverOptions

        steps = {"max_steps": args.max_steps} if isinstance(args.max_steps, int) else {}
        interval = args.output_interval if isinstance(args.output_interval, float) else None
        problems += run_budget_problems(reference, args.t_end, options or SolverOptions(**steps),
                                        output_interval=interval)
    raise_problems(problems, "wetclutch simulate")
    return params, scenario, options


def profile_scenario(args: argparse.Namespace, paper):
    """The scenario of --profile at the flags' speed and oil temperature (the paper's
    scenario ``paper`` gives them), and its problems."""
    from wetclutch_core.profiles import ProfileError, load_profile

    problems = []
    if args.pressure_mpa is not None:
        problems.append("--pressure-mpa and --profile: the profile gives the pressure; give "
                        "one of them")
    try:
        profile = load_profile(args.profile)
    except ProfileError as exc:
        return None, problems + exc.problems
    meta = dict(paper.meta, pressure_mpa=profile.peak / 1e6)
    label = (f"{meta['rpm']:g} rpm, {meta['oil_temp_c']:g} degC, profile {args.profile} "
             f"(peak {meta['pressure_mpa']:g} MPa)")
    return profile.scenario(paper.omega_in, paper.T_oil, args.t_end, label, meta), problems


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
    progress = RunProgress(args.t_end, enabled=not (args.no_progress or args.json))
    try:
        result = simulate(params, scenario, options, progress=progress,
                          output_interval=args.output_interval)
    except SolverError as exc:
        raise CliError(f"simulation failed: {exc}") from None
    finally:
        progress.close()
    metrics = compute_metrics(result)
    # a result that cannot be written (full disk, ...) is named after the metrics are out:
    # the run's numbers are never lost with the file
    interrupted = None
    try:
        failed = write_outputs(result, args)
    except KeyboardInterrupt as exc:  # Ctrl-C while a long series is written: the finished
        interrupted = exc  # run's metrics are still printed; the file is not replaced
        failed = {flag: f"{flag} {path!r}: interrupted while writing; not written"
                  for flag, path in (("--out", args.out), ("--plot", args.plot)) if path}
    summary = run_summary(result, scenario, metrics, named={
        # the set by name (--params or the default) and the --set overrides applied to it
        "parameter_set": parameter_set_name(args), "overrides": list(args.set)})
    if args.json:
        data = {**summary, "write_errors": failed} if failed else summary
        print(json.dumps(json_safe(data), allow_nan=False))
    else:
        print_metrics(args, params, scenario, result, metrics, summary, failed)
    for text in failed.values():
        print(f"wetclutch: error: {text}", file=sys.stderr)
    if interrupted is not None:
        interrupted.reported = True  # said what was not written: no second "interrupted"
        raise interrupted
    return 1 if failed else 0


def write_outputs(result, args: argparse.Namespace) -> dict[str, str]:
    """Write --out and --plot; {flag: what went wrong, naming the file} for those that failed."""
    from wetclutch_core.commands.args import locked_output_problems

    failed = {}
    if args.out and locked_output_problems(args.out, "--out"):  # a sweep began on it since
        failed["--out"] = f"not written: {locked_output_problems(args.out, '--out')[0]}"
    elif args.out:
        try:
            write_series(result, args.out)
        except OSError as exc:
            failed["--out"] = f"cannot write --out {args.out!r}: {exc.strerror or exc}"
    if args.plot:
        from wetclutch_core.studies.plotting import plot_figure3

        try:
            plot_figure3(result, args.plot)
        except OSError as exc:
            failed["--plot"] = f"cannot write --plot {args.plot!r}: {exc.strerror or exc}"
    return failed


def parameter_set_name(args: argparse.Namespace) -> str:
    """The set's name as given to --params (a name or a file), else the default set's."""
    from wetclutch_core.parameters import default_parameter_set_name

    return args.params or default_parameter_set_name()


def print_metrics(args, params, scenario, result, metrics, summary: dict,
                  failed: dict[str, str]) -> None:
    """The metrics as text; a metric the run never reached says "not reached"."""
    engaged = math.isfinite(metrics.engagement_time_s)
    print(f"wetclutch simulate: {scenario.label}, parameters {params_label(args)}")
    print(f"  engagement time      {_fmt(metrics, 'engagement_time_s', ' s')}")
    print(f"  disengagement time   {_fmt(metrics, 'disengagement_time_s', ' s')}")
    released = result.times[-1] > scenario.release_time
    if unreached_after_separation(result, scenario, metrics):
        # no engagement, so no separation after one: U_gd "after separation" does not exist
        print("  U_gd after separation not reached (the clutch never engaged)")
    else:
        u_label = "U_gd after separation" if released else "U_gd at t_end (no release yet)"
        print(f"  {u_label} {_fmt(metrics, 'gap_deviation_coefficient')} "
              f"(printed Eq. 18, gaps 0..n)  {_fmt(metrics, 'gap_deviation_coefficient_pairs')} "
              "(pairs 1..n)")
    print(f"  peak torque          {metrics.peak_torque_Nm:.1f} N*m")
    if math.isfinite(metrics.lockup_overshoot_Nm):
        print(f"  lock-up overshoot    {metrics.lockup_overshoot_Nm:.1f} N*m above the held "
              f"torque, {metrics.lockup_overshoot_duration_s * 1e3:.1f} ms wide at half height")
    else:
        print("  lock-up overshoot    not reached (no lock before the release)")
    print(f"  energy dissipated    {metrics.energy_dissipated_J / 1e3:.2f} kJ (up to the "
          "release)")
    print(f"  solver: {result.times[-1]:.3g} s simulated in {result.wall_time_s:.3f} s "
          f"({summary['real_time_factor'] or math.inf:.0f}x real time), "
          f"{result.counters['accepted_steps']} steps, "
          f"{result.counters['rhs_evaluations']} rhs evaluations")
    if result.startup_time_s > 5.0:  # loading the cache takes ~1-2 s, compiling 12 s+
        print(f"  (first run: {result.startup_time_s:.1f} s to compile the kernels; later "
              "runs load them from the cache)")
    if (engaged or not released) and not metrics.settled:
        print("  note: the plates were still moving at t_end; U_gd after separation and "
              "the disengagement time refer to t_end (use a larger --t-end)")
    if args.out:
        print(f"  time series -> {args.out}" + (" (NOT written)" if "--out" in failed else ""))
    if args.plot:
        print(f"  figure      -> {args.plot}" + (" (NOT written)" if "--plot" in failed else ""))


class RunProgress:
    """``simulate``'s progress callback: after a few seconds of wall time, on a terminal, a
    line "simulated t of t_end s" redrawn at most every half second."""

    SHOW_AFTER_S = 3.0

    def __init__(self, t_end: float, enabled: bool = True, file=None) -> None:
        import time

        self.t_end = t_end
        self.file = file if file is not None else sys.stderr
        self.enabled = enabled and self.file.isatty()
        self._clock = time.perf_counter
        self._t0 = self._clock()
        self._last = -math.inf
        self.shown = False

    def __call__(self, t: float) -> None:
        if not self.enabled:
            return
        now = self._clock()
        if now - self._t0 < self.SHOW_AFTER_S or now - self._last < 0.5:
            return
        self._last = now
        self.shown = True
        rate = t / (now - self._t0)
        left = (self.t_end - t) / rate if rate > 0 else math.inf
        print(f"\rsimulate: {t:.4g} of {self.t_end:g} s ({100 * t / self.t_end:.0f} %), "
              f"{now - self._t0:.0f} s, about {left:.0f} s left   ", end="", file=self.file,
              flush=True)

    def close(self) -> None:
        if self.shown:
            print(file=self.file, flush=True)
            self.shown = False


def _fmt(metrics, name: str, unit: str = "") -> str:
    """A metric to the digits it is converged to (metrics.PRINTED_RESOLUTION)."""
    from wetclutch_core.metrics import printed_digits

    value = getattr(metrics, name)
    return f"{value:.{printed_digits(name)}f}{unit}" if math.isfinite(value) else "not reached"


def series_columns(result) -> list[tuple[str, str, str]]:
    """(column of the result, variable name, SI unit) of every series column, time first:
    the FMU's variable names (interface.output_variable_names)."""
    from wetclutch_core.interface import output_units, output_variable_names

    n = result.params.n_pairs
    names, units = output_variable_names(n), output_units(n)
    return [("time", "time", "s")] + [(c, names.get(c, c), units.get(c, "")) for c in
                                     result.output_names]


def write_series(result, path: str) -> None:
    """The time series to CSV (header ``NAME [UNIT]``) or Parquet (field metadata ``unit``,
    ``description`` of the schema), by the extension, atomically."""
    import numpy as np

    from wetclutch_core.io import write_atomic, write_csv_atomic

    columns = series_columns(result)
    data = [result.times] + [result[c] for c, _, _ in columns[1:]]
    if not path.lower().endswith(".parquet"):
        write_csv_atomic(path, [f"{name} [{unit}]" for _, name, unit in columns],
                         np.column_stack(data))
        return
    import pyarrow as pa
    import pyarrow.parquet as pq

    fields = [pa.field(name, pa.float64(), metadata={"unit": unit})
              for _, name, unit in columns]
    table = pa.Table.from_arrays([pa.array(d, pa.float64()) for d in data],
                                 schema=pa.schema(fields, metadata={
                                     "description": "wetclutch simulate time series, SI "
                                                    "units (field metadata 'unit')"}))
    write_atomic(path, lambda tmp: pq.write_table(table, tmp))
