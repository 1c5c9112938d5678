"""The figures of docs/OPTIMIZE.md and README.md's optimize section, rendered from the reports
of the documented runs (``wetclutch_core.studies.docs_figures`` merges :data:`FIGURES`).

The sources, in ``docs/optimize/`` (each the ``report.json`` of one ``wetclutch optimize`` run,
copied by :func:`record`, or the SSP check of the paper's profile):

- ``example.json``: the worked example, ``wetclutch optimize --rpm 2488 --oil-temp-c 40
  --budget 200 --ssp-check dist --out DIR``;
- ``pareto.json``: the Pareto run of the docs;
- ``robust_strict.json``, ``robust.json``: the robust runs of the docs (six operating points;
  the default constraints, and the same at the metrics' 1 % resolution);
- ``seeds.json``: the method's reliability, ``python bench/bench_optimize.py --seeds 0-23
  --record docs/optimize/seeds.json`` (the worked example's problem at every seed);
- ``ssp_check_paper.json``: ``--ssp-check``'s comparison for the paper's own profile at the
  example's point (:func:`record_paper_check`).

After a change of the default parameter set: ``python -m wetclutch_core.commands.docs_figures
optimize-runs DIST`` (the documented runs of :data:`RUNS` and the paper's check, ~25 min on 2
shared cores; it copies their reports and figures into docs/ and re-renders the pages).
"""

from __future__ import annotations

import json
import math
import shutil
from collections.abc import Callable
from pathlib import Path

SOURCES = Path("docs/optimize")
#: the robust runs' box: around the paper's profile (which it contains)
ROBUST_BOX = ["--bound", "fill_pressure=0:3e6", "--bound", "fill_duration=0:0.3",
              "--bound", "ramp_start_pressure=0:2.5e6", "--bound", "ramp_duration=0.05:0.3",
              "--bound", "hold_pressure=1.58e6:1.62e6"]
#: the documented runs: name -> the arguments of `wetclutch optimize` (without --out)
RUNS: dict[str, list[str]] = {
    "example": ["--rpm", "2488", "--oil-temp-c", "40", "--budget", "200"],
    "pareto": ["--rpm", "2488", "--oil-temp-c", "40", "--budget", "200", "--pareto",
               "lockup_overshoot_Nm", "--constraint", "hold_slip_fraction<=0.01"],
    # the robust design (docs/OPTIMIZE.md, "Robust design"): a box around the paper's profile,
    # with the default constraints (strict) and with them at the metrics' 1 % resolution
    "robust_strict": ["--rpm", "888,1688,2488", "--oil-temp-c", "25,85", "--budget", "150",
                      *ROBUST_BOX],
    "robust": ["--rpm", "888,1688,2488", "--oil-temp-c", "25,85", "--budget", "150",
               *ROBUST_BOX, "--constraint", "lockup_overshoot_Nm<=baseline*1.01",
               "--constraint", "energy_dissipated_J<=baseline*1.01",
               "--constraint", "hold_slip_fraction<=0.01"],
}
#: the figures of the runs copied into docs/figures
FIGURE_FILES = {"example": {"profile": "optimize_profile.png", "traces": "optimize_traces.png"},
                "pareto": {"pareto": "optimize_pareto.png"},
                "robust": {"profile": "optimize_robust_profile.png"}}


def _figure_error(message: str) -> Exception:
    from wetclutch_core.studies.docs_figures import FigureError

    return FigureError(message)


def _report(root: Path, name: str) -> dict:
    path = root / SOURCES / f"{name}.json"
    if not path.is_file():
        raise _figure_error(f"{SOURCES / (name + '.json')} is missing (python -m "
                            "wetclutch_core.commands.docs_figures optimize-runs DIST)")
    return json.loads(path.read_text(encoding="utf-8"))


def _pct(x: float) -> str:
    return f"{100 * x:+.1f} %"


def _mpa(pa: float) -> str:
    return f"{pa / 1e6:.2f} MPa"


# ---------------------------------------------------------------------------------------------
# the worked example
# ---------------------------------------------------------------------------------------------
def _example_output(root: Path) -> str:
    """What `wetclutch optimize` printed (report.report_text of the report), with
    the output folder called ``opt`` as in the docs' command."""
    from wetclutch_core.studies.optimize.report import report_text

    report = _report(root, "example")
    out = Path(report["profile"]).parent
    text = report_text(report).replace(str(out) + "/", "opt/")
    ssp = (report.get("ssp_check") or {}).get("ssp")
    if ssp:
        text = text.replace(str(Path(ssp).parent) + "/", "dist/")
    return "\n```\n" + text + "```\n"


def _example(root: Path) -> tuple[dict, dict, dict]:
    report = _report(root, "example")
    if not report.get("feasible"):
        raise _figure_error("docs/optimize/example.json: the worked example found no feasible "
                            "profile")
    return report, report["baseline"], report["optimum"]


def _example_summary(root: Path) -> str:
    report, base, opt = _example(root)
    from wetclutch_core.profiles import ONSET_TIME as onset

    slip = report["points"][0]["optimum"]["hold_slip_fraction"]
    t_b, t_o = base["engagement_time_s"], opt["engagement_time_s"]
    return (f"engages at {t_o:.3f} s instead of {t_b:.3f} s: {100 * (1 - t_o / t_b):.1f} % "
            f"sooner, counted as the `engagement_time_s` of `simulate` (from t = 0); counted "
            f"from the onset at {onset:g} s the engagement takes {t_o - onset:.3f} s instead of "
            f"{t_b - onset:.3f} s, {100 * (1 - (t_o - onset) / (t_b - onset)):.1f} % less. Its "
            f"overshoot ({opt['lockup_overshoot_Nm']:.0f} N m) and heat "
            f"({opt['energy_dissipated_J'] / 1e3:.1f} kJ) are "
            + ("no larger than" if opt["lockup_overshoot_Nm"] <= base["lockup_overshoot_Nm"]
               and opt["energy_dissipated_J"] <= base["energy_dissipated_J"] else "against")
            + f" the paper's ({base['lockup_overshoot_Nm']:.0f} N m, "
            f"{base['energy_dissipated_J'] / 1e3:.1f} kJ); its largest slip during the hold is "
            f"{slip:.4f} of w1" + (" (no re-slip)" if slip <= 0.01 else " (it slips again)"))


def _example_run(root: Path) -> str:
    report = _report(root, "example")
    rate = report.get("evaluations_per_s")
    return (f"{report['evaluations']} distinct candidates of the budget of "
            f"{report['budget']}, {report['generations']} generations, "
            f"{report['simulations_computed']} simulations in {report['wall_time_s']:.1f} s "
            f"with {report['workers']} {report['backend']} worker(s) (start-up "
            f"{report['startup_time_s']:.1f} s; "
            + (f"{rate:.2f} simulations per second" if rate else "rate not measured") + ")")


def describe_profile(values: dict) -> str:
    """The parametric profile's shape in words (display units)."""
    fill_p, fill_d = values.get("fill_pressure", 0.0), values.get("fill_duration", 0.0)
    start, ramp = values.get("ramp_start_pressure", 0.0), values.get("ramp_duration", 0.0)
    hold = values.get("hold_pressure", math.nan)
    parts = []
    if fill_p > 0 and fill_d > 0:
        parts.append(f"a fill pulse of {_mpa(fill_p)} for {fill_d:.3f} s")
        parts.append(f"then {_mpa(start)} ramping to a {_mpa(hold)} hold over {ramp:.3f} s"
                     if ramp > 0 else f"then a {_mpa(hold)} hold")
    elif fill_d > 0:  # no pulse: the table rises linearly from 0 at the onset
        parts.append(f"a linear rise to {_mpa(start)} over {fill_d:.3f} s")
        parts.append(f"then to a {_mpa(hold)} hold over {ramp:.3f} s"
                     if ramp > 0 else f"then a {_mpa(hold)} hold")
    else:
        parts.append(f"{_mpa(start)} ramping to a {_mpa(hold)} hold over {ramp:.3f} s"
                     if ramp > 0 else f"a {_mpa(hold)} hold")
    return ", ".join(parts)


def _example_profile(root: Path) -> str:
    report, _, _ = _example(root)
    return describe_profile(report["optimum_parameters"])


def _readme_summary(root: Path) -> str:
    _, base, opt = _example(root)
    return (f"it engages at {opt['engagement_time_s']:.3f} s instead of "
            f"{base['engagement_time_s']:.3f} s (overshoot {opt['lockup_overshoot_Nm']:.0f} vs "
            f"{base['lockup_overshoot_Nm']:.0f} N m, heat "
            f"{opt['energy_dissipated_J'] / 1e3:.1f} vs {base['energy_dissipated_J'] / 1e3:.1f} "
            "kJ)")


def _readme_gain(root: Path) -> str:
    report, _, _ = _example(root)
    return (f"{-100 * report['objective']['change_rel']:.1f} % sooner, "
            f"~{report['wall_time_s'] / 60:.1f} min")


# ---------------------------------------------------------------------------------------------
# the SSP check
# ---------------------------------------------------------------------------------------------
def _check_row(label: str, check: dict, run: str) -> str:
    r = check[run]
    mono, cos, d = check["monolithic"], r["libcosim"], r["difference_rel"]
    cells = []
    for key, form, scale in (("engagement_time_s", ".4f", 1.0),
                             ("energy_dissipated_J", ".2f", 1e-3),
                             ("peak_torque_Nm", ".1f", 1.0), ("lockup_overshoot_Nm", ".1f", 1.0)):
        cells.append(f"{cos[key] * scale:{form}} / {mono[key] * scale:{form}} "
                     f"({100 * d[key]:+.2f} %)")
    return f"| {label} | {run}, {1e3 * r['step_s']:g} ms | " + " | ".join(cells) + " |"


def _ssp_table(root: Path) -> str:
    example = _report(root, "example").get("ssp_check")
    paper = _report(root, "ssp_check_paper")
    if not example or "rigid" not in example:
        raise _figure_error("docs/optimize/example.json has no ssp_check (run it with "
                            "--ssp-check DIST)")
    rows = ["", "| profile | driveline, step | engagement time [s] | heat to the release [kJ] "
            "| peak torque [N m] | overshoot [N m] |", "| --- | --- | --- | --- | --- | --- |"]
    for label, check in (("optimum", example), ("paper's scenario", paper)):
        for run in ("rigid", "shipped"):
            rows.append(_check_row(label, check, run))
    return "\n".join(rows) + "\n"


def _ssp_verdict(root: Path) -> str:
    check = _report(root, "example")["ssp_check"]
    d = check["rigid"]["difference_rel"]
    s = check["shipped"]["difference_rel"]
    return (f"in the rigid limit the optimum's engagement time is within "
            f"{100 * abs(d['engagement_time_s']):.2f} % and its heat within "
            f"{100 * abs(d['energy_dissipated_J']):.2f} % of the monolithic run (`within_1pct`: "
            f"{'yes' if check['within_1pct'] else 'no'}); as shipped the compliant shaft "
            f"engages {_pct(s['engagement_time_s'])} and heats {_pct(s['energy_dissipated_J'])}")


# ---------------------------------------------------------------------------------------------
# the Pareto and the robust runs
# ---------------------------------------------------------------------------------------------
def _pareto_summary(root: Path) -> str:
    report = _report(root, "pareto")
    front = sorted(report.get("pareto") or [], key=lambda p: p["engagement_time_s"])
    if len(front) < 2:
        raise _figure_error("docs/optimize/pareto.json: no front")
    base = report["baseline"]
    t_b, o_b = base["engagement_time_s"], base["lockup_overshoot_Nm"]
    at_paper = min((p for p in front if p["lockup_overshoot_Nm"] <= o_b),
                   key=lambda p: p["engagement_time_s"], default=None)
    first, last = front[0], front[-1]
    text = (f"{report['evaluations']} distinct candidates, {report['wall_time_s']:.0f} s: "
            f"**{len(front)} non-dominated profiles** of engagement time against lock-up "
            f"overshoot, from {first['engagement_time_s']:.3f} s at "
            f"{first['lockup_overshoot_Nm']:.0f} N m "
            f"({100 * (1 - first['engagement_time_s'] / t_b):.0f} % sooner than the paper's, "
            f"with {first['lockup_overshoot_Nm'] / o_b:.1f}x its spike)")
    if at_paper is not None:
        text += (f" through {at_paper['engagement_time_s']:.3f} s at "
                 f"{at_paper['lockup_overshoot_Nm']:.0f} N m (within the paper's spike, "
                 f"{100 * (1 - at_paper['engagement_time_s'] / t_b):.0f} % sooner)")
    return text + (f" to {last['engagement_time_s']:.3f} s at "
                   f"{last['lockup_overshoot_Nm']:.0f} N m")


def _is_paper(values: dict) -> bool:
    from wetclutch_core.profiles import paper_values

    paper = paper_values(values.get("hold_pressure", 1.6e6))
    return all(math.isclose(values.get(k, math.nan), v, rel_tol=0, abs_tol=1e-9)
               for k, v in paper.items())


def _robust_summary(name: str) -> Callable[[Path], str]:
    def figure(root: Path) -> str:
        report = _report(root, name)
        obj = report["objective"]
        n = len(report["points"])
        run = (f"{report['evaluations']} candidates, {report['simulations_computed']} "
               f"simulations in {report['wall_time_s'] / 60:.1f} min")
        if not report["feasible"]:
            return f"{run}: no profile met the bounds at all {n} points"
        if _is_paper(report["optimum_parameters"]):
            near = _nearest_infeasible(report)
            return (f"{run}: **no profile but the paper's own** meets the bounds at all {n} "
                    f"points (worst-case engagement time {obj['worst_case_optimum']:.3f} s, "
                    "change 0 %)" + near)
        worst = max(report["points"], key=lambda p: p["optimum"]["engagement_time_s"])
        where = f"{worst['point']['rpm']:g} rpm, {worst['point']['oil_temp_c']:g} degC"
        rise = max(p["optimum"]["lockup_overshoot_Nm"] / p["baseline"]["lockup_overshoot_Nm"]
                   - 1 for p in report["points"])
        heat = max(p["optimum"]["energy_dissipated_J"] / p["baseline"]["energy_dissipated_J"]
                   - 1 for p in report["points"])
        return (f"{run}: one profile ({describe_profile(report['optimum_parameters'])}) meets "
                f"the bounds at all {n} points; **worst-case engagement time "
                f"{obj['worst_case_baseline']:.3f} -> {obj['worst_case_optimum']:.3f} s "
                f"({_pct(obj['change_rel'])})**, at {where}; its overshoot is at most "
                f"{100 * rise:.2f} % above the paper's at the same point and its heat "
                + (f"below the paper's at every point (by {-100 * heat:.1f} % or more)" if heat <= 0
                   else f"at most {100 * heat:.2f} % above it"))
    return figure


def _nearest_infeasible(report: dict) -> str:
    """The fastest candidate that misses the bounds by the least, from the run's
    candidates.csv summary in the report (``near_misses``), if recorded."""
    miss = report.get("near_miss")
    if not miss:
        return ""
    return (f"; the fastest near miss, {miss['engagement_time_s']:.3f} s, exceeds the paper's "
            f"overshoot by {-miss['overshoot_margin_Nm']:.2f} N m "
            f"({-100 * miss['overshoot_margin_rel']:.3f} %, below the metric's 1 % resolution)")


def _robust_table(root: Path) -> str:
    report = _report(root, "robust")
    rows = ["", "| point | engagement [s] | overshoot [N m] | heat [kJ] | hold slip |",
            "| --- | --- | --- | --- | --- |"]
    for p in report["points"]:
        b, o = p["baseline"], p.get("optimum") or {}
        if not o:
            continue
        rows.append(f"| {p['point']['rpm']:g} rpm, {p['point']['oil_temp_c']:g} degC | "
                    f"{b['engagement_time_s']:.3f} -> {o['engagement_time_s']:.3f} | "
                    f"{b['lockup_overshoot_Nm']:.1f} -> {o['lockup_overshoot_Nm']:.1f} | "
                    f"{b['energy_dissipated_J'] / 1e3:.2f} -> "
                    f"{o['energy_dissipated_J'] / 1e3:.2f} | {o['hold_slip_fraction']:.4f} |")
    return "\n".join(rows) + "\n"


def _seed_runs(root: Path) -> tuple[dict, list[dict]]:
    table = _report(root, "seeds")
    runs = table.get("runs") or []
    if not runs:
        raise _figure_error(f"{SOURCES / 'seeds.json'} has no runs (python "
                            "bench/bench_optimize.py --seeds 0-23 --record "
                            "docs/optimize/seeds.json)")
    return table, runs


def _seed_summary(root: Path) -> str:
    table, runs = _seed_runs(root)
    met = [r for r in runs if r["meets_acceptance"]]
    gains = [r["gain"] for r in runs if r["gain"] is not None]
    missed = [r for r in runs if not r["meets_acceptance"]]
    text = (f"{len(met)} of {len(runs)} seeds ({runs[0]['seed']}-{runs[-1]['seed']}) meet the "
            f"acceptance (at least {100 * table['target_gain']:.0f} % sooner, overshoot and "
            f"heat no larger than the paper's, no re-slip) at budget {runs[0]['budget']}; the "
            f"gain is {100 * min(gains):.1f} to {100 * max(gains):.1f} %, each run "
            f"{min(r['wall_time_s'] for r in runs):.0f}-"
            f"{max(r['wall_time_s'] for r in runs):.0f} s on {runs[0]['workers']} worker(s)")
    if missed:
        text += "; missed: " + ", ".join(
            f"seed {r['seed']} ({100 * r['gain']:.1f} %)" if r["gain"] is not None
            else f"seed {r['seed']} (none feasible)" for r in missed)
    return text


def _seed_table(root: Path) -> str:
    _, runs = _seed_runs(root)
    rows = ["", "| seed | engagement [s] | gain | overshoot [N m] | heat [kJ] | hold slip | "
            "wall time [s] |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in runs:
        if r["gain"] is None:
            rows.append(f"| {r['seed']} | none feasible | | | | | {r['wall_time_s']:.1f} |")
            continue
        rows.append(f"| {r['seed']} | {r['baseline_engagement_time_s']:.3f} -> "
                    f"{r['optimum_engagement_time_s']:.3f} | {-100 * r['gain']:+.1f} % | "
                    f"{r['baseline_lockup_overshoot_Nm']:.2f} -> "
                    f"{r['optimum_lockup_overshoot_Nm']:.2f} | "
                    f"{r['baseline_energy_dissipated_J'] / 1e3:.2f} -> "
                    f"{r['optimum_energy_dissipated_J'] / 1e3:.2f} | "
                    f"{r['optimum_hold_slip_fraction']:.5f} | {r['wall_time_s']:.1f} |")
    return "\n".join(rows) + "\n"


#: key -> the function that makes the figure's text from its source (the checkout's root)
FIGURES: dict[str, Callable[[Path], str]] = {
    "optimize_example_output": _example_output,
    "optimize_example_summary": _example_summary,
    "optimize_example_run": _example_run,
    "optimize_example_profile": _example_profile,
    "optimize_readme_summary": _readme_summary,
    "optimize_readme_gain": _readme_gain,
    "optimize_ssp_table": _ssp_table,
    "optimize_ssp_verdict": _ssp_verdict,
    "optimize_pareto_summary": _pareto_summary,
    "optimize_robust_summary": _robust_summary("robust"),
    "optimize_robust_strict_summary": _robust_summary("robust_strict"),
    "optimize_robust_table": _robust_table,
    "optimize_seed_summary": _seed_summary,
    "optimize_seed_table": _seed_table,
}


# ---------------------------------------------------------------------------------------------
# making the sources
# ---------------------------------------------------------------------------------------------
def record(name: str, run_dir: Path, root: Path) -> Path:
    """Copy the report of a finished run (and its figures of :data:`FIGURE_FILES`) into the
    docs; returns the report's copy."""
    from wetclutch_core.io import write_text_atomic

    target = root / SOURCES / f"{name}.json"
    target.parent.mkdir(parents=True, exist_ok=True)
    report = json.loads((Path(run_dir) / "report.json").read_text(encoding="utf-8"))
    if report.get("feasible") and _is_paper(report["optimum_parameters"]):
        report["near_miss"] = near_miss(Path(run_dir) / "candidates.csv", report)
    write_text_atomic(target, json.dumps(report, indent=1) + "\n")
    for key, figure in FIGURE_FILES.get(name, {}).items():
        source = Path(run_dir) / {"profile": "profile.png", "traces": "traces.png",
                                  "pareto": "pareto.png"}[key]
        if source.is_file():
            shutil.copyfile(source, root / "docs" / "figures" / figure)
    return target


def near_miss(candidates: Path, report: dict) -> dict | None:
    """The candidate of a run (its candidates.csv) that engages sooner than the paper's in
    the worst case, meets every constraint but the overshoot's and misses that by the least."""
    import csv

    with open(candidates, newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    over = next((k for k in (rows[0] if rows else {}) if k.startswith("margin lockup_overshoot")),
                None)
    if over is None:
        return None
    baseline = report["objective"]["worst_case_baseline"]
    others = [k for k in rows[0] if k.startswith("margin ") and k != over]
    fits = [r for r in rows if float(r["engagement_time_s"]) < baseline
            and all(float(r[k]) >= 0 for k in others) and float(r[over]) < 0]
    if not fits:
        return None
    best = max(fits, key=lambda r: float(r[over]))
    least = min(p["baseline"]["lockup_overshoot_Nm"] for p in report["points"])
    return {"candidate": int(best["candidate"]),
            "engagement_time_s": float(best["engagement_time_s"]),
            "overshoot_margin_Nm": float(best[over]),
            "overshoot_margin_rel": float(best[over]) / least}


def record_paper_check(fmu_dir: Path, root: Path) -> Path:
    """--ssp-check's comparison for the paper's profile at the example's point."""
    from wetclutch_core.io import write_text_atomic
    from wetclutch_core.jsonsafe import json_safe
    from wetclutch_core.parameters import load_parameters
    from wetclutch_core.profiles import paper_profile
    from wetclutch_core.studies.optimize.ssp_check import check_profile

    example = _report(root, "example")
    point = example["report_point"]
    params = load_parameters()
    check = check_profile(paper_profile(params.p_max_nominal), point, params, Path(fmu_dir),
                          example["t_end_s"])
    target = root / SOURCES / "ssp_check_paper.json"
    write_text_atomic(target, json.dumps(json_safe(check), indent=1) + "\n")
    return target
