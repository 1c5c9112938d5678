"""Co-simulate the .ssp and compare with the monolithic clutch FMU (:func:`cosimulate`); the
step-size study (:func:`run_study`).  The command ``wetclutch cosim``: commands/cosim.py.

    wetclutch cosim [--ssp FILE] [--step S] [--method M] [--t-end T] [--json]
    wetclutch cosim --study DOCS_DIR     # DOCS_DIR/COSIMULATION.md, figures, cosim_study.json

The master and its methods: :mod:`wetclutch_core.cosim.coupling`; the SSP reading:
:mod:`~wetclutch_core.cosim.system`; the comparison: :mod:`~wetclutch_core.cosim.compare`; the
linear stability analysis: :mod:`~wetclutch_core.cosim.stability`; third-party masters:
:mod:`~wetclutch_core.cosim.masters`.  The page's prose is ``templates/COSIMULATION.md``, with
every number filled in from the study's runs.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from wetclutch_core.cosim.compare import ACCEPTANCE, compare, master_metrics
from wetclutch_core.cosim.coupling import (
    METHODS,
    CouplingOptions,
    run_coupled,
    run_monolithic,
)
from wetclutch_core.cosim.system import CosimError, SystemDescription, read_system

DEFAULT_SSP = Path("dist") / "WetClutchDrivetrain.ssp"
#: Communication steps of the study [s].
STUDY_STEPS = (2e-4, 5e-4, 1e-3, 2e-3, 5e-3)
TEMPLATE = Path(__file__).resolve().parent / "templates" / "COSIMULATION.md"


def run_study(system: SystemDescription, steps=STUDY_STEPS, methods=METHODS,
              t_end: float | None = None, masters: bool = True, progress=print) -> dict:
    """Every method at every step against the monolithic run at the same step; the
    third-party masters at 1 ms (those installed)."""
    rows, runs = [], {}
    for h in steps:
        mono = run_monolithic(system, h, t_end)
        runs[("monolithic", h)] = mono
        for method in methods:
            try:
                run = run_coupled(system, CouplingOptions(method=method, step=h, t_end=t_end))
            except CosimError as exc:  # an unstable coupling can drive an FMU to fail
                rows.append({"step_s": h, "method": method, "error": str(exc)})
                progress(f"h = {h:g} s {method:13s} failed: {exc}")
                continue
            runs[(method, h)] = run
            row = compare(run, mono, system)
            rows.append(row)
            d = row["difference"]
            progress(f"h = {h:g} s {method:13s} t_e {d['engagement_time_rel']:+.2e}  "
                     f"ripple/T_r {d['locked_torque_peak_to_peak_per_T_r']:.3g}  "
                     f"({run.wall_time_s:.1f} s)")
    exchange = []
    if 1e-3 in steps:
        exchange = run_exchange_comparison(system, runs[("monolithic", 1e-3)], methods,
                                           t_end, progress)
    third = []
    if masters and 1e-3 in steps:
        third = run_masters(system, runs[("monolithic", 1e-3)],
                            next(r for r in rows if r["step_s"] == 1e-3), t_end, progress)
    return {"rows": rows, "runs": runs, "masters": third, "exchange": exchange}


#: The drivetrain output the shipped ssd connects to clutch.T_load, and the alternative the
#: study compares it with.
MEAN_TORQUE, END_TORQUE = "torque_mean", "torque"


def with_load_torque_source(system: SystemDescription, connector: str) -> SystemDescription:
    """The system with clutch.T_load fed by ``drivetrain.<connector>`` instead (same FMUs)."""
    source = system.source_of("clutch", "T_load")
    if source is None:
        raise CosimError("clutch.T_load is not fed by a connection")
    connections = [(s_el, connector if (e_el, e_c) == ("clutch", "T_load") else s_c, e_el, e_c)
                   for s_el, s_c, e_el, e_c in system.connections]
    return dataclasses.replace(system, connections=connections)


def run_exchange_comparison(system: SystemDescription, mono, methods, t_end: float | None,
                            progress=print) -> list[dict]:
    """Every method at 1 ms with the end-of-step shaft torque exchanged instead of the
    step-mean one: the engagement time's drift that made the ssd connect torque_mean."""
    other = with_load_torque_source(system, END_TORQUE)
    out = []
    for method in methods:
        try:
            run = run_coupled(other, CouplingOptions(method=method, step=1e-3, t_end=t_end))
        except CosimError as exc:
            out.append({"method": method, "source": END_TORQUE, "error": str(exc)})
            continue
        report = compare(run, mono, system)
        d = report["difference"]
        out.append({"method": method, "source": END_TORQUE,
                    "engagement_time_s": report["coupled"]["engagement_time_s"],
                    "difference": d})
        progress(f"h = 0.001 s {method:13s} drivetrain.{END_TORQUE} -> clutch.T_load: t_e "
                 f"{d['engagement_time_rel']:+.2e}")
    return out


def run_masters(system: SystemDescription, mono, mono_report: dict, t_end: float | None,
                progress=print) -> list[dict]:
    """libcosim, ecos and fmpy.ssp on the package at 1 ms (a master not installed is noted)."""
    from wetclutch_core.cosim import masters

    t_end = system.stop_time if t_end is None else t_end
    runners = {"libcosim": lambda: masters.run_libcosim(system.path, 1e-3, t_end),
               "ecos": lambda: masters.run_ecos(system.path, 1e-3, t_end, system.parameter_set),
               "fmpy.ssp": lambda: masters.run_fmpy_ssp(system.path, 1e-3, t_end,
                                                        system.parameter_set)}
    out = []
    for name, runner in runners.items():
        if name in masters.BOUND_SET_ONLY \
                and system.parameter_set != system.bound_parameter_set:
            out.append({"master": name, "error": f"not run: it applies only the set the ssd "
                        f"binds ({system.bound_parameter_set}), not {system.parameter_set}"})
            progress(f"{name:9s} not run (applies only the ssd's bound set)")
            continue
        try:
            result = master_metrics(runner(), mono, mono_report, system)
        except ImportError as exc:
            out.append({"master": name, "error": f"not installed ({exc})"})
            continue
        out.append(result)
        progress(f"{name:9s} t_e {result['engagement_time_rel']:+.2e}  ripple/T_r "
                 f"{result['locked_torque_peak_to_peak_per_T_r']:.3g}")
    return out


def write_study(docs_dir: Path, study: dict, system: SystemDescription) -> list[Path]:
    """docs_dir/COSIMULATION.md, docs_dir/figures/cosim_*.png, docs_dir/cosim_study.json."""
    from wetclutch_core.commands.args import json_safe
    from wetclutch_core.cosim.figures import plot_error_vs_step, plot_lockup, plot_scenario
    from wetclutch_core.io import write_text_atomic

    docs_dir = Path(docs_dir)
    figures = docs_dir / "figures"
    rows = [{**r, "ssp": Path(r["ssp"]).name} if "ssp" in r else r for r in study["rows"]]
    h_show = 1e-3 if ("gauss-seidel", 1e-3) in study["runs"] else rows[0]["step_s"]
    written = [plot_error_vs_step(rows, figures / "cosim_error_vs_step.png"),
               plot_lockup(study["runs"], rows, h_show, figures / "cosim_lockup.png"),
               plot_scenario(study["runs"], h_show, figures / "cosim_paper_scenario.png")]
    converged = converged_row(rows)
    data = {"ssp": system.path.name, "parameter_set": system.parameter_set, "rows": rows,
            "slipping_acceleration_rad_s2": slipping_acceleration(
                study["runs"][("implicit", converged["step_s"])]),
            "masters": study["masters"], "exchange": study.get("exchange", []),
            "stability": stability_summary(system)}
    path = docs_dir / "cosim_study.json"
    write_text_atomic(path, json.dumps(json_safe(data), indent=1) + "\n")
    written.append(path)
    path = docs_dir / "COSIMULATION.md"
    write_text_atomic(path, study_report(data, system))
    written.append(path)
    return written


def stability_summary(system: SystemDescription) -> dict:
    """Worst spectral radius per master and step, the largest stable step of each; the same
    limits with the end-of-step torque exchanged (the alternative to the ssd's)."""
    from wetclutch_core.cosim import stability

    lin = stability.linearisation_of(system)  # the system's own exchange
    end = dataclasses.replace(lin, mean_torque=False)
    steps = (1e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2)
    return {"linearisation": lin.__dict__,
            "worst_radius": {m: {f"{h:g}": stability.worst_radius(m, lin, h) for h in steps}
                             for m in stability.MASTERS},
            "largest_stable_step_s": {m: stability.largest_stable_step(m, lin)
                                      for m in stability.MASTERS},
            "largest_stable_step_end_torque_s": {m: stability.largest_stable_step(m, end)
                                                 for m in stability.MASTERS},
            "h_max_s": stability.H_MAX}


def slipping_acceleration(run) -> float:
    """The hub's mean acceleration while the slip falls from 80 % to 20 % of omega_in
    [rad/s^2] (the slipping phase of a coupled run)."""
    slip = np.asarray(run["clutch.slip"], float)
    w1 = float(run["clutch.omega_in"][0])
    below = np.nonzero(slip <= 0.8 * w1)[0]
    if below.size == 0:
        return math.nan
    i = below[0]
    after = np.nonzero(slip[i:] < 0.2 * w1)[0]  # the engagement, not the release
    if after.size == 0 or after[0] == 0:
        return math.nan
    j = i + after[0]
    return float((slip[i] - slip[j]) / (run.times[j] - run.times[i]))


def _limit(h: float, h_max: float) -> str:
    return f"stable at every step tried (to {h_max * 1e3:g} ms)" if h >= h_max \
        else f"{h * 1e3:.2f} ms"


def _pct(value: float) -> str:
    return "n/a" if not math.isfinite(value) else f"{100 * value:+.2f} %"


def _yes(flag: bool) -> str:
    return "yes" if flag else "NO"


def study_report(data: dict, system: SystemDescription) -> str:
    """The text of docs/COSIMULATION.md: the template with the study's numbers and tables."""
    rows, stab = data["rows"], data["stability"]
    lin = stab["linearisation"]
    mono = next(r for r in rows if math.isclose(r["step_s"], 1e-3) and "error" not in r)
    radius = ["| h [s] | " + " | ".join(stab["worst_radius"]) + " |",
              "|---|" + "---|" * len(stab["worst_radius"])]
    for h in next(iter(stab["worst_radius"].values())):
        radius.append(f"| {h} | " + " | ".join(f"{stab['worst_radius'][m][h]:.4f}"
                                               for m in stab["worst_radius"]) + " |")
    converged = converged_row(rows)
    t_conv = converged["coupled"]["engagement_time_s"]
    table = ["| h [s] | method | engagement | vs converged | disengagement | U_gd | "
             "locked p-p / T_r | doSteps | wall [s] |", "|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (METHODS.index(r["method"]), r["step_s"])):
        if "error" in r:
            table.append(f"| {r['step_s']:g} | {r['method']} | failed: {r['error']} "
                         "| | | | | | |")
            continue
        d = r["difference"]
        table.append(f"| {r['step_s']:g} | {r['method']} | {_pct(d['engagement_time_rel'])} | "
                     f"{_pct(r['coupled']['engagement_time_s'] / t_conv - 1.0)} | "
                     f"{_pct(d['disengagement_time_rel'])} | "
                     f"{_pct(d['gap_deviation_coefficient_rel'])} | "
                     f"{100 * d['locked_torque_peak_to_peak_per_T_r']:.3f} % | "
                     f"{r['counters']['fmu_steps']} | {r['wall_time_s']['coupled']:.1f} |")
    third = ["| master | engagement time [s] | vs monolithic | locked torque [N m] | "
             "p-p / T_r | bindings read back | acceptance |", "|---|---|---|---|---|---|---|"]
    for m in data["masters"]:
        if "error" in m:
            third.append(f"| {m['master']} | {m['error']} | | | | | |")
            continue
        lo, hi = m["locked_torque_range_Nm"]
        p = m["parameters_read_back"]
        third.append(f"| {m['master']} | {m['engagement_time_s']:.4f} | "
                     f"{_pct(m['engagement_time_rel'])} | {lo:.2f} .. {hi:.2f} | "
                     f"{100 * m['locked_torque_peak_to_peak_per_T_r']:.3f} % | "
                     + ", ".join(f"{k} = {v:.4g}" for k, v in p.items()) + " | "
                     + ", ".join(_yes(v) for v in m["acceptance"].values()) + " |")
    shipped = {r["method"]: r for r in rows
               if math.isclose(r["step_s"], 1e-3) and "error" not in r}
    exchange = [f"| method | drivetrain.{MEAN_TORQUE} (shipped) | drivetrain.{END_TORQUE} "
                "(end of step) |", "|---|---|---|"]
    for e in data.get("exchange", []):
        ours = shipped.get(e["method"])
        mean = _pct(ours["difference"]["engagement_time_rel"]) if ours else "n/a"
        end = f"failed: {e['error']}" if "error" in e \
            else _pct(e["difference"]["engagement_time_rel"])
        exchange.append(f"| {e['method']} | {mean} | {end} |")
    h_j, h_e = stab["largest_stable_step_s"], stab["largest_stable_step_end_torque_s"]
    text = TEMPLATE.read_text(encoding="utf-8")
    return text.format(
        set=data["parameter_set"], I_h=lin["hub_inertia"], I_L=lin["load_inertia"],
        k=lin["stiffness"], c=lin["damping"],
        f_locked=math.sqrt(lin["stiffness"] / lin["load_inertia"]) / (2 * math.pi),
        zeta=lin["damping"] / (2 * math.sqrt(lin["stiffness"] * lin["load_inertia"])),
        h_jacobi=h_j["jacobi"] * 1e3, h_gs=h_j["gauss-seidel"] * 1e3,
        h_implicit=_limit(h_j["implicit"], stab["h_max_s"]),
        h_jacobi_end=h_e["jacobi"] * 1e3, h_gs_end=h_e["gauss-seidel"] * 1e3,
        h_implicit_end=_limit(h_e["implicit"], stab["h_max_s"]),
        a_slip=data["slipping_acceleration_rad_s2"], radius_table="\n".join(radius),
        study_table="\n".join(table), masters_table="\n".join(third),
        t_e=mono["monolithic"]["engagement_time_s"], window=mono["locked_window_s"][0],
        T_r=mono["T_r_Nm"], ripple_limit=100 * ACCEPTANCE["locked_ripple"],
        t_e_limit=100 * ACCEPTANCE["engagement_time"], exchange_table="\n".join(exchange),
        h_converged=converged["step_s"] * 1e3,
        compliance=_pct(converged["difference"]["engagement_time_rel"]))


def converged_row(rows: list[dict]) -> dict:
    """The implicit run at the study's smallest step: the converged co-simulation of the
    compliant system, the reference of the coupling error (its own difference from the rigid
    monolithic clutch is the driveline's compliance)."""
    done = [r for r in rows if r["method"] == "implicit" and "error" not in r]
    if not done:
        raise CosimError("the study has no implicit run to serve as the converged reference")
    return min(done, key=lambda r: r["step_s"])


def cosimulate(ssp: str | Path = DEFAULT_SSP, step: float | None = None,
               method: str | None = None, t_end: float | None = None,
               parameter_set: str | None = None,
               tolerance: float = CouplingOptions.tolerance) -> dict:
    """Co-simulate the SSP package ``ssp`` on the paper's scenario and compare with the
    monolithic clutch FMU (its own rigid shaft) at the same step; ``None`` takes the ssd's
    value (step, method, DefaultExperiment stop time, bound parameter set).  Returns the
    comparison of :func:`~wetclutch_core.cosim.compare.compare`.  Raises CosimError."""
    with read_system(ssp, parameter_set) as system:
        options = CouplingOptions(method=method or system.method, step=step or system.step,
                                  t_end=t_end, tolerance=tolerance)
        options.validate()
        coupled = run_coupled(system, options)
        mono = run_monolithic(system, options.step, options.t_end)
        return compare(coupled, mono, system)


def study(ssp: str | Path, docs_dir: str | Path, t_end: float | None = None,
          parameter_set: str | None = None) -> list[Path]:
    """The step-size study of ``ssp`` written to ``docs_dir`` (:func:`write_study`)."""
    with read_system(ssp, parameter_set) as system:
        return write_study(Path(docs_dir), run_study(system, t_end=t_end), system)
