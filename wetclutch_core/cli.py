"""Command line: ``wetclutch simulate | params | ...`` (display units at this edge only).

Each subcommand lives in the module that owns its work and exposes two functions,
``add_arguments(parser)`` and ``run(args) -> int``; this file only lists them.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
from collections.abc import Iterable

#: name -> (module holding ``add_arguments`` and ``run``, one-line help).  A command's module
#: is imported when the parser is built; heavy imports (fmpy, dask, SALib) live in ``run``.
COMMANDS: dict[str, tuple[str, str]] = {
    "simulate": ("wetclutch_core.cli", "run the paper's scenario at one operating point"),
    "params": ("wetclutch_core.cli", "list the parameters of a set with units and sources"),
    "calibrate": ("wetclutch_core.calibration", "fit the assumed parameters to Table 2"),
    "discriminate": ("wetclutch_core.discrimination_study",
                     "fit and compare the MODEL.md 11 sub-model variants (Table 2 only)"),
    "reproduce": ("wetclutch_core.reproduce", "reproduce the paper's sweeps and figures"),
    "sweep": ("wetclutch_core.sweep", "operating-condition / parameter sweeps (local or Dask)"),
    "sensitivity": ("wetclutch_core.sensitivity", "Sobol sensitivity indices of the metrics"),
    "cosim": ("wetclutch_core.cosim", "co-simulate the clutch FMU with the drivetrain FMU"),
}


class CliError(Exception):
    """A user error: printed as ``wetclutch: error: ...`` with exit status 2."""


def _float_type(check, requirement: str):
    """An argparse type: a finite float for which ``check(value)`` holds, else the error
    "'TEXT' must be REQUIREMENT"."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(value) or not check(value):
            raise argparse.ArgumentTypeError(f"{text!r} must be {requirement}")
        return value

    return parse


#: argparse type: a finite number > 0
positive_float = _float_type(lambda v: v > 0, "a finite number > 0")
#: argparse type: a finite number >= 0
nonnegative_float = _float_type(lambda v: v >= 0, "a finite number >= 0")
#: argparse type: an oil temperature in degC within -73..326 (200..600 K)
celsius = _float_type(lambda v: -73.15 < v <= 326.85,
                      "within -73..326 degC (200..600 K, Roelands' range)")


def add_parameter_arguments(parser: argparse.ArgumentParser) -> None:
    """--params and --set, shared by every command that builds a model."""
    parser.add_argument("--params", metavar="NAME_OR_FILE", default=None,
                        help="parameter set: a shipped name (see `wetclutch params --list`) or "
                             "a TOML file; default: the calibrated set if present, else "
                             "paper_table1")
    parser.add_argument("--set", metavar="NAME=VALUE", action="append", default=[],
                        help="override one parameter (SI units), repeatable, e.g. --set k_s=2e4")


def load_parameters_from_args(args: argparse.Namespace):
    """Parameters from --params and --set (raises CliError with every problem)."""
    from wetclutch_core.parameters import ParameterError, load_parameters, parse_assignment

    problems: list[str] = []
    changes = {}
    for text in args.set:
        try:
            name, value = parse_assignment(text)
            changes[name] = value
        except ParameterError as exc:
            problems += exc.problems
    if problems:
        raise CliError(str(ParameterError(problems, "--set")))
    try:
        params = load_parameters(args.params)
        return params.replace(**changes) if changes else params
    except ParameterError as exc:
        raise CliError(str(exc)) from None


def add_operating_point_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--rpm", type=nonnegative_float, default=None,
                        help="input speed [rpm] (default: the set's nominal, 2388 rpm)")
    parser.add_argument("--pressure-mpa", type=nonnegative_float, default=None,
                        help="maximum control pressure [MPa] (default: the set's, 1.6 MPa)")
    parser.add_argument("--oil-temp-c", type=celsius, default=None,
                        help="oil temperature [degC] (default: the set's, 40 degC)")
    parser.add_argument("--t-end", type=positive_float, default=4.0,
                        help="simulated time [s] (default: 4)")


def check_output_file(path: str, flag: str, suffixes: Iterable[str] | None = None) -> None:
    """Refuse an output path that cannot become a file before any work is done: an existing
    folder, a parent that is a file, or (with ``suffixes``) an extension not in the list."""
    from pathlib import Path

    target = Path(path)
    if target.is_dir():
        raise CliError(f"{flag} {path!r} is a folder; give a file name")
    parent = next((p for p in target.parents if p.exists()), None)
    if parent is not None and not parent.is_dir():
        raise CliError(f"{flag} {path!r}: {str(parent)!r} is a file, not a folder")
    if suffixes is not None:
        allowed = sorted(suffixes)
        if target.suffix.lower().lstrip(".") not in allowed:
            raise CliError(f"{flag} {path!r}: unsupported format "
                           f"{target.suffix or '(no extension)'!r}; use one of "
                           + ", ".join("." + s for s in allowed))


def figure_formats() -> list[str]:
    """File extensions matplotlib can write (png, pdf, svg, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return list(FigureCanvasBase.get_supported_filetypes())


def scenario_from_args(args: argparse.Namespace, params):
    from wetclutch_core.scenarios import KELVIN, RPM, paper_scenario

    rpm = args.rpm if args.rpm is not None else params.omega_in_nominal / RPM
    p_mpa = args.pressure_mpa if args.pressure_mpa is not None else params.p_max_nominal / 1e6
    t_c = args.oil_temp_c if args.oil_temp_c is not None else params.T_oil_nominal - KELVIN
    return paper_scenario(rpm=rpm, pressure_mpa=p_mpa, oil_temp_c=t_c, t_end=args.t_end)


# ---------------------------------------------------------------------------------------
# simulate
# ---------------------------------------------------------------------------------------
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
        from wetclutch_core.plotting import plot_figure3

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
        print(json.dumps(_json_safe(summary)))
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


def params_label(args: argparse.Namespace) -> str:
    from wetclutch_core.parameters import default_parameter_set_name

    label = args.params or default_parameter_set_name()
    return label + ("".join(f" {s}" for s in args.set) if args.set else "")


def _fmt(value: float, unit: str) -> str:
    return f"{value:.4f} {unit}" if math.isfinite(value) else "not reached"


def _json_safe(obj):
    """JSON has no NaN: not-reached metrics become null."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    return obj


# ---------------------------------------------------------------------------------------
# params
# ---------------------------------------------------------------------------------------
def add_params_arguments(parser: argparse.ArgumentParser) -> None:
    add_parameter_arguments(parser)
    parser.add_argument("--list", action="store_true", help="list the shipped parameter sets")
    parser.add_argument("--json", action="store_true", help="print the values as JSON")


def run_params(args: argparse.Namespace) -> int:
    """List the parameters of a set (default: the default set): name, value in SI units, unit,
    description and source (paper Table 1, a MODEL.md section, or [assumed]); --list names the
    shipped sets, --json prints the values."""
    from wetclutch_core.parameters import available_parameter_sets, fields_info

    if args.list:
        for name in available_parameter_sets():
            print(name)
        return 0
    params = load_parameters_from_args(args)
    if args.json:
        print(json.dumps(params.to_dict()))
        return 0
    for f in fields_info():
        md = f.metadata
        print(f"{f.name:24s} {getattr(params, f.name)!s:>24} {md['unit']:8s} "
              f"{md['description']}  [{md['source']}]")
    return 0


# ---------------------------------------------------------------------------------------
def _description(func) -> str:
    """A command's description: its ``run`` docstring without reST markup."""
    import inspect

    return (inspect.getdoc(func) or "").replace("``", "")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wetclutch",
        description="Wet multi-disc clutch of a helicopter transmission (Li et al., Appl. Sci. "
                    "2024, 14, 7751): simulate the paper's engagement/disengagement scenario, "
                    "reproduce its study, sweep operating conditions. SI units inside; flags "
                    "take rpm, MPa and degC.",
        epilog="Run `wetclutch COMMAND --help` for the options of a command.")
    from wetclutch_core import __version__

    parser.add_argument("--version", action="version", version=f"wetclutch {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    own = {"simulate": (add_arguments, run), "params": (add_params_arguments, run_params)}
    for name, (module_name, help_text) in COMMANDS.items():
        if name in own:
            add, handler = own[name]
        else:
            module = importlib.import_module(module_name)
            add, handler = module.add_arguments, module.run
        p = sub.add_parser(name, help=help_text, description=_description(handler))
        add(p)
        p.set_defaults(handler=handler)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help()
        return 2
    try:
        return int(args.handler(args) or 0)
    except CliError as exc:
        print(f"wetclutch: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a result file or folder that cannot be written or read
        print(f"wetclutch: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("wetclutch: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

