"""``wetclutch calibrate``: fit a variant (default ``specified``: MODEL.md 1-8 as written) to
the paper's Table 2 and write it as a parameter set (the fitting framework, studies/fitting.py).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from wetclutch_core.commands.args import CliError, nonnegative_float, raise_problems
from wetclutch_core.commands.discriminate import (
    add_fit_arguments,
    make_map_backend,
    progress_printer,
    set_file_problems,
    settings_from_args,
)

#: cli.main leaves the checking of every flag to :func:`run` (one message for all problems)
VALIDATES_ALL_ARGUMENTS = True
DEFAULT_VARIANT = "specified"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``wetclutch calibrate``."""
    from wetclutch_core.parameters import DEFAULT_PARAMETER_SET as CALIBRATED_SET_NAME
    from wetclutch_core.studies.fitting import FitSettings

    add_fit_arguments(parser, f"variant to fit (default {DEFAULT_VARIANT})", False)
    parser.add_argument("--out", metavar="FILE.toml", default=f"{CALIBRATED_SET_NAME}.toml",
                        help="where to write the calibrated set (default: %(default)s in the "
                             "working directory; use it with --params FILE in any command)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --out")
    parser.add_argument("--u-gd-weight", type=nonnegative_float, default=None,
                        help="weight of the U_gd residuals (default: the variant's; "
                             "specified: 0.2, the separated gap pattern is not reachable, see "
                             "docs/VALIDATION.md, and a full weight would let it dictate the "
                             "times)")
    parser.add_argument("--holding-margin", type=nonnegative_float, default=None,
                        help="required static torque capacity at 1.3 MPa over T_r "
                             f"(default: the variant's, else {FitSettings.holding_margin:g})")
    parser.add_argument("--dry-run", action="store_true",
                        help="evaluate the base set's residuals only, write nothing")


def run(args: argparse.Namespace) -> int:
    """``wetclutch calibrate``: fit a variant's free parameters (default: friction_scale, A_p
    and k_s of MODEL.md 1-8) to Table 2 (MODEL.md 10).

    Writes the calibrated set (TOML with the residuals and date in its header) to --out,
    paper_calibrated.toml in the working directory by default; use it with --params FILE.
    Exit status 1 when the best member misses the holding margin (the set is still written,
    and its header says so).
    """
    from wetclutch_core.commands.args import argument_problems
    from wetclutch_core.parameters import ParameterError, load_parameters
    from wetclutch_core.studies import discrimination_study as study
    from wetclutch_core.studies.fitting import evaluate_values, expected_evaluations, fit_variant
    from wetclutch_core.studies.variants import load_variants

    problems = argument_problems(args)
    base = None
    try:
        base = load_parameters(args.base)
    except ParameterError as exc:
        problems += [f"--base {p}" for p in exc.problems]
    if not args.dry_run:
        problems += set_file_problems(args.out, "--out", args.force)
    raise_problems(problems, "wetclutch calibrate")
    variant = load_variants()[args.variant or DEFAULT_VARIANT]
    settings = settings_from_args(args, variant, u_gd_weight=args.u_gd_weight,
                                  holding_margin=args.holding_margin)
    start = {fp.name: min(max(getattr(base, fp.name), fp.lower), fp.upper)
             for fp in variant.free}
    print(f"wetclutch calibrate: variant {variant.name} on {args.base}; free: "
          + ", ".join(f"{fp.name} in [{fp.lower:g}, {fp.upper:g}]" for fp in variant.free))
    record, residuals = evaluate_values(variant, base, start, settings)
    print(f"  base set: cost {residuals.cost:.4g}")
    if args.dry_run:
        for r in residuals.items:
            print(f"    {r.name}: {r.value:+.3f}")
        return 0
    backend = make_map_backend(args.workers)
    progress, bar = progress_printer(expected_evaluations(variant, settings), "calibrate")
    try:
        fit = fit_variant(variant, base, settings, backend.map, progress)
    finally:
        bar.close()
        backend.close()
    record, _ = evaluate_values(variant, base, fit.values, settings)
    if record.error:  # every member was refused: nothing to write
        raise CliError(f"no member of the fit made a valid parameter set ({record.error}); "
                       "check the variant's fixed values and bounds in studies/variants.toml")
    lines = study.residual_lines(fit, record.points)
    checked = [r for r in record.points if r.behaviours is not None]
    holding = checked[-1].holding_ratio if checked else 0.0
    met = holding >= settings.holding_margin
    if not met:
        lines += ["", f"WARNING: the holding constraint is not met ({holding:.3f} < "
                  f"{settings.holding_margin:g} x T_r at 1.3 MPa)."]
    path = study.write_parameter_set(
        study.CALIBRATED_SET_NAME, fit, base, args.base, Path(args.out),
        ["Fit residuals (paper vs model):"] + [f"  {line}" for line in lines],
        {"holding_ratio": holding, "holding_constraint_met": bool(met)})
    print("  calibrated:")
    for fp in variant.free:
        print(f"    {fp.name:16s} = {fit.values[fp.name]:.6g}  (was {start[fp.name]:.6g})")
    for line in lines:
        print(f"    {line}")
    print(f"  parameter set -> {path}  (use it: wetclutch simulate --params {path})")
    if not met:
        print(f"wetclutch calibrate: the holding constraint is NOT met: capacity at 1.3 MPa is "
              f"{holding:.3f} x T_r, the margin asks for {settings.holding_margin:g} (try more "
              "--maxiter or --popsize, or a lower --holding-margin)", file=sys.stderr)
        return 1
    return 0


__all__ = ["CliError", "add_arguments", "run"]
