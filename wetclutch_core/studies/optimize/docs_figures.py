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
optimize-runs DIST`` (the documented runs of :data:`RUNS` and the paper's check; it copies their
reports and figures into docs/ and re-renders the pages; the figure ``optimize_runs_time`` is
the runs' wall time from their reports).

Besides the runs' figures, the prose's constants are rendered from the code that defines them
(the profiles' bounds and envelope, the optimiser's shares, members, penalty and first step, the
SSP check's tolerance, steps and shafts, the metrics' engagement rule and resolution), so that
a changed constant fails ``docs_figures --check`` instead of leaving the docs stale.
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


# ---------------------------------------------------------------------------------------------
# the code's constants (so that the prose cannot go stale when one changes)
# ---------------------------------------------------------------------------------------------
def _g(x: float) -> str:
    return f"{x:g}"


def _pressure_limit(_root: Path) -> str:
    """The default upper bound of every pressure parameter (``--pressure-limit-mpa``)."""
    from wetclutch_core.profiles import DEFAULT_PRESSURE_LIMIT

    return f"{_g(DEFAULT_PRESSURE_LIMIT / 1e6)} MPa"


def _pressure_envelope(_root: Path) -> str:
    """The upper end of the pressure envelope a profile must stay in."""
    from wetclutch_core.profiles import PRESSURE_ENVELOPE

    return f"{_g(PRESSURE_ENVELOPE[1] / 1e6)} MPa"


def _engagement_slip(_root: Path) -> str:
    """The engagement rule's slip share of w1 (``metrics.MetricDefinitions.slip_fraction``)."""
    from wetclutch_core.metrics import MetricDefinitions

    return f"{_g(100 * MetricDefinitions().slip_fraction)} %"


def _candidate_steps(_root: Path) -> str:
    from wetclutch_core.studies.optimize.run import CANDIDATE_MAX_STEPS

    return f"{CANDIDATE_MAX_STEPS} steps"


def _candidate_steps_ratio(root: Path) -> str:
    """The candidate step budget against the solver steps (accepted and rejected) of the
    paper's scenario at the worked example's point (its report's baseline)."""
    from wetclutch_core.studies.optimize.run import CANDIDATE_MAX_STEPS

    base = _report(root, "example")["baseline"]
    steps = base["accepted_steps"] + base["rejected_steps"]
    return (f"{CANDIDATE_MAX_STEPS / steps:.0f}x the {steps} steps of the paper's scenario at "
            "the worked example's point")


def _default_box(_root: Path) -> str:
    """The default box's fill pulse and hold, the parametric kind (``profiles.default_bounds``)."""
    from wetclutch_core.profiles import default_bounds

    box = default_bounds()
    return (f"its fill pulses reach {_g(box['fill_pressure'][1] / 1e6)} MPa for "
            f"{_g(box['fill_duration'][1])} s and its holds "
            f"{_g(box['hold_pressure'][0] / 1e6)}..{_g(box['hold_pressure'][1] / 1e6)} MPa")


def _robust_box(_root: Path) -> str:
    """The robust runs' box (:data:`ROBUST_BOX`) in words, display units."""
    box = {}
    for flag, value in zip(ROBUST_BOX[::2], ROBUST_BOX[1::2], strict=True):
        if flag != "--bound":
            raise _figure_error(f"ROBUST_BOX holds {flag!r}, not only --bound")
        name, _, span = value.partition("=")
        box[name] = tuple(float(v) for v in span.split(":"))

    def mpa(name: str) -> str:
        lo, hi = box[name]
        return f"{_g(lo / 1e6)}..{_g(hi / 1e6)} MPa"

    def sec(name: str) -> str:
        lo, hi = box[name]
        return f"{_g(lo)}..{_g(hi)} s"

    return (f"a fill of {mpa('fill_pressure')} for {sec('fill_duration')}, a ramp from "
            f"{mpa('ramp_start_pressure')} over {sec('ramp_duration')}, a hold of "
            f"{mpa('hold_pressure')}")


def _resolution(_root: Path) -> str:
    """The metrics' relative resolution of the overshoot and the heat (one value for both)."""
    from wetclutch_core.metrics import RELATIVE_RESOLUTION

    shares = {RELATIVE_RESOLUTION[k] for k in ("lockup_overshoot_Nm", "energy_dissipated_J")}
    if len(shares) != 1:
        raise _figure_error(f"metrics.RELATIVE_RESOLUTION differs for the overshoot and the "
                            f"heat ({sorted(shares)}): the docs name one")
    return f"{_g(100 * shares.pop())} %"


def _run_constant(name: str, form: Callable[[float], str]) -> Callable[[Path], str]:
    def figure(_root: Path) -> str:
        from wetclutch_core.studies.optimize import run

        return form(getattr(run, name))
    return figure


def _global_members(_root: Path) -> str:
    """The global phase's members per generation for the parametric kind at the worked
    example's budget (``run._population_size`` over :data:`run.GLOBAL_PARAMETERS`)."""
    from wetclutch_core.studies.optimize import run

    budget = int(RUNS["example"][RUNS["example"].index("--budget") + 1])
    return f"{run._population_size(len(run.GLOBAL_PARAMETERS), budget)} members"


def _profiles_constant(name: str) -> Callable[[Path], str]:
    def figure(_root: Path) -> str:
        from wetclutch_core import profiles

        return str(getattr(profiles, name))
    return figure


def _ssp_constant(name: str, form: Callable[[float], str]) -> Callable[[Path], str]:
    def figure(_root: Path) -> str:
        from wetclutch_core.studies.optimize import ssp_check

        return form(getattr(ssp_check, name))
    return figure


def _rigid_shaft(_root: Path) -> str:
    """The rigid check's shaft (``ssp_check.rigid_driveline_values``) against the shipped."""
    from wetclutch_core.studies.optimize.ssp_check import RIGID_FACTOR, rigid_driveline_values

    k = rigid_driveline_values()["drivetrain.k_shaft"][1]
    c = rigid_driveline_values()["drivetrain.c_shaft"][1] / rigid_driveline_values(1.0)[
        "drivetrain.c_shaft"][1]
    return (f"{_g(RIGID_FACTOR)}x stiffer (k = {k:.0e} N m/rad, c x {_g(c)}: the same damping "
            "ratio)").replace("e+0", "e")


def _shipped_shaft(_root: Path) -> str:
    from wetclutch_core.studies.optimize.ssp_check import rigid_driveline_values

    shipped = rigid_driveline_values(1.0)
    k, c = shipped["drivetrain.k_shaft"][1], shipped["drivetrain.c_shaft"][1]
    return f"k = {k:.0e} N m/rad, c = {_g(c)} N m s/rad".replace("e+0", "e")


# ---------------------------------------------------------------------------------------------
# figures of the recorded runs the prose named by hand
# ---------------------------------------------------------------------------------------------
def _example_generations(root: Path) -> str:
    return f"{_report(root, 'example')['generations']} generations"


def _robust_lockup_spread(root: Path) -> str:
    """The optimum's engagement times over the robust run's points (earliest, latest)."""
    times = [p["optimum"]["engagement_time_s"] for p in _report(root, "robust")["points"]
             if p.get("optimum")]
    return f"{min(times):.2f} s to {max(times):.2f} s, {max(times) - min(times):.2f} s apart"


def _seed_misses(root: Path) -> str:
    """The profiles the seeds that miss the acceptance stop at (``seeds.json``)."""
    _, runs = _seed_runs(root)
    missed = [r for r in runs if not r["meets_acceptance"] and r.get("parameters")]
    if not missed:
        return "no seed misses"
    return "; ".join(f"seed {r['seed']}: {describe_profile(r['parameters'])}" for r in missed)


def _seed_rates(root: Path) -> str:
    """Simulations per second of bench_optimize's runs (``seeds.json``), and what one
    simulation costs a worker."""
    _, runs = _seed_runs(root)
    rates = [r["simulations"] / r["wall_time_s"] for r in runs]
    per = [r["wall_time_s"] * r["workers"] / r["simulations"] for r in runs]
    return (f"{min(rates):.1f}-{max(rates):.1f} simulations per second on "
            f"{runs[0]['workers']} worker(s), {min(per):.3f}-{max(per):.3f} s of a worker per "
            "simulation")


def _runs_time(root: Path) -> str:
    """The documented runs' wall time: the sum over their reports (start-up included)."""
    total = sum(_report(root, n)["wall_time_s"] + _report(root, n).get("startup_time_s", 0.0)
                for n in RUNS)
    return f"{total / 60:.1f} min"


def _ssp_shipped_heat(name: str) -> Callable[[Path], str]:
    def figure(root: Path) -> str:
        report = _report(root, name)
        check = report.get("ssp_check", report) if name == "example" else report
        return _pct(check["shipped"]["difference_rel"]["energy_dissipated_J"])
    return figure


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
    "optimize_seed_misses": _seed_misses,
    "optimize_seed_rates": _seed_rates,
    "optimize_runs_time": _runs_time,
    "optimize_example_generations": _example_generations,
    "optimize_robust_lockup_spread": _robust_lockup_spread,
    "optimize_ssp_shipped_heat": _ssp_shipped_heat("example"),
    "optimize_ssp_paper_shipped_heat": _ssp_shipped_heat("ssp_check_paper"),
    # the code's constants
    "optimize_pressure_limit": _pressure_limit,
    "optimize_pressure_envelope": _pressure_envelope,
    "optimize_engagement_slip": _engagement_slip,
    "optimize_candidate_steps": _candidate_steps,
    "optimize_candidate_steps_ratio": _candidate_steps_ratio,
    "optimize_default_box": _default_box,
    "optimize_robust_box": _robust_box,
    "optimize_resolution": _resolution,
    "optimize_global_share": _run_constant("LOCAL_SHARE", lambda x: f"{_g(100 * (1 - x))} %"),
    "optimize_global_members": _global_members,
    "optimize_penalty": _run_constant("PENALTY", lambda x: f"{_g(x)}x"),
    "optimize_local_step": _run_constant("LOCAL_STEP", lambda x: f"{_g(100 * x)} %"),
    "optimize_two_phase_budget": _run_constant("MIN_TWO_PHASE_BUDGET", str),
    "optimize_pareto_levels": _run_constant("PARETO_LEVELS", str),
    "optimize_max_knots": _profiles_constant("MAX_KNOTS"),
    "optimize_fmu_table_knots": _profiles_constant("FMU_TABLE_KNOTS"),
    "optimize_ssp_tolerance": _ssp_constant("TOLERANCE", lambda x: f"{_g(100 * x)} %"),
    "optimize_ssp_rigid_step": _ssp_constant("RIGID_STEP_S", lambda x: f"{_g(1e3 * x)} ms"),
    "optimize_ssp_step": _ssp_constant("STEP_S", lambda x: f"{_g(1e3 * x)} ms"),
    "optimize_ssp_rigid_shaft": _rigid_shaft,
    "optimize_ssp_shipped_shaft": _shipped_shaft,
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
