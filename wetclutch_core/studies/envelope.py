"""The model across its operating envelope: maps of the metrics, their trends, locking.

Where the paper's tables sit at a few points, a reviewer asks what the model does between and
beyond them.  :func:`envelope_maps` runs the paper's scenario (MODEL.md 8) on three planes
through the base point (2488 rpm, 1.6 MPa, the set's base oil temperature):

* speed x pressure at the base oil temperature,
* speed x oil temperature at 1.6 MPa,
* pressure x oil temperature at 2488 rpm,

over rpm 500-3500, 0.8-2.4 MPa and 20-120 degC (the envelope of ``interface.INPUTS`` the
issue of the prediction asks for).  :func:`trend_table` says for each metric along each axis
whether it is monotone on every line of every plane, and :func:`locking_check` checks the one
fact every clutch must show: where the torque capacity exceeds the load by a clear margin, the
output locks within the pressure hold.

Nothing here is fitted: every number is a prediction of the set's parameters.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wetclutch_core.parameters import ClutchParameters

#: axes of the maps (display units): the envelope of the prediction (rpm, MPa, degC)
RPM_AXIS = (500.0, 1000.0, 1500.0, 2000.0, 2500.0, 3000.0, 3500.0)
PRESSURE_AXIS = (0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 2.2, 2.4)
TEMPERATURE_AXIS = (20.0, 40.0, 60.0, 80.0, 100.0, 120.0)
BASE_RPM, BASE_PRESSURE_MPA = 2488.0, 1.6
#: the metrics mapped: (attribute of metrics.Metrics, label, unit)
METRICS = (("engagement_time_s", "t_e", "s"), ("disengagement_time_s", "t_d", "s"),
           ("gap_deviation_coefficient", "U_gd (printed)", "1"),
           ("gap_deviation_coefficient_pairs", "U_gd (pairs)", "1"))
#: sliding-torque capacity over the load above which the clutch must lock within the hold
CLEAR_MARGIN = 1.2
#: sliding speeds [m/s] over which the capacity's minimum is taken (standstill to 3500 rpm at
#: the mean radius)
CAPACITY_SPEEDS = (0.0, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0)


@dataclass
class Plane:
    """One map: the metrics on a grid of two operating conditions (display units)."""

    name: str
    x_name: str
    x: tuple[float, ...]
    y_name: str
    y: tuple[float, ...]
    #: metric attribute -> array (len(y), len(x)); nan where the run failed or never engaged
    values: dict[str, np.ndarray] = field(default_factory=dict)
    #: sliding-capacity margin of each point (nan where not engaged)
    capacity: np.ndarray | None = None
    settled: np.ndarray | None = None


def plane_definitions(base_oil_c: float) -> list[tuple[str, str, tuple, str, tuple, dict]]:
    """(name, x axis, x values, y axis, y values, fixed conditions) of the three planes."""
    return [
        ("speed x pressure", "rpm", RPM_AXIS, "pressure_mpa", PRESSURE_AXIS,
         {"oil_temp_c": base_oil_c}),
        ("speed x oil temperature", "rpm", RPM_AXIS, "oil_temp_c", TEMPERATURE_AXIS,
         {"pressure_mpa": BASE_PRESSURE_MPA}),
        ("pressure x oil temperature", "pressure_mpa", PRESSURE_AXIS, "oil_temp_c",
         TEMPERATURE_AXIS, {"rpm": BASE_RPM}),
    ]


def run_condition(params: ClutchParameters, rpm: float, pressure_mpa: float,
                  oil_temp_c: float) -> tuple[dict[str, float], float, bool]:
    """(metrics, sliding-capacity margin, settled) of the paper's scenario at one point."""
    from wetclutch_core.metrics import compute_metrics
    from wetclutch_core.scenarios import paper_scenario
    from wetclutch_core.solver import SolverError, simulate

    try:
        result = simulate(params, paper_scenario(rpm=rpm, pressure_mpa=pressure_mpa,
                                                 oil_temp_c=oil_temp_c))
    except SolverError:
        return {m: math.nan for m, _, _ in METRICS}, math.nan, False
    m = compute_metrics(result)
    return ({name: getattr(m, name) for name, _, _ in METRICS},
            sliding_capacity_ratio(params, result), m.settled)


def sliding_capacity_ratio(params: ClutchParameters, result) -> float:
    """Smallest sliding-torque capacity over the load T_r, from the clamp at the end of the
    hold (MODEL.md 4-5, 11c): n (2 pi/3)(R_o^3 - R_i^3) f(T_oil, v, P) P with P = F_end / A_n,
    minimised over the sliding speeds of :data:`CAPACITY_SPEEDS`.

    The static capacity (v = 0) says whether a locked clutch holds; whether a slipping one
    can reach lock-up is the sliding capacity's question, and the smallest over the speeds it
    must pass through is the conservative answer.
    """
    from wetclutch_core.studies.objective import capacity_ratio

    t = result.times
    k = min(int(np.searchsorted(t, result.scenario.release_time)) - 1, t.size - 1)
    clamp = float(result["clamp_force"][max(k, 0)])
    if clamp <= 0.0 or params.T_r <= 0.0:
        return 0.0 if params.T_r > 0.0 else math.inf
    return capacity_ratio(params, clamp, float(result.scenario.T_oil), CAPACITY_SPEEDS)


def envelope_maps(params: ClutchParameters, base_oil_c: float,
                  map_fn: Callable = map, progress: Callable[[int], None] | None = None
                  ) -> list[Plane]:
    """Run every point of the three planes (``map_fn`` may be a process pool's map)."""
    planes = []
    for name, xn, xs, yn, ys, fixed in plane_definitions(base_oil_c):
        tasks = []
        for yv in ys:
            for xv in xs:
                cond = {**fixed, xn: xv, yn: yv}
                tasks.append((params, cond["rpm"], cond["pressure_mpa"], cond["oil_temp_c"]))
        outputs = list(map_fn(_run_task, tasks))
        if progress is not None:
            progress(len(tasks))
        plane = Plane(name, xn, xs, yn, ys)
        shape = (len(ys), len(xs))
        for metric, _, _ in METRICS:
            plane.values[metric] = np.array([o[0][metric] for o in outputs]).reshape(shape)
        plane.capacity = np.array([o[1] for o in outputs]).reshape(shape)
        plane.settled = np.array([o[2] for o in outputs]).reshape(shape)
        planes.append(plane)
    return planes


def _run_task(task: tuple) -> tuple[dict[str, float], float, bool]:
    return run_condition(*task)


@dataclass(frozen=True)
class Trend:
    """How one metric changes along one axis, over every line of the planes that vary it."""

    metric: str
    axis: str
    direction: str  # "rises", "falls", "flat" or "not monotone"
    lines: int
    exceptions: tuple[str, ...]  # lines that break the direction, "plane at y=..": changes


def flat_step(metric: str) -> float:
    """A change below half the printed resolution of ``metric`` counts as flat: the metrics
    are converged to that (metrics.PRINTED_RESOLUTION, bench/bench_convergence.py)."""
    from wetclutch_core.metrics import PRINTED_RESOLUTION

    return 0.5 * PRINTED_RESOLUTION[metric]


def _direction(values: np.ndarray, flat: float = 0.0) -> int:
    """+1 rising, -1 falling, 0 flat, 2 not monotone (steps within ``flat`` count as
    either)."""
    v = values[np.isfinite(values)]
    if v.size < 2:
        return 0
    d = np.diff(v)
    up, down = np.any(d > flat), np.any(d < -flat)
    if up and down:
        return 2
    return 1 if up else (-1 if down else 0)


def trend_table(planes: Sequence[Plane]) -> list[Trend]:
    """For each metric and axis: the direction on most lines, and the lines that differ."""
    names = {1: "rises", -1: "falls", 0: "flat", 2: "not monotone"}
    out = []
    for metric, _, _ in METRICS:
        for axis in ("rpm", "pressure_mpa", "oil_temp_c"):
            seen: list[tuple[int, str]] = []
            flat = flat_step(metric)
            for plane in planes:
                grid = plane.values[metric]
                if plane.x_name == axis:
                    seen += [(_direction(grid[j, :], flat), f"{plane.name} at {plane.y_name}="
                              f"{plane.y[j]:g}") for j in range(len(plane.y))]
                elif plane.y_name == axis:
                    seen += [(_direction(grid[:, i], flat), f"{plane.name} at {plane.x_name}="
                              f"{plane.x[i]:g}") for i in range(len(plane.x))]
            if not seen:
                continue
            counts = {d: sum(1 for s, _ in seen if s == d) for d in names}
            major = max(counts, key=lambda d: (counts[d], d != 2))
            exceptions = tuple(label for d, label in seen if d != major and d != 0)
            out.append(Trend(metric, axis, names[major], len(seen), exceptions))
    return out


@dataclass(frozen=True)
class LockingCheck:
    """Points whose sliding capacity exceeds the load by :data:`CLEAR_MARGIN`, and those of
    them that did not lock within the hold."""

    points_with_margin: int
    not_locked: tuple[str, ...]
    locked_without_margin: int


def locking_check(planes: Sequence[Plane], hold_end_s: float = 2.0) -> LockingCheck:
    """Every point with capacity margin >= CLEAR_MARGIN must engage before the release."""
    with_margin, missed, locked_low = 0, [], 0
    for plane in planes:
        te = plane.values["engagement_time_s"]
        for j in range(len(plane.y)):
            for i in range(len(plane.x)):
                locked = bool(np.isfinite(te[j, i]) and te[j, i] < hold_end_s)
                cap = plane.capacity[j, i]
                if math.isfinite(cap) and cap >= CLEAR_MARGIN:
                    with_margin += 1
                    if not locked:
                        missed.append(f"{plane.name}: {plane.x_name}={plane.x[i]:g}, "
                                      f"{plane.y_name}={plane.y[j]:g} (margin {cap:.2f})")
                elif locked:
                    locked_low += 1
    return LockingCheck(with_margin, tuple(missed), locked_low)


AXIS_LABELS = {"rpm": "input speed [rpm]", "pressure_mpa": "control pressure [MPa]",
               "oil_temp_c": "oil temperature [degC]"}


def plot_planes(planes: Sequence[Plane], folder: Path) -> dict[str, Path]:
    """One figure per plane (t_e, t_d, U_gd pairs as filled contours); returns name -> path."""
    from wetclutch_core.studies.plotting import pyplot, save_figure_atomic

    plt = pyplot()
    paths = {}
    shown = [METRICS[0], METRICS[1], METRICS[3]]
    for plane in planes:
        fig, axes = plt.subplots(1, len(shown), figsize=(4.2 * len(shown), 3.6))
        for ax, (metric, label, unit) in zip(axes, shown, strict=True):
            grid = plane.values[metric]
            cs = ax.contourf(plane.x, plane.y, np.ma.masked_invalid(grid), levels=14,
                             cmap="viridis")
            ax.contour(plane.x, plane.y, np.ma.masked_invalid(grid), levels=7, colors="k",
                       linewidths=0.4)
            bad = ~np.isfinite(grid)
            if np.any(bad):
                yy, xx = np.nonzero(bad)
                ax.plot(np.asarray(plane.x)[xx], np.asarray(plane.y)[yy], "rx", ms=5,
                        label="not reached")
                ax.legend(loc="upper right", fontsize=7)
            fig.colorbar(cs, ax=ax, label=f"{label} [{unit}]")
            ax.set_xlabel(AXIS_LABELS[plane.x_name])
            ax.set_ylabel(AXIS_LABELS[plane.y_name])
            ax.set_title(label)
        fig.suptitle(f"Predicted across the envelope: {plane.name}")
        fig.tight_layout()
        key = plane.name.replace(" x ", "_").replace(" ", "_")
        path = Path(folder) / f"envelope_{key}.png"
        save_figure_atomic(fig, path)
        plt.close(fig)
        paths[plane.name] = path
    return paths


#: why a metric is not monotone along an axis where the physics does not make it so (the
#: report prints these beside a trend that is not monotone; no numbers: those come from the run)
EXPLANATIONS = {
    ("disengagement_time_s", "rpm"): (
        "the release itself does not depend on the speed (the shaft is locked at the input "
        "speed before it); what changes with speed is how far the plates were heated and how "
        "much drag torque the films carry while they open: small changes whose sign differs "
        "between the lines"),
    ("disengagement_time_s", "pressure_mpa"): (
        "t_d is read from the release at 2.0 s; a higher pressure compresses the pack further "
        "(more stroke to return) but also loads the wave springs harder (more force to return "
        "it): the two nearly cancel"),
    ("gap_deviation_coefficient", "rpm"): (
        "U_gd,sep is where the friction plates stop between their steel neighbours; the "
        "spline friction that holds them while the torque decays grows with the drag torque, "
        "and the pack's heating with the slip energy: the two move it in opposite directions"),
    ("gap_deviation_coefficient_pairs", "rpm"): (
        "as U_gd (printed): spline friction while the torque decays against the pack's "
        "heating"),
    ("gap_deviation_coefficient", "pressure_mpa"): (
        "U_gd,sep hardly depends on the pressure in this model (the paper's rises by 8.6 % "
        "from 1.3 to 1.7 MPa): the clamp is gone before the plates separate, and what sets "
        "where they stop (the films and the spline friction during the release) the pressure "
        "changes only through the pack's heating, so its small changes change sign"),
    ("gap_deviation_coefficient_pairs", "pressure_mpa"): (
        "as U_gd (printed): the pressure reaches the separated pattern only through the "
        "pack's heating"),
    ("engagement_time_s", "oil_temp_c"): (
        "warmer oil thins the films faster (shorter squeeze phase) but lowers the viscous "
        "torque that helps accelerate the shaft: which wins depends on how much of the "
        "engagement is film-dominated"),
}


def envelope_section(params: ClutchParameters, figure_folder: Path | None,
                     report_dir: Path, number: int = 11) -> list[str]:
    """The report's envelope section: maps (figures), trends, and the locking check."""
    import os

    from wetclutch_core.units import kelvin_to_celsius

    base_oil_c = float(kelvin_to_celsius(params.T_oil_nominal))
    planes = envelope_maps(params, base_oil_c)
    runs = sum(p.values["engagement_time_s"].size for p in planes)
    lines = [f"## {number}. Across the envelope (prediction, nothing fitted)", "",
             f"The paper's scenario on three planes through 2488 rpm, 1.6 MPa, {base_oil_c:.4g} "
             f"degC: input speed {RPM_AXIS[0]:g}-{RPM_AXIS[-1]:g} rpm, control pressure "
             f"{PRESSURE_AXIS[0]:g}-{PRESSURE_AXIS[-1]:g} MPa, oil {TEMPERATURE_AXIS[0]:g}-"
             f"{TEMPERATURE_AXIS[-1]:g} degC ({runs} runs; `studies/envelope.py`).", ""]
    if figure_folder is not None:
        for name, path in plot_planes(planes, figure_folder).items():
            rel = os.path.relpath(path, report_dir)
            lines += [f"![{name}]({rel})", ""]
    lines += ["| metric | along | direction | lines | lines that differ |",
              "|---|---|---|---|---|"]
    labels = {m: lab for m, lab, _ in METRICS}
    notes = []
    for tr in trend_table(planes):
        differ = "; ".join(tr.exceptions) if tr.exceptions else "none"
        lines.append(f"| {labels[tr.metric]} | {AXIS_LABELS[tr.axis]} | {tr.direction} | "
                     f"{tr.lines} | {differ} |")
        if (tr.exceptions or tr.direction == "not monotone") and (tr.metric, tr.axis) in \
                EXPLANATIONS:
            notes.append(f"- {labels[tr.metric]} along {AXIS_LABELS[tr.axis]}: "
                         f"{EXPLANATIONS[(tr.metric, tr.axis)]}.")
    lines.append("")
    lines.append("A change of less than half the printed resolution (t_e 0.5 ms, t_d 5 ms, "
                 "U_gd 5e-4: the metrics' convergence, `bench/bench_convergence.py`) counts as "
                 "flat.")
    lines.append("")
    if notes:
        lines += ["Where a trend is not monotone:", ""] + notes + [""]
    lock = locking_check(planes)
    lines.append(f"**Locking.** {lock.points_with_margin} points have a sliding-torque capacity "
                 f"of at least {CLEAR_MARGIN:g} T_r (the smallest over sliding speeds 0-30 m/s, "
                 "from the clamp force at the end of the hold, `sliding_capacity_ratio`); "
                 f"{len(lock.not_locked)} of them do not lock before the release"
                 + (": " + "; ".join(lock.not_locked) if lock.not_locked else "")
                 + f". {lock.locked_without_margin} points lock with a smaller margin (the "
                 "static coefficient takes over as the slip falls).")
    lines.append("")
    return lines
