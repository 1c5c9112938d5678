"""Results of `wetclutch optimize`: the best profile (TOML, CSV), the JSON report, figures.

Files in the output folder (every one written atomically):

- ``best_profile.toml``, ``best_profile.csv``: the optimum (runs with ``wetclutch simulate
  --profile FILE``; the CSV is the table an FMU host or the SSP check reads);
  ``baseline_profile.toml``: the paper's scenario as a profile of the same family;
- ``best_profile.ssv``: the optimum as the SSP parameter set of the .ssp's pressure component
  (``pressure.profile_n`` and the table's knots; ``wetclutch cosim --ssv``, fmpy.ssp's
  ``parameter_set``, libcosim as initial values; the SSP check runs it);
- ``report.json``: :func:`build_report`;
- ``candidates.csv``: one row per candidate profile (its free parameters, objectives, worst
  constraint margins, feasible); ``pareto.csv`` for a Pareto run;
- ``profile.png`` (the optimum's p(t) against the paper's), ``traces.png`` (torque and output
  speed of both at the report point), ``pareto.png`` (a Pareto run);
- ``evaluations.jsonl``: the journal of every simulation (studies/optimize/run.py).
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from wetclutch_core.profiles import (
    Profile,
    make_profile,
    write_profile_csv,
    write_profile_ssv,
    write_profile_toml,
)

BEST_TOML = "best_profile.toml"
BEST_CSV = "best_profile.csv"
BEST_SSV = "best_profile.ssv"
BASELINE_TOML = "baseline_profile.toml"
REPORT = "report.json"
CANDIDATES = "candidates.csv"
PARETO_CSV = "pareto.csv"
FIGURES = {"profile": "profile.png", "traces": "traces.png", "pareto": "pareto.png"}
#: the files a run writes (an existing one is refused without --force or --resume)
OUTPUTS = (BEST_TOML, BEST_CSV, BEST_SSV, BASELINE_TOML, REPORT, CANDIDATES, PARETO_CSV,
           *FIGURES.values())


def point_scenario(profile: Profile, point: dict, params, t_end: float):
    """The profile's scenario at an operating point (display units; missing: the set's
    nominal SI values), as ``wetclutch simulate --profile`` builds it."""
    from wetclutch_core.scenarios import paper_scenario

    given = {k: point.get(k) for k in ("rpm", "oil_temp_c")}
    ref = paper_scenario(rpm=given["rpm"], oil_temp_c=given["oil_temp_c"],
                         pressure_mpa=max(profile.peak, 1.0) / 1e6, t_end=t_end, params=params)
    meta = dict(ref.meta, pressure_mpa=profile.peak / 1e6)
    label = (f"{meta['rpm']:g} rpm, {meta['oil_temp_c']:g} degC, profile peak "
             f"{meta['pressure_mpa']:g} MPa")
    return profile.scenario(ref.omega_in, ref.T_oil, t_end, label, meta)


def simulate_summary(profile: Profile, point: dict, params, t_end: float, options=None,
                     named: dict | None = None):
    """(result, the ``simulate --json`` dict) of the profile at the point, in this process;
    ``named``: the parameter set's name and overrides, as ``simulate --json`` gives them."""
    from wetclutch_core.metrics import compute_metrics
    from wetclutch_core.solver import simulate
    from wetclutch_core.summary import run_summary

    point_params = params.replace(**{k: v for k, v in point.items()
                                     if k not in ("rpm", "oil_temp_c", "pressure_mpa")}) \
        if any(k not in ("rpm", "oil_temp_c", "pressure_mpa") for k in point) else params
    scenario = point_scenario(profile, point, point_params, t_end)
    result = simulate(point_params, scenario, options)
    metrics = compute_metrics(result)
    return result, run_summary(result, scenario, metrics, named)


def _metric_subset(row: dict) -> dict:
    from wetclutch_core.studies.optimize.objectives import METRIC_UNITS

    return {k: row.get(k) for k in (*METRIC_UNITS, "settled")}


def build_report(res, params, out: Path, options=None, named: dict | None = None
                 ) -> tuple[dict, dict]:
    """The JSON report and the time series it drew on ({"baseline"/"optimum": result}).

    ``baseline`` and ``optimum``: the ``simulate --json`` dicts at the report point (the point
    where the optimum's objective is worst; the only point of a one-point run); ``points``:
    both at every point with the optimum's constraint margins; ``profile``: the optimum's
    TOML file.
    """
    from wetclutch_core.studies.optimize.run import default_t_end

    problem = res.problem
    best = res.best
    n = len(problem.points)
    name = problem.objectives[0]
    if best is not None:
        worst = int(np.nanargmax([r.get(name, math.nan) for r in best.rows])) if any(
            math.isfinite(r.get(name, math.nan)) for r in best.rows) else 0
    else:
        worst = 0
    point = problem.points[worst]
    t_end = res.t_end if res.t_end else default_t_end(problem)
    baseline_profile = make_profile(problem.baseline_values(), problem.kind)
    series = {}
    base_result, base_summary = simulate_summary(baseline_profile, point, params, t_end, options,
                                                 named)
    series["baseline"] = base_result
    report = {
        "profile": str(out / BEST_TOML) if best is not None else None,
        "profile_csv": str(out / BEST_CSV) if best is not None else None,
        "profile_ssv": str(out / BEST_SSV) if best is not None else None,
        "baseline_profile": str(out / BASELINE_TOML),
        "feasible": best is not None,
        "report_point": dict(point),
        "baseline": base_summary,
        "optimum": None,
    }
    if best is not None:
        opt_result, opt_summary = simulate_summary(best.profile(problem.kind), point, params,
                                                   t_end, options, named)
        series["optimum"] = opt_result
        report["optimum"] = opt_summary
        report["optimum_parameters"] = dict(best.values)
        report["constraint_margins"] = dict(best.margins)
    per_point = []
    for i in range(n):
        entry = {"point": dict(problem.points[i]),
                 "baseline": _metric_subset(res.baseline[i])}
        if best is not None:
            entry["optimum"] = _metric_subset(best.rows[i])
            entry["margins"] = {c.text(): c.margin(best.rows[i], res.baseline[i])
                                for c in problem.constraints}
        per_point.append(entry)
    report["points"] = per_point
    objective = {"metric": name, "aggregate": problem.aggregate,
                 "baseline": _aggregate(problem, [r.get(name, math.nan) for r in res.baseline])}
    if best is not None:
        objective["optimum"] = best.objective
        objective["change_rel"] = (best.objective / objective["baseline"] - 1.0
                                   if objective["baseline"] else math.nan)
        objective["worst_case_optimum"] = float(max(r.get(name, math.nan) for r in best.rows))
        objective["worst_case_baseline"] = float(max(r.get(name, math.nan)
                                                     for r in res.baseline))
    report["objective"] = objective
    if res.pareto:
        second = problem.objectives[1]
        report["pareto"] = [{"candidate": c.index, name: c.objective, second: c.objective2,
                             "parameters": dict(c.values)} for c in res.pareto]
    report.update({
        "evaluations": res.evaluations, "budget": problem.budget,
        "simulations_computed": res.simulations_computed,
        "simulations_per_candidate": n, "generations": res.generations,
        "wall_time_s": res.wall_time_s, "startup_time_s": res.startup_time_s,
        "evaluations_per_s": (res.simulations_computed / (res.wall_time_s - res.startup_time_s)
                              if res.wall_time_s > res.startup_time_s else None),
        "backend": res.backend, "workers": res.workers, "config_id": res.config_id,
        "t_end_s": t_end, "problem": problem.to_dict(),
        "optimiser": optimiser_text(problem, bool(res.pareto)),
    })
    return report, series


def _aggregate(problem, values) -> float:
    v = np.asarray(values, float)
    if problem.aggregate == "worst":
        return float(np.max(v))
    w = np.asarray(problem.weights or [1.0] * len(v), float)
    return float(np.sum(w * v) / np.sum(w))


def candidates_csv(res) -> str:
    problem = res.problem
    names = problem.free
    cons = [c.text() for c in problem.constraints]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["candidate", *names, *problem.objectives, "feasible",
                *[f"margin {c}" for c in cons]])
    for c in res.candidates:
        objs = [c.objective] + ([c.objective2] if len(problem.objectives) > 1 else [])
        w.writerow([c.index, *[repr(c.values[n]) for n in names], *map(repr, objs),
                    "true" if c.feasible else "false", *[repr(c.margins.get(t, math.nan))
                                                         for t in cons]])
    return buf.getvalue()


def write_results(res, params, out: Path, options=None, figures: bool = True,
                  named: dict | None = None) -> dict:
    """Write every file of the module doc; returns the report (with ``figures``)."""
    import json

    from wetclutch_core.io import write_text_atomic
    from wetclutch_core.jsonsafe import json_safe

    out = Path(out)
    problem = res.problem
    report, series = build_report(res, params, out, options, named)
    write_profile_toml(make_profile(problem.baseline_values(), problem.kind),
                       out / BASELINE_TOML, "the paper's scenario (MODEL.md 8) as a profile")
    if res.best is not None:
        comment = (f"wetclutch optimize: minimises {problem.objectives[0]} "
                   f"({problem.aggregate} over {len(problem.points)} point(s)) subject to "
                   + (", ".join(c.text() for c in problem.constraints) or "no constraint"))
        write_profile_toml(res.best.profile(problem.kind), out / BEST_TOML, comment)
        write_profile_csv(res.best.profile(problem.kind), out / BEST_CSV)
        write_profile_ssv(res.best.profile(problem.kind), out / BEST_SSV, "best_profile",
                          comment)
    write_text_atomic(out / CANDIDATES, candidates_csv(res))
    if res.pareto:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["candidate", *problem.objectives, *problem.free])
        for c in res.pareto:
            w.writerow([c.index, repr(c.objective), repr(c.objective2),
                        *[repr(c.values[n]) for n in problem.free]])
        write_text_atomic(out / PARETO_CSV, buf.getvalue())
    drawn = {}
    if figures:
        drawn = draw_figures(res, series, out)
    report["figures"] = {k: str(v) for k, v in drawn.items()}
    write_text_atomic(out / REPORT, json.dumps(json_safe(report), indent=1) + "\n")
    return report


def report_text(report: dict) -> str:
    """What `wetclutch optimize` prints of a report (without --json), as text."""
    lines: list[str] = []
    add = lines.append

    obj = report["objective"]
    name = obj["metric"]
    add(f"wetclutch optimize: {report['evaluations']} candidate profiles, "
          f"{report['simulations_computed']} simulations in {report['wall_time_s']:.1f} s "
          f"({report['workers']} {report['backend']} worker(s))")
    if not report["feasible"]:
        add("  no candidate met every constraint; see candidates.csv for the margins")
        return "\n".join(lines) + "\n"
    base, opt = report["baseline"], report["optimum"]
    add(f"  {name} ({obj['aggregate']} over {len(report['points'])} point(s)): "
          f"{obj['baseline']:.4g} -> {obj['optimum']:.4g} ({100 * obj['change_rel']:+.1f} %)")
    add(f"  at {report['report_point'] or 'the nominal point'}:")
    for key in ("engagement_time_s", "lockup_overshoot_Nm", "energy_dissipated_J",
                "peak_torque_Nm", "disengagement_time_s"):
        b, o = base.get(key), opt.get(key)
        add(f"    {key:24s} paper {_fmt(b):>12s}   optimum {_fmt(o):>12s}")
    add("  worst constraint margins: " + ", ".join(
        f"{k}: {v:.4g}" for k, v in report["constraint_margins"].items()))
    if report.get("pareto"):
        add(f"  Pareto front: {len(report['pareto'])} non-dominated profiles")
    add(f"  profile -> {report['profile']} (.csv; .ssv for the .ssp: {report['profile_ssv']})")
    check = report.get("ssp_check")
    if check and "rigid" in check:
        def diffs(run: dict) -> str:
            d = run["difference_rel"]
            return ", ".join(f"{k} {100 * d[k]:+.2f} %" for k in
                             ("engagement_time_s", "energy_dissipated_J", "peak_torque_Nm"))
        add(f"  SSP check ({check['ssp']} in libcosim with {check['ssv']}, vs the monolithic "
              f"run): rigid driveline, h = {check['rigid']['step_s']:g} s: "
              f"{diffs(check['rigid'])}: within 1 %: "
              f"{'yes' if check['within_1pct'] else 'NO'}; as shipped (compliant shaft), h = "
              f"{check['shipped']['step_s']:g} s: {diffs(check['shipped'])}")
    elif check:
        add(f"  SSP check: {check.get('error', 'not run')}")
    for key, path in report.get("figures", {}).items():
        add(f"  figure {key:7s} -> {path}")
    return "\n".join(lines) + "\n"


def _fmt(value) -> str:
    return "not reached" if value is None or not math.isfinite(value) else f"{value:.4g}"


def draw_figures(res, series: dict, out: Path) -> dict[str, Path]:
    """profile.png, traces.png and (Pareto) pareto.png."""
    from wetclutch_core.studies.plotting import RAD_S_TO_RPM, pyplot, save_figure_atomic

    plt = pyplot()
    problem = res.problem
    drawn = {}
    base = make_profile(problem.baseline_values(), problem.kind)
    t_max = max(base.end_time, res.t_end)
    fig, ax = plt.subplots(figsize=(8, 4))
    for prof, label, style in ((base, "paper's scenario", "k--"),
                               (res.best.profile(problem.kind) if res.best else None,
                                "optimum", "C0-")):
        if prof is None:
            continue
        t = list(prof.times) + [t_max]
        p = list(prof.pressures) + [prof.pressures[-1]]
        ax.plot(t, np.asarray(p) / 1e6, style, label=label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("control pressure [MPa]")
    ax.set_xlim(0, min(t_max, 3.0))
    ax.legend()
    ax.set_title("control-pressure profile")
    drawn["profile"] = out / FIGURES["profile"]
    save_figure_atomic(fig, drawn["profile"])
    plt.close(fig)

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for key, style in (("baseline", "k--"), ("optimum", "C0-")):
        r = series.get(key)
        if r is None:
            continue
        label = "paper's scenario" if key == "baseline" else "optimum"
        a1.plot(r.times, r["torque"], style, lw=1, label=label)
        a2.plot(r.times, r["omega_out"] * RAD_S_TO_RPM, style, lw=1, label=f"{label}: output")
    r = series["baseline"]
    a2.plot(r.times, r["omega_in"] * RAD_S_TO_RPM, "0.6", lw=1, label="input")
    a1.set_ylabel("torque [N m]")
    a2.set_ylabel("speed [rpm]")
    a2.set_xlabel("time [s]")
    a1.legend()
    a2.legend(loc="lower right")
    a1.set_xlim(0, min(res.t_end, 3.0))
    a1.set_title("torque and speed: " + r.scenario.label.split(", profile")[0])
    drawn["traces"] = out / FIGURES["traces"]
    save_figure_atomic(fig, drawn["traces"])
    plt.close(fig)

    if res.pareto:
        first, second = problem.objectives
        fig, ax = plt.subplots(figsize=(6, 4.5))
        feas = [c for c in res.candidates if c.feasible and math.isfinite(c.objective2)]
        ax.plot([c.objective for c in feas], [c.objective2 for c in feas], ".", color="0.75",
                label="feasible candidates")
        ax.plot([c.objective for c in res.pareto], [c.objective2 for c in res.pareto], "C0o-",
                label=f"non-dominated ({len(res.pareto)})")
        b = res.baseline
        ax.plot([_aggregate(problem, [r[first] for r in b])],
                [_aggregate(problem, [r[second] for r in b])], "k*", ms=12,
                label="paper's scenario")
        ax.set_xlabel(first)
        ax.set_ylabel(second)
        ax.legend()
        ax.set_title("Pareto front")
        drawn["pareto"] = out / FIGURES["pareto"]
        save_figure_atomic(fig, drawn["pareto"])
        plt.close(fig)
    return drawn


def optimiser_text(problem, pareto: bool) -> str:
    """The method of a run in one line (report.json ``optimiser``)."""
    from wetclutch_core.studies.optimize import run

    budget = problem.budget // 3 if pareto else problem.budget
    if budget >= run.MIN_TWO_PHASE_BUDGET:
        free = [n for n in run.GLOBAL_PARAMETERS if n in problem.free] \
            if problem.kind == "parametric" else []
        text = (f"scipy.optimize.differential_evolution ({run.STRATEGY}, Latin-hypercube start "
                "with the paper's profile, penalty on the violations, over "
                f"{', '.join(free) if free else 'every free parameter'}; "
                f"{100 * (1 - run.LOCAL_SHARE):.0f} % of the budget), then COBYLA from its best "
                "candidate, every parameter free, the constraints as constraints")
    else:
        text = ("scipy.optimize.differential_evolution (best1bin, Latin-hypercube start with "
                "the paper's profile, constraints by feasibility rules)")
    if pareto:
        text += ("; epsilon-constraint levels for the Pareto front (differential evolution, "
                 "constraints by feasibility rules)")
    return text
