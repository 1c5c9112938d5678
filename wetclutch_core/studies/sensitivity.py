"""Sobol sensitivity indices of the metrics: ``wetclutch sensitivity`` and its Python API.

Variance-based (Sobol') indices of each metric Y with respect to factors X_i sampled
uniformly over their ranges (SALib):

    S1_i = V[E(Y | X_i)] / V(Y)              first order: the share of X_i alone
    ST_i = E[V(Y | X_~i)] / V(Y)              total: X_i with all its interactions
    S2_ij                                     second order (``--second-order``)

estimated from Saltelli's extension of the Sobol' sequence: ``N (D + 2)`` model runs for
D factors (``N (2D + 2)`` with second order), bootstrap confidence intervals
(``--resamples``).  The model runs are a sweep, executed by the sweep engine (local
processes or Dask, failures recorded, ``--points-out`` with ``--resume``).

Factors: the operating conditions over the paper's ranges (888..2488 rpm, 1.3..1.7 MPa,
25..85 degC) unless given otherwise (a range ``start:stop``, or one value to hold it), plus
any parameter given as a range with ``--set NAME=start:stop``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from wetclutch_core.studies.sweep.design import PAPER_RANGES, clean_float, value_problems
from wetclutch_core.studies.sweep.run import (
    SweepResult,
    _max_points,
    add_axis_arguments,
    add_execution_arguments,
    base_parameters,
    check_execution_args,
    collect_axis_specs,
    execute,
    run_sweep,
)

#: metrics analysed unless --metrics says otherwise
DEFAULT_METRICS = ("engagement_time_s", "disengagement_time_s", "gap_deviation_coefficient",
                   "peak_torque_Nm", "energy_dissipated_J")


@dataclass
class SensitivityResult:
    """Indices per metric (``indices[metric][index][factor]``), and what was left out."""

    factors: dict[str, tuple[float, float]]
    samples: int
    second_order: bool
    indices: dict[str, dict[str, Any]]
    skipped: dict[str, str]  # metric -> why it has no indices
    sweep: SweepResult | None = None
    n_runs: int = 0
    fixed: dict[str, Any] = field(default_factory=dict)


def saltelli_points(factors: Mapping[str, tuple[float, float]], samples: int, seed: int = 0,
                    second_order: bool = False,
                    fixed: Mapping[str, Any] | None = None) -> list[dict[str, Any]]:
    """Saltelli's design (SALib ``sample.sobol``) over ``factors`` as sweep points."""
    from SALib.sample import sobol as sobol_sample

    problem = _problem(factors)
    matrix = sobol_sample.sample(problem, samples, calc_second_order=second_order, seed=seed)
    names = list(factors)
    return [{**(fixed or {}), **{n: clean_float(float(v)) for n, v in zip(names, row,
                                                                        strict=True)}}
            for row in matrix]


def _problem(factors: Mapping[str, tuple[float, float]]) -> dict:
    return {"num_vars": len(factors), "names": list(factors),
            "bounds": [[float(lo), float(hi)] for lo, hi in factors.values()]}


def check_factors(factors: Mapping[str, tuple[float, float]], samples: int) -> list[str]:
    """Every problem of a factor set and a base sample size (nothing raised)."""
    from wetclutch_core.studies.sweep.design import axis_kind, axis_names

    problems = []
    if not factors:
        problems.append("no factor: give at least one range, e.g. --rpm 888:2488")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 2 \
            or samples & (samples - 1):
        problems.append(f"samples = {samples!r}: must be a power of 2 >= 2 (the balance of "
                        "the Sobol' sequence), e.g. 64 or 128")
    for name, span in factors.items():
        if name not in axis_names():
            problems += value_problems(name, None)
            continue
        if axis_kind(name) != "float":
            problems.append(f"{name}: a factor must be real-valued ({name} takes "
                            f"{axis_kind(name)} values; hold it fixed)")
            continue
        lo, hi = (float(v) for v in span)
        if not lo < hi:
            problems.append(f"{name} = {span!r}: expected (low, high) with low < high")
        problems += value_problems(name, lo) + value_problems(name, hi)
    return problems


def analyse(factors: Mapping[str, tuple[float, float]], rows: Sequence[dict | None],
            metrics: Sequence[str], samples: int, second_order: bool = False,
            resamples: int = 200, seed: int = 0) -> tuple[dict, dict]:
    """Sobol indices (SALib ``analyze.sobol``) of each metric from the rows of the design.

    A metric with a failed point, a NaN value (not reached) or no variance has no indices;
    the second dict says why.
    """
    import numpy as np
    from SALib.analyze import sobol as sobol_analyze

    problem = _problem(factors)
    names = list(factors)
    indices: dict[str, dict[str, Any]] = {}
    skipped: dict[str, str] = {}
    failed = sum(r is None or r["status"] != "ok" for r in rows)
    for metric in metrics:
        if failed:
            skipped[metric] = (f"{failed} of {len(rows)} runs failed (see the points file); "
                               "Sobol estimates need every run")
            continue
        y = np.array([r[metric] for r in rows], dtype=float)
        if not np.all(np.isfinite(y)):
            skipped[metric] = (f"{int(np.sum(~np.isfinite(y)))} of {len(y)} runs have no "
                               "value (not reached within t_end)")
            continue
        if np.ptp(y) == 0.0:
            skipped[metric] = "constant over the design (no variance to apportion)"
            continue
        res = sobol_analyze.analyze(problem, y, calc_second_order=second_order,
                                    num_resamples=resamples,
                                    # a Generator: SALib ignores a falsy seed such as 0
                                    seed=np.random.default_rng(seed),
                                    print_to_console=False)
        entry = {key: dict(zip(names, (float(v) for v in res[key]), strict=True))
                 for key in ("S1", "S1_conf", "ST", "ST_conf")}
        if second_order:
            entry["S2"] = {f"{a}:{b}": float(res["S2"][i, j])
                           for i, a in enumerate(names) for j, b in enumerate(names) if j > i}
        entry["variance"] = float(np.var(y))
        indices[metric] = entry
    return indices, skipped


def sobol_indices(factors: Mapping[str, tuple[float, float]], samples: int = 64,
                  seed: int = 0, metrics: Sequence[str] = DEFAULT_METRICS,
                  second_order: bool = False, resamples: int = 200,
                  fixed: Mapping[str, Any] | None = None,
                  **sweep_options: Any) -> SensitivityResult:
    """Sample, run (``run_sweep(**sweep_options)``) and analyse: the whole study in one call.

    ``factors``: axis name -> (low, high), e.g. ``{"rpm": (888, 2488), "k_s": (1e5, 1e6)}``;
    ``fixed``: axes held at one value; ``sweep_options``: ``workers``, ``scheduler``,
    ``params``, ``t_end``, ``options``, ``out``, ``resume``, ``progress``.
    """
    from wetclutch_core.parameters import ParameterError

    problems = check_factors(factors, samples)
    for name, value in (fixed or {}).items():
        problems += value_problems(name, value)
    if problems:
        raise ParameterError(problems, "sensitivity")
    points = saltelli_points(factors, samples, seed, second_order, fixed)
    sweep = run_sweep(points, **sweep_options)
    indices, skipped = analyse(factors, sweep.design_rows(), metrics, samples, second_order,
                               resamples, seed)
    return SensitivityResult(dict(factors), samples, second_order, indices, skipped, sweep,
                             len(points), dict(fixed or {}))


# ---------------------------------------------------------------------------------------
# figure and files
# ---------------------------------------------------------------------------------------
def plot_indices(result: SensitivityResult, path) -> None:
    """Bar chart: S1 and ST (with their confidence intervals) of every factor, per metric."""
    import numpy as np

    from wetclutch_core.studies.plotting import pyplot, save_figure_atomic
    from wetclutch_core.studies.sweep.plots import METRIC_LABELS

    plt = pyplot()
    metrics = list(result.indices)
    if not metrics:
        raise ValueError("no metric has indices")
    names = list(result.factors)
    ncols = min(3, len(metrics))
    nrows = math.ceil(len(metrics) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols, 3.8 * nrows), squeeze=False)
    x = np.arange(len(names))
    for ax, metric in zip(axes.flat, metrics, strict=False):
        entry = result.indices[metric]
        for offset, key, color in ((-0.2, "S1", "C0"), (0.2, "ST", "C3")):
            values = [entry[key][n] for n in names]
            conf = [entry[f"{key}_conf"][n] for n in names]
            ax.bar(x + offset, values, 0.4, yerr=conf, capsize=3, color=color,
                   label={"S1": "first order S1", "ST": "total ST"}[key])
        ax.set_xticks(x, names, rotation=20)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylim(min(-0.05, ax.get_ylim()[0]), max(1.05, ax.get_ylim()[1]))
        ax.set_title(METRIC_LABELS.get(metric, (metric,))[0], fontsize=9)
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(metrics):]:
        ax.set_visible(False)
    fig.suptitle(f"Sobol indices, Saltelli sample N = {result.samples} ({result.n_runs} runs); "
                 "whiskers: 95 % bootstrap intervals", fontsize=10)
    fig.tight_layout()
    save_figure_atomic(fig, path)
    plt.close(fig)


def write_indices_csv(result: SensitivityResult, path) -> None:
    """metric, factor, S1, S1_conf, ST, ST_conf; one row per (metric, factor), atomically."""
    import csv
    import io

    from wetclutch_core.io import write_text_atomic

    buffer = io.StringIO()
    out = csv.writer(buffer, lineterminator="\n")
    out.writerow(["metric", "factor", "low", "high", "S1", "S1_conf", "ST", "ST_conf"])
    for metric, entry in result.indices.items():
        for name, (lo, hi) in result.factors.items():
            out.writerow([metric, name, repr(float(lo)), repr(float(hi))]
                         + [repr(entry[k][name]) for k in ("S1", "S1_conf", "ST", "ST_conf")])
    write_text_atomic(path, buffer.getvalue())


# ---------------------------------------------------------------------------------------
# wetclutch sensitivity
# ---------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``wetclutch sensitivity``."""
    from wetclutch_core.commands.args import count_type, seed_type

    add_axis_arguments(parser, hypercube_only=True)
    parser.add_argument("--samples", type=count_type(2), default=64,
                        help="base sample size N of Saltelli's design, a power of 2; the "
                             "study runs N (D + 2) points for D factors (default 64)")
    parser.add_argument("--seed", type=seed_type, default=0,
                        help="seed of the scrambled Sobol' sequence and of the bootstrap "
                             "(default 0)")
    parser.add_argument("--second-order", action="store_true",
                        help="also second-order indices S2 (N (2D + 2) runs)")
    parser.add_argument("--resamples", type=count_type(1), default=200,
                        help="bootstrap resamples of the confidence intervals (default 200)")
    parser.add_argument("--metrics", default=",".join(DEFAULT_METRICS),
                        help="comma list of metrics (default: %(default)s)")
    add_execution_arguments(parser)
    parser.add_argument("--points-out", metavar="FILE", default=None,
                        help="keep the model runs in a .csv / .parquet sweep file (with "
                             "--resume: compute only the runs missing from it)")
    parser.add_argument("--resume", action="store_true",
                        help="reuse the runs in --points-out")
    parser.add_argument("--force", action="store_true",
                        help="overwrite an existing --points-out")
    parser.add_argument("--out", metavar="indices.csv", default=None,
                        help="write the indices to CSV (the folder must exist)")
    parser.add_argument("--plot", metavar="bars.png", default=None,
                        help="bar chart of S1 and ST per factor and metric (.png, .pdf, .svg "
                             "...)")
    parser.add_argument("--json", action="store_true", help="print the indices as JSON")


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
        figure_formats,
        output_file_problems,
        raise_problems,
        same_path_problems,
    )
    from wetclutch_core.studies.sweep.engine import METRIC_COLUMNS
    from wetclutch_core.studies.sweep.run import output_problems

    problems = argument_problems(args)
    if importlib.util.find_spec("SALib") is None:
        problems.append("wetclutch sensitivity needs SALib, which is not installed: pip "
                        "install 'wetclutch[sensitivity]'")
    factors, fixed_axes, fixed_params, bad = factors_from_args(args)
    problems += bad
    if not isinstance(args.samples, InvalidValue):
        problems += check_factors(factors, args.samples)
    metrics = [m.strip() for m in args.metrics.split(",") if m.strip()]
    unknown = [m for m in metrics if m not in METRIC_COLUMNS or m == "settled"]
    if unknown or not metrics:
        problems.append(f"--metrics: unknown {', '.join(unknown) or '(none given)'}; choose "
                        "from " + ", ".join(m for m in METRIC_COLUMNS if m != "settled"))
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
        print(json.dumps(json_safe(summary)))
    else:
        print_summary(summary)
    return 0 if indices else 1


def print_summary(summary: dict) -> None:
    from wetclutch_core.studies.sweep.plots import METRIC_LABELS

    names = list(summary["factors"])
    print(f"wetclutch sensitivity: {len(names)} factor(s), N = {summary['samples']}, "
          f"{summary['runs']} runs ({summary['computed']} computed, {summary['failed']} "
          "failed)")
    for n, (lo, hi) in summary["factors"].items():
        print(f"  factor {n:16s} {lo:g} .. {hi:g}")
    width = max(len(n) for n in names)
    for metric, entry in summary["indices"].items():
        print(f"  {METRIC_LABELS[metric][0]}")
        for n in names:
            print(f"    {n:{width}s}  S1 {entry['S1'][n]:6.3f} +- {entry['S1_conf'][n]:.3f}"
                  f"   ST {entry['ST'][n]:6.3f} +- {entry['ST_conf'][n]:.3f}")
    for metric, why in summary["skipped_metrics"].items():
        print(f"  {metric}: no indices: {why}", file=sys.stderr)
    for key in ("out", "plot", "points_out"):
        if summary[key]:
            print(f"  {key.replace('_', ' ')} -> {summary[key]}")
