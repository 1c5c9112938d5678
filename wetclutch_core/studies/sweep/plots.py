"""Figures of a sweep: metric maps over two axes, and the paper's Figure 7 style summary.

Only points with ``status == "ok"`` are drawn.  Where a sweep varies more axes than a figure
shows, each drawn value is the mean over the other axes (the title says over how many).
"""

from __future__ import annotations

import math
import os
from collections import defaultdict
from collections.abc import Sequence

import numpy as np

from wetclutch_core.studies.plotting import pyplot, save_figure_atomic
from wetclutch_core.studies.sweep.design import OPERATING_CONDITIONS, clean_float, parameter_fields
from wetclutch_core.studies.sweep.engine import STATUS_OK
from wetclutch_core.studies.sweep.metric_names import (  # noqa: F401 (METRIC_LABELS: API)
    METRIC_LABELS,
    NUMERIC_METRICS,
    metric_display,
)

AXIS_LABELS = {
    "rpm": "input speed [rpm]",
    "pressure_mpa": "max. control pressure [MPa]",
    "oil_temp_c": "oil temperature [degC]",
}


def axis_label(name: str) -> str:
    if name in AXIS_LABELS:
        return AXIS_LABELS[name]
    f = parameter_fields().get(name)
    return f"{name} [{f.metadata['unit']}]" if f is not None else name


def metric_label(name: str) -> str:
    label, _, unit = metric_display(name)
    return f"{label} [{unit}]"


def _ok(rows: Sequence[dict]) -> list[dict]:
    return [r for r in rows if r.get("status") == STATUS_OK]


def _value(row: dict, metric: str) -> float:
    v = row.get(metric)
    return float(v) * metric_display(metric)[1] if v is not None else math.nan


def _grouped_mean(rows: Sequence[dict], keys: Sequence[str], metric: str):
    """{tuple of axis values: (mean of the finite metric values, count)}."""
    groups: dict[tuple, list[float]] = defaultdict(list)
    for r in rows:
        groups[tuple(clean_float(float(r[k])) for k in keys)].append(_value(r, metric))
    out = {}
    for key, vals in groups.items():
        finite = [v for v in vals if math.isfinite(v)]
        out[key] = (float(np.mean(finite)) if finite else math.nan, len(vals))
    return out


def _edges(values: np.ndarray) -> np.ndarray:
    """Cell edges halfway between sorted centres (one cell of width 1 around a lone value)."""
    if values.size == 1:
        return np.array([values[0] - 0.5, values[0] + 0.5])
    mid = 0.5 * (values[1:] + values[:-1])
    return np.concatenate([[2 * values[0] - mid[0]], mid, [2 * values[-1] - mid[-1]]])


def plot_metric_maps(rows: Sequence[dict], x: str, y: str, path: str | os.PathLike,
                     metrics: Sequence[str] = NUMERIC_METRICS) -> None:
    """One panel per metric over axes ``x`` and ``y``.

    A full grid in (x, y) is drawn as cells (values printed when the grid is small), any
    other design (a Latin hypercube) as coloured points.
    """
    plt = pyplot()
    ok = _ok(rows)
    if not ok:
        raise ValueError("no successful points to draw")
    xs = np.unique([clean_float(float(r[x])) for r in ok])
    ys = np.unique([clean_float(float(r[y])) for r in ok])
    ncols = min(3, len(metrics))
    nrows = math.ceil(len(metrics) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.2 * ncols, 4.2 * nrows), squeeze=False)
    for ax, metric in zip(axes.flat, metrics, strict=False):
        means = _grouped_mean(ok, (x, y), metric)
        per_cell = max(n for _, n in means.values())
        full_grid = len(means) == xs.size * ys.size and xs.size > 1 and ys.size > 1
        if full_grid:
            grid = np.full((ys.size, xs.size), np.nan)
            for (xv, yv), (mean, _) in means.items():
                grid[np.searchsorted(ys, yv), np.searchsorted(xs, xv)] = mean
            mesh = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(grid),
                                 cmap="viridis", shading="flat")
            if xs.size * ys.size <= 64:
                for i, yv in enumerate(ys):
                    for j, xv in enumerate(xs):
                        if math.isfinite(grid[i, j]):
                            ax.text(xv, yv, f"{grid[i, j]:.4g}", ha="center", va="center",
                                    fontsize=7, color="w")
        else:
            keys = list(means)
            mesh = ax.scatter([k[0] for k in keys], [k[1] for k in keys],
                              c=[means[k][0] for k in keys], cmap="viridis", s=28)
        fig.colorbar(mesh, ax=ax, label=metric_label(metric))
        ax.set_xlabel(axis_label(x))
        ax.set_ylabel(axis_label(y))
        title = metric_display(metric)[0]
        if per_cell > 1:
            title += f"\n(mean over {per_cell} points of the other axes)"
        ax.set_title(title, fontsize=9)
    for ax in list(axes.flat)[len(metrics):]:
        ax.set_visible(False)
    fig.suptitle(f"wetclutch sweep: metrics over {x} and {y} ({len(ok)} points)")
    fig.tight_layout()
    save_figure_atomic(fig, path)
    plt.close(fig)


def _trend(rows: Sequence[dict], axis: str, metric: str, max_levels: int = 25,
           bins: int = 10) -> tuple[list[float], list[float]]:
    """Mean of ``metric`` per value of ``axis`` (a grid), or per equal-width bin of it (a
    scattered design with more than ``max_levels`` distinct values)."""
    means = _grouped_mean(rows, (axis,), metric)
    if len(means) <= max_levels:
        keys = sorted(means)
        return [k[0] for k in keys], [means[k][0] for k in keys]
    xs = np.array([float(r[axis]) for r in rows])
    vs = np.array([_value(r, metric) for r in rows])
    edges = np.linspace(xs.min(), xs.max(), bins + 1)
    which = np.clip(np.searchsorted(edges, xs, side="right") - 1, 0, bins - 1)
    centres, values = [], []
    for b in range(bins):
        inside = (which == b) & np.isfinite(vs)
        if inside.any():
            centres.append(0.5 * (edges[b] + edges[b + 1]))
            values.append(float(vs[inside].mean()))
    return centres, values


def plot_figure7(rows: Sequence[dict], path: str | os.PathLike,
                 conditions: Sequence[str] | None = None) -> None:
    """Paper Figure 7 style: engagement time, disengagement time and U_gd vs each condition.

    One column per operating condition that varies in the sweep (or ``conditions``); each
    panel shows every point (dots) and, for designs with few distinct values, the mean over
    the other axes (line).  The U_gd row draws both variants (Eq. 18 as printed, pairs).
    """
    plt = pyplot()
    ok = _ok(rows)
    if not ok:
        raise ValueError("no successful points to draw")
    if conditions is None:
        conditions = [c for c in OPERATING_CONDITIONS
                      if len({clean_float(float(r[c])) for r in ok}) > 1]
        if not conditions:
            raise ValueError("no operating condition varies in this sweep")
    panels = [("engagement_time_s",), ("disengagement_time_s",),
              ("gap_deviation_coefficient", "gap_deviation_coefficient_pairs")]
    fig, axes = plt.subplots(len(panels), len(conditions),
                             figsize=(4.4 * len(conditions), 8.5), squeeze=False)
    for j, cond in enumerate(conditions):
        for i, metrics in enumerate(panels):
            ax = axes[i, j]
            for metric, style in zip(metrics, ("o-", "s--"), strict=False):
                xs = np.array([float(r[cond]) for r in ok])
                vs = np.array([_value(r, metric) for r in ok])
                label = metric_display(metric)[0]
                ax.plot(xs, vs, style[0], ms=3, alpha=0.35, color=f"C{metrics.index(metric)}")
                centres, means = _trend(ok, cond, metric)
                ax.plot(centres, means, style, color=f"C{metrics.index(metric)}",
                        label=label)
            if len(metrics) > 1:
                ax.legend(fontsize=7)
                ax.set_ylabel("U_gd after separation [-]")
            else:
                ax.set_ylabel(metric_label(metrics[0]))
            ax.grid(alpha=0.3)
            if i == len(panels) - 1:
                ax.set_xlabel(axis_label(cond))
    fig.suptitle(f"wetclutch sweep: times and U_gd vs operating conditions ({len(ok)} points; "
                 "lines: mean over the other axes, in bins for scattered designs)",
                 fontsize=10)
    fig.tight_layout()
    save_figure_atomic(fig, path)
    plt.close(fig)
