"""Argument types, shared flags and checks of the ``wetclutch`` commands (display units here).

Every command module imports what it needs from here; :mod:`wetclutch_core.cli` only dispatches.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Iterable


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


def input_type(var):
    """An argparse type for an interface input given in its display unit: a finite number
    whose SI value is inside the input's envelope (the message gives the range and why)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        problems = var.problems(var.to_si(value)) if math.isfinite(value) else ["not finite"]
        if problems:
            e = var.envelope
            raise argparse.ArgumentTypeError(
                f"{text!r} must be within {var.to_display(e.lower.value):.6g}.."
                f"{var.to_display(e.upper.value):.6g} {var.display_unit} "
                f"(lower: {e.lower.source}; upper: {e.upper.source})")
        return value

    return parse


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
    """One flag per operating-point input of ``interface.INPUTS`` (display units), and
    --t-end."""
    from wetclutch_core.interface import operating_point_inputs
    from wetclutch_core.scenarios import PAPER_T_END

    for var in operating_point_inputs():
        parser.add_argument("--" + var.display_name.replace("_", "-"), type=input_type(var),
                            default=None, dest=var.display_name,
                            help=f"{var.display_help} (default: the set's "
                                 f"{var.nominal_field})")
    parser.add_argument("--t-end", type=positive_float, default=PAPER_T_END,
                        help=f"simulated time [s] (default: {PAPER_T_END:g})")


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
    """The paper's scenario at the flags' operating point (each converted to SI once, here;
    an absent flag takes the set's nominal SI value).  Envelope warnings go to stderr."""
    import sys

    from wetclutch_core.interface import operating_point_inputs
    from wetclutch_core.scenarios import paper_scenario_si

    si, display = {}, {}
    for var in operating_point_inputs():
        given = getattr(args, var.display_name, None)
        si[var.name] = var.nominal(params) if given is None else var.to_si(given)
        display[var.display_name] = var.to_display(si[var.name]) if given is None else given
    scenario = paper_scenario_si(si["omega_in"], si["p_control"], si["T_oil"], args.t_end,
                                 display=display)
    for text in scenario.envelope_warnings():
        print(f"wetclutch: warning: {text}", file=sys.stderr)
    return scenario


def params_label(args: argparse.Namespace) -> str:
    from wetclutch_core.parameters import default_parameter_set_name

    label = args.params or default_parameter_set_name()
    return label + ("".join(f" {s}" for s in args.set) if args.set else "")


def json_safe(obj):
    """JSON has no NaN: not-reached metrics become null."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    return obj
