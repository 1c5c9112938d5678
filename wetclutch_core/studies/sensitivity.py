"""Sobol sensitivity indices of the metrics: the Python API (the command:
commands/sensitivity.py).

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

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from wetclutch_core.studies.sweep.design import clean_float, value_problems
from wetclutch_core.studies.sweep.run import SweepResult, run_sweep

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
    from wetclutch_core.studies.sweep.metric_names import metric_display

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
        ax.set_title(metric_display(metric)[0], fontsize=9)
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
