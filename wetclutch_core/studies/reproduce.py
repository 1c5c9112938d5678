"""The paper's operating-condition study (MODEL.md 8, 10): :func:`reproduce` (the command
``wetclutch reproduce --out DIR``: commands/reproduce.py).

Three sweeps at the paper's scenario: rotation speed 888 / 1688 / 2488 rpm at 1.6 MPa (Table 2),
control pressure 1.3 / 1.5 / 1.7 MPa at 2488 rpm (Table 3), oil temperature 25 / 55 / 85 degC at
2488 rpm and 1.6 MPa (no published table: a prediction from the viscosity law, MODEL.md 6).
Writes ``DIR/results.csv`` (model, paper, relative errors), the gap responses and U_gd of each
sweep (the paper's Figures 4-6) and the summary of times and U_gd against each operating
condition (Figure 7) as PNGs, and optionally the validation report (docs/VALIDATION.md).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wetclutch_core.studies.paper_targets import (
    SWEEP_VARIABLE,
    SWEEPS,
    PaperPoint,
    PointResult,
    evaluate_point,
)

RESULT_COLUMNS = (
    "sweep", "rotation_speed_rpm", "oil_pressure_MPa", "oil_temperature_C",
    "engagement_time_s", "disengagement_time_s", "gap_deviation_coefficient",
    "gap_deviation_coefficient_pairs", "settled",
    "paper_engagement_time_s", "paper_disengagement_time_s", "paper_gap_deviation_coefficient",
    "rel_error_engagement_time", "rel_error_disengagement_time",
    "rel_error_gap_deviation_coefficient", "rel_error_gap_deviation_coefficient_pairs",
)

FIGURE_FILES = {
    "rotation_speed": "figure4_rotation_speed.png",
    "oil_pressure": "figure5_oil_pressure.png",
    "oil_temperature": "figure6_oil_temperature.png",
    "summary": "figure7_summary.png",
}


def study_points(sweeps: tuple[str, ...] | None = None,
                 points_per_sweep: int | None = None) -> list[PaperPoint]:
    """The points of the chosen sweeps (all by default); a reduced grid keeps the end points."""
    names = sweeps or tuple(SWEEPS)
    out: list[PaperPoint] = []
    for name in names:
        pts = list(SWEEPS[name])
        if points_per_sweep is not None and points_per_sweep < len(pts):
            if points_per_sweep < 2:
                raise ValueError("a sweep needs at least 2 points to show a trend")
            idx = np.unique(np.round(np.linspace(0, len(pts) - 1, points_per_sweep)).astype(int))
            pts = [pts[i] for i in idx]
        out += pts
    return out


def run_study(params, points: list[PaperPoint], t_end: float = 4.0, progress: bool = True):
    """Simulate every point; returns (list of PointResult, dict key -> SimulationResult)."""
    from wetclutch_core.progress import progress_bar

    reproduced: list[PointResult] = []
    results = {}
    bar = progress_bar(len(points), "reproduce", "run") if progress else None
    for point in points:
        row, result = evaluate_point(params, point, t_end)
        reproduced.append(row)
        if result is not None:
            results[point.key] = result
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return reproduced, results


def results_csv_text(rows: list[PointResult]) -> str:
    """results.csv: one row per point; empty cells where the paper publishes nothing."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=RESULT_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        row = {}
        for k, v in r.as_row().items():
            if v is None or (isinstance(v, float) and not math.isfinite(v)):
                row[k] = ""
            elif isinstance(v, bool):
                row[k] = "true" if v else "false"
            elif isinstance(v, float):
                row[k] = f"{v:.6g}"
            else:
                row[k] = v
        writer.writerow(row)
    return buf.getvalue()


def read_results_csv(path: str | Path) -> list[dict[str, str]]:
    """The rows of a results.csv as dicts of strings."""
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


# ---------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------
def _condition_label(point: PaperPoint, sweep: str) -> str:
    if sweep == "rotation_speed":
        return f"{point.rotation_speed_rpm:g} rpm"
    if sweep == "oil_pressure":
        return f"{point.oil_pressure_MPa:g} MPa"
    return f"{point.oil_temperature_C:g} degC"


def _shade_phases(ax, scenario) -> None:
    """Light background bands of the pressure schedule: rise, hold, release (MODEL.md 8)."""
    t = scenario.pressure_times
    ax.axvspan(t[1], t[2], color="0.85", alpha=0.5, lw=0)
    ax.axvspan(t[3], t[4], color="0.85", alpha=0.5, lw=0)


#: the inset of panel (d) starts this long after the release ramp ends (the plates have
#: separated; the gap-opening spike would otherwise set its scale)
SETTLE_AFTER_RELEASE_S = 0.3


def plot_sweep_figure(sweep: str, rows: list[PointResult], results: dict, path: Path,
                      figure_number: int) -> None:
    """Figures 4-6: gap responses h_0..h_n per condition, and U_gd of every condition."""
    from wetclutch_core.studies.plotting import pyplot, save_figure_atomic

    plt = pyplot()
    mine = [r for r in rows if r.sweep == sweep and r.point.key in results]
    if not mine:
        return
    n_cond = len(mine)
    fig, axes = plt.subplots(2, 2, figsize=(13, 8.5))
    gap_axes = list(axes.flat)[:3]
    u_ax = axes.flat[3]
    cmap = plt.get_cmap("viridis")
    cond_colors = plt.get_cmap("tab10")
    ymax = 0.0
    for r in mine:
        ymax = max(ymax, float(np.max(results[r.point.key].gaps())) * 1e3)
    for j, r in enumerate(mine[:3]):
        res = results[r.point.key]
        ax = gap_axes[j]
        gaps = res.gaps() * 1e3
        n = gaps.shape[1] - 1
        _shade_phases(ax, res.scenario)
        for g in range(n + 1):
            ax.plot(res.times, gaps[:, g], color=cmap(g / max(n, 1)), lw=1.2,
                    label=f"$h_{g}$" + (" (piston)" if g == 0 else ""))
        ax.set_ylim(0.0, ymax * 1.05)
        ax.set_xlim(0.0, res.times[-1])
        ax.set_xlabel("time [s]")
        ax.set_ylabel("gap [mm]")
        te = r.engagement_time_s
        td = r.disengagement_time_s
        ax.set_title(f"({'abc'[j]}) gaps at {_condition_label(r.point, sweep)}: "
                     f"t_e = {_fmt(te)} s, t_d = {_fmt(td)} s", fontsize=10)
        ax.grid(alpha=0.3)
        if j == 0:
            ax.legend(fontsize=7, ncol=3, loc="upper center", title="gap", title_fontsize=8)
    for j in range(n_cond, 3):
        gap_axes[j].set_visible(False)
    # the conditions' curves nearly coincide at full scale: the final values go into the
    # legend and an inset magnifies the separated phase, where they differ
    inset = u_ax.inset_axes([0.30, 0.08, 0.40, 0.40])
    release_end = float(results[mine[0].point.key].scenario.pressure_times[4])
    for j, r in enumerate(mine):
        res = results[r.point.key]
        c = cond_colors(j)
        style = {"color": c, "ls": ("-", "-.", ":")[j % 3]}
        u_ax.plot(res.times, res["U_gd"], lw=1.5, **style,
                  label=f"{_condition_label(r.point, sweep)}, Eq. 18 as printed "
                        f"(end {_fmt(r.gap_deviation_coefficient)})")
        u_ax.plot(res.times, res["U_gd_pairs"], color=c, lw=1.0, ls="--",
                  label=f"{_condition_label(r.point, sweep)}, pairs 1..n "
                        f"(end {_fmt(r.gap_deviation_coefficient_pairs)})")
        late = res.times >= release_end + SETTLE_AFTER_RELEASE_S
        inset.plot(res.times[late], res["U_gd"][late], lw=1.5, **style)
        if r.point.gap_deviation_coefficient is not None:
            u_ax.plot([res.times[-1]], [r.point.gap_deviation_coefficient], marker="*", ms=11,
                      color=c, ls="none", clip_on=False)
    inset.set_title("Eq. 18 once separated (zoom)", fontsize=7)
    inset.tick_params(labelsize=6)
    inset.grid(alpha=0.3)
    if any(r.point.gap_deviation_coefficient is not None for r in mine):
        # only where the paper gives a value for this sweep
        u_ax.plot([], [], marker="*", ms=11, color="k", ls="none", label="paper U_gd,sep")
    u_ax.set_xlabel("time [s]")
    u_ax.set_ylabel("gap deviation coefficient U_gd [-]")
    u_ax.set_title("(d) gap deviation coefficient", fontsize=10)
    u_ax.set_xlim(0.0, mine[0].point and results[mine[0].point.key].times[-1])
    u_ax.set_ylim(bottom=0.0)
    u_ax.grid(alpha=0.3)
    u_ax.legend(fontsize=7, loc="upper left")
    title = sweep_title(sweep, mine)
    fig.suptitle(f"Figure {figure_number} (model): effect of {title} on the friction pair gaps; "
                 "grey bands: pressure rise and release")
    fig.tight_layout()
    save_figure_atomic(fig, path)
    plt.close(fig)


def sweep_title(sweep: str, rows: list[PointResult]) -> str:
    """"rotation speed (1.6 MPa, 84.97 degC)": the swept quantity and the conditions every
    run of the sweep held, as they ran (the oil temperature: the set's base when the paper
    gives none)."""
    held = {"rotation speed": {f"{r.point.rotation_speed_rpm:g} rpm" for r in rows},
            "pressure": {f"{r.point.oil_pressure_MPa:g} MPa" for r in rows},
            "temperature": {f"{r.oil_temperature_C:.4g} degC" for r in rows}}
    name, swept = {"rotation_speed": ("rotation speed", "rotation speed"),
                   "oil_pressure": ("control oil pressure", "pressure"),
                   "oil_temperature": ("oil temperature", "temperature")}[sweep]
    fixed = [next(iter(v)) for k, v in held.items() if k != swept and len(v) == 1]
    return f"{name} ({', '.join(fixed)})"


def plot_summary_figure(rows: list[PointResult], path: Path) -> None:
    """Figure 7: engagement time, disengagement time and U_gd,sep against each condition."""
    from wetclutch_core.studies.plotting import pyplot, save_figure_atomic

    plt = pyplot()
    sweeps = [s for s in SWEEPS if any(r.sweep == s for r in rows)]
    metrics = (("engagement_time_s", "engagement time [s]"),
               ("disengagement_time_s", "disengagement time [s]"),
               ("gap_deviation_coefficient", "U_gd after separation [-]"))
    fig, axes = plt.subplots(len(metrics), len(sweeps), figsize=(4.4 * len(sweeps), 9.5),
                             squeeze=False)
    for col, sweep in enumerate(sweeps):
        attr, xlabel = SWEEP_VARIABLE[sweep]
        mine = [r for r in rows if r.sweep == sweep]
        x = np.array([getattr(r.point, attr) for r in mine])
        for row_i, (metric, ylabel) in enumerate(metrics):
            ax = axes[row_i, col]
            y = np.array([getattr(r, metric) for r in mine], float)
            ax.plot(x, y, "o-", color="C0", label="model")
            if metric == "gap_deviation_coefficient":
                yp = np.array([r.gap_deviation_coefficient_pairs for r in mine], float)
                ax.plot(x, yp, "s--", color="C2", label="model, pairs 1..n")
            paper = [getattr(r.point, metric) for r in mine]
            if any(v is not None for v in paper):
                xp = [xi for xi, v in zip(x, paper, strict=True) if v is not None]
                vp = [v for v in paper if v is not None]
                ax.plot(xp, vp, "k*", ms=10, ls=":", label="paper")
            ax.set_xlabel(xlabel)
            ax.set_ylabel(ylabel)
            ax.set_xticks(x)
            ax.grid(alpha=0.3)
            known = np.concatenate([y[np.isfinite(y)], np.array(
                [v for v in paper if v is not None], float)])
            if metric == "engagement_time_s" and known.size:
                ax.set_ylim(0.0, 1.15 * known.max())
            elif metric == "disengagement_time_s" and known.size:
                ax.set_ylim(known.min() - 0.3, known.max() + 0.3)
            else:
                ax.set_ylim(0.0, 1.3)
            if row_i == 0:
                ax.set_title({"rotation_speed": "(a) rotation speed sweep (Table 2)",
                              "oil_pressure": "(b) oil pressure sweep (Table 3)",
                              "oil_temperature": "(c) oil temperature sweep (predicted)"}[sweep],
                             fontsize=10)
            ax.legend(fontsize=8)
    fig.suptitle("Figure 7 (model vs paper): times and gap deviation coefficient against the "
                 "operating conditions")
    fig.tight_layout()
    save_figure_atomic(fig, path)
    plt.close(fig)


def _fmt(x: float) -> str:
    return f"{x:.3f}" if math.isfinite(x) else "n/a"


@dataclass
class Reproduction:
    """What :func:`reproduce` computed and wrote."""

    rows: list[PointResult]
    results: dict
    results_csv: Path
    figures: dict[str, Path] = field(default_factory=dict)
    report: Path | None = None


def reproduce(params, out: str | Path, sweeps: tuple[str, ...] | None = None,
              points_per_sweep: int | None = None, t_end: float = 4.0, figures: bool = True,
              report: str | Path | None = None, label: str = "", progress: bool = True
              ) -> Reproduction:
    """Run the study's points (:func:`study_points`) with ``params`` for ``t_end`` [s] each,
    write ``out/results.csv``, the Figures 4-7 (``figures``) and the validation report
    (``report``, a markdown path; ``label`` names the set in it).  ``out`` is created."""
    from wetclutch_core.io import write_text_atomic

    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    points = study_points(sweeps, points_per_sweep)
    rows, results = run_study(params, points, t_end=t_end, progress=progress)
    done = Reproduction(rows, results, folder / "results.csv")
    write_text_atomic(done.results_csv, results_csv_text(rows))
    if figures:
        for number, sweep in enumerate(SWEEPS, start=4):
            if any(r.sweep == sweep for r in rows):
                done.figures[sweep] = folder / FIGURE_FILES[sweep]
                plot_sweep_figure(sweep, rows, results, done.figures[sweep], number)
        done.figures["summary"] = folder / FIGURE_FILES["summary"]
        plot_summary_figure(rows, done.figures["summary"])
    if report is not None:
        from wetclutch_core.studies.validation_report import build_report

        done.report = Path(report)
        text = build_report(rows, results, params, label, done.figures, done.report.parent)
        write_text_atomic(done.report, text)
    return done
