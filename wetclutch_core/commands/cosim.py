"""``wetclutch cosim``: flags, checks and output (the work:
:func:`wetclutch_core.cosim.study.cosimulate` and :func:`~wetclutch_core.cosim.study.study`).

    wetclutch cosim [--ssp FILE] [--step S] [--method M] [--t-end T] [--json]
    wetclutch cosim --study DOCS_DIR     # DOCS_DIR/COSIMULATION.md, figures, cosim_study.json
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from wetclutch_core.cosim.coupling import METHODS, CouplingOptions
from wetclutch_core.cosim.study import DEFAULT_SSP, _pct, _yes, cosimulate, study
from wetclutch_core.cosim.system import CosimError

#: communication steps the clutch FMU supports (docs/FMU.md, "Behaviour a master can rely on")
SUPPORTED_STEPS_S = (1e-5, 0.5)

#: acceptance check -> the relative difference it judges (NaN: a metric not reached)
_JUDGED_BY = {"engagement_time_within_2pct": "engagement_time_rel",
              "disengagement_time_within_2pct": "disengagement_time_rel",
              "locked_ripple_within_2pct_of_T_r": "locked_torque_peak_to_peak_per_T_r"}


def step_problems(step: float | None) -> list[str]:
    """--step outside the range docs/FMU.md supports."""
    low, high = SUPPORTED_STEPS_S
    if isinstance(step, float) and not low <= step <= high:
        return [f"--step {step:g}: the clutch FMU supports communication steps from {low:g} s "
                f"to {high:g} s (docs/FMU.md)"]
    return []


def failed_acceptance(report: dict) -> list[str]:
    """Acceptance checks that were measured (both runs reached the metric) and failed."""
    return [k for k, ok in report["acceptance"].items()
            if not ok and math.isfinite(report["difference"].get(_JUDGED_BY.get(k, ""),
                                                                  math.nan))]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``wetclutch cosim``."""
    from wetclutch_core.commands.args import positive_float, t_end_type

    parser.add_argument("--ssp", type=Path, default=DEFAULT_SSP,
                        help=f"SSP package (default: {DEFAULT_SSP}, built by build_fmu.py)")
    parser.add_argument("--step", type=positive_float, default=None,
                        help="communication step [s] (default: the ssd's, 1e-3; supported "
                             f"{SUPPORTED_STEPS_S[0]:g}..{SUPPORTED_STEPS_S[1]:g} s)")
    parser.add_argument("--method", choices=METHODS, default=None,
                        help="coupling method (default: the ssd's, gauss-seidel)")
    parser.add_argument("--t-end", type=t_end_type, default=None,
                        help="stop time [s] (default: the ssd's DefaultExperiment, 4 s)")
    parser.add_argument("--parameter-set", default=None, metavar="NAME",
                        help="another parameter set of the package instead of the ssd's "
                             "bindings, e.g. paper_table1")
    parser.add_argument("--ssv", type=Path, default=None, metavar="FILE",
                        help="a system-level SSP parameter set applied over the bound one "
                             "(names component.variable), e.g. the best_profile.ssv of "
                             "`wetclutch optimize`: the pressure component runs its table")
    parser.add_argument("--tolerance", type=positive_float, default=CouplingOptions.tolerance,
                        help="implicit method: interface torque tolerance [N m] "
                             f"(default {CouplingOptions.tolerance:g})")
    parser.add_argument("--json", action="store_true",
                        help="print the coupled metrics and their differences as JSON")
    parser.add_argument("--study", type=Path, default=None, metavar="DOCS_DIR",
                        help="run the step-size study (every method, h = 0.1..10 ms, and the "
                             "installed third-party masters) and write DOCS_DIR/"
                             "COSIMULATION.md, DOCS_DIR/figures/cosim_*.png")


def run(args: argparse.Namespace) -> int:
    """Co-simulate the SSP package on the paper's scenario and compare with the monolithic
    clutch FMU (its own rigid shaft).  Exit status 1 when an acceptance check that both runs
    could measure fails."""
    from wetclutch_core.commands.args import (
        CliError,
        json_safe,
        output_folder_problems,
        raise_problems,
    )

    problems = step_problems(args.step)
    if args.ssv is not None and not args.ssv.is_file():
        problems.append(f"--ssv {str(args.ssv)!r}: no such file")
    if args.ssv is not None and args.study is not None:
        problems.append("--ssv goes with a run, not with --study (the study runs the package's "
                        "own sets)")
    if args.study is not None:  # before the runs: a study takes minutes
        problems += output_folder_problems(str(args.study), "--study")
    raise_problems(problems, "cosim")
    try:
        if args.study is not None:
            for path in study(args.ssp, args.study, args.t_end, args.parameter_set):
                print(path)
            return 0
        report = cosimulate(args.ssp, args.step, args.method, args.t_end, args.parameter_set,
                            args.tolerance, args.ssv)
    except CosimError as exc:
        raise CliError(str(exc)) from None
    failed = failed_acceptance(report)
    if args.json:
        print(json.dumps(json_safe(report), indent=2, allow_nan=False))
    else:
        print_report(report)
    if failed:
        import sys

        print(f"wetclutch cosim: acceptance not met: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


def _value(v: float) -> str:
    """A metric in the table: 12 wide; one the run did not reach (NaN) says so."""
    return f"{v:12.6g}" if math.isfinite(v) else f"{'not reached':>12s}"


def print_report(report: dict) -> None:
    """The comparison as a table."""
    c, m, d = report["coupled"], report["monolithic"], report["difference"]
    print(f"{report['ssp']} ({report['parameter_set']}): {report['method']} coupling, "
          f"h = {report['step_s']:g} s, 0..{report['t_end_s']:g} s")
    print("monolithic = the clutch FMU with its own rigid shaft: the differences hold the "
          "coupling error\nand the compliant driveline's own physics (its share: "
          "docs/COSIMULATION.md)")
    print(f"{'':28s} {'coupled':>12s} {'monolithic':>12s} {'difference':>12s}")
    for key, label, unit in (("engagement_time_s", "engagement time", "s"),
                             ("disengagement_time_s", "disengagement time", "s"),
                             ("gap_deviation_coefficient", "U_gd after separation", ""),
                             ("peak_torque_Nm", "peak torque", "N m"),
                             ("locked_torque_peak_to_peak_Nm", "locked torque p-p", "N m")):
        if key == "locked_torque_peak_to_peak_Nm":  # both ~0: a ratio means nothing
            diff = f"{c[key] - m[key]:+.3g} N m" if math.isfinite(c[key] - m[key]) else "n/a"
        else:
            diff = _pct((c[key] - m[key]) / m[key]) if m[key] else "n/a"
        print(f"{label + (f' [{unit}]' if unit else ''):28s} {_value(c[key])} "
              f"{_value(m[key])} {diff:>12s}")
    read = report.get("metrics_from_fmu_outputs", {}).get("coupled", [])
    if read:
        from wetclutch_core.cosim.compare import FMU_METRIC_OUTPUTS

        print("read at the clutch FMU's own solver steps, not at the communication points: "
              + ", ".join(f"{key} ({FMU_METRIC_OUTPUTS[key]})" for key in read))
    ripple = d["locked_torque_peak_to_peak_per_T_r"]
    print(f"locked torque p-p / T_r: {100 * ripple:.3f} %; " if math.isfinite(ripple) else
          "locked torque p-p / T_r: n/a (no locked phase before the stop time); ", end="")
    print("acceptance: " + ", ".join(f"{k} {_yes(v)}" for k, v in report["acceptance"].items()))
    if not math.isfinite(m["engagement_time_s"]):
        print(f"the monolithic clutch does not engage by {report['t_end_s']:g} s: the "
              "acceptance needs a longer run (--t-end; the ssd's default is the paper's 4 s)")
    print(f"counters: {report['counters']}; wall time {report['wall_time_s']['coupled']:.2f} s "
          f"(monolithic {report['wall_time_s']['monolithic']:.2f} s)")
