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

#: The FMUs' switch that keeps every step of an instance in Python (its declaration:
#: fmu_src/wetclutch_fmu_common.py, which the FMUs carry without this package; a test keeps
#: the two equal)
PYTHON_STEP_VARIABLE = "WETCLUTCH_FMU_PYTHON_STEP"

DEFAULT_SSP = Path("dist") / "WetClutchDrivetrain.ssp"
#: Communication steps of the study [s] (the smallest: the converged reference).
STUDY_STEPS = (1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2)
#: Steps at which the third-party masters run the package [s].
MASTER_STEPS = (1e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2)
#: Engagement within this of the converged coupled run: up to 2 ms, and above (issue 22).
ENGAGEMENT_LIMIT_SMALL, ENGAGEMENT_LIMIT_LARGE, SMALL_STEP_S = 0.02, 0.05, 2e-3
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
    third, speed = [], {}
    converged = converged_row(rows)
    if masters:
        third = run_masters(system, runs, rows, converged, t_end, progress)
        speed = measure_speed(system, progress)
    return {"rows": rows, "runs": runs, "masters": third, "exchange": exchange,
            "speed": speed}


#: The drivetrain output the shipped ssd connects to clutch.T_load, and the previous exchange
#: the study compares it with (hub speed and step-mean torque only, no hub model).
COUPLING_TORQUE, END_TORQUE = "torque_coupling", "torque_mean"


def with_load_torque_source(system: SystemDescription, connector: str) -> SystemDescription:
    """The system with clutch.T_load fed by ``drivetrain.<connector>`` instead (same FMUs);
    any other source than torque_coupling drops the hub model's connections (the drivetrain
    then holds the hub speed as given)."""
    source = system.source_of("clutch", "T_load")
    if source is None:
        raise CosimError("clutch.T_load is not fed by a connection")
    connections = [(s_el, connector if (e_el, e_c) == ("clutch", "T_load") else s_c, e_el, e_c)
                   for s_el, s_c, e_el, e_c in system.connections
                   if connector == COUPLING_TORQUE or not (e_el == "drivetrain"
                                                           and e_c.startswith("hub_"))]
    return dataclasses.replace(system, connections=connections)


def run_exchange_comparison(system: SystemDescription, mono, methods, t_end: float | None,
                            progress=print) -> list[dict]:
    """Every method at 1 ms with the previous exchange (hub speed and the step-mean shaft
    torque, no hub model) instead of the shipped one."""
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


def engagement_limit(step: float) -> float:
    """The accepted engagement difference from the converged run at ``step`` [1]."""
    return ENGAGEMENT_LIMIT_SMALL if step <= SMALL_STEP_S * (1 + 1e-9) \
        else ENGAGEMENT_LIMIT_LARGE


def run_masters(system: SystemDescription, runs: dict, rows: list[dict], converged: dict,
                t_end: float | None, progress=print, steps=MASTER_STEPS) -> list[dict]:
    """libcosim, ecos and fmpy.ssp on the package at each of ``steps`` (a master not
    installed is noted; a run that fails is recorded with its error), against the monolithic
    run at the same step and the converged coupled run."""
    from wetclutch_core.cosim import masters

    t_end = system.stop_time if t_end is None else t_end
    t_conv = converged["coupled"]["engagement_time_s"]
    runners = {"libcosim": lambda h: masters.run_libcosim(system.path, h, t_end),
               "ecos": lambda h: masters.run_ecos(system.path, h, t_end, system.parameter_set),
               "fmpy.ssp": lambda h: masters.run_fmpy_ssp(system.path, h, t_end,
                                                          system.parameter_set)}
    out = []
    for name, runner in runners.items():
        if name in masters.BOUND_SET_ONLY \
                and system.parameter_set != system.bound_parameter_set:
            out.append({"master": name, "error": f"not run: it applies only the set the ssd "
                        f"binds ({system.bound_parameter_set}), not {system.parameter_set}"})
            progress(f"{name:9s} not run (applies only the ssd's bound set)")
            continue
        for h in steps:
            report = next((r for r in rows if math.isclose(r["step_s"], h) and "error" not in r
                           and "monolithic" in r), None)
            if ("monolithic", h) not in runs or report is None:
                continue
            mono = runs[("monolithic", h)]
            try:
                result = master_metrics(runner(h), mono, report, system)
            except ImportError as exc:
                out.append({"master": name, "error": f"not installed ({exc})"})
                break
            except Exception as exc:  # a master that stops: recorded, the study goes on
                out.append({"master": name, "step_s": h, "error": f"failed: {exc}"})
                progress(f"{name:9s} h = {h:g} s failed: {exc}")
                continue
            rel = result["engagement_time_s"] / t_conv - 1.0
            result["engagement_vs_converged_rel"] = rel
            result["acceptance"] = {
                "no_failure": bool(math.isfinite(result["engagement_time_s"])),
                "engagement_within_limit_of_converged": bool(abs(rel) <= engagement_limit(h)),
                "locked_ripple_within_2pct_of_T_r": result["acceptance"][
                    "locked_ripple_within_2pct_of_T_r"]}
            out.append(result)
            progress(f"{name:9s} h = {h:g} s t_e vs converged {rel:+.2e}  ripple/T_r "
                     f"{result['locked_torque_peak_to_peak_per_T_r']:.3g}")
    return out


def kernel_alone_time(system: SystemDescription, step: float = 1e-3,
                      t_end: float | None = None, repeat: int = 3) -> float:
    """Best-of wall time of the clutch kernel alone doing the co-simulation's steps:
    ``Stepper.advance`` to every communication point with the pressure of the system's profile
    set at each step's start (the set's own rigid shaft) [s].  Steps 2..n, as
    ``masters.run_libcosim`` times them (its first step is the system's start-up)."""
    import time

    from wetclutch_core.cosim.compare import scenario_of
    from wetclutch_core.parameters import load_parameters
    from wetclutch_core.solver import Stepper

    params = load_parameters(system.parameter_set)
    t_end = system.stop_time if t_end is None else t_end
    scenario = scenario_of(system, params, t_end)
    n = int(round(t_end / step))
    pressures = [float(scenario.pressure(k * step)) for k in range(n)]
    best = math.inf
    for _ in range(repeat):
        stepper = Stepper(params)
        stepper.set_inputs(pressures[0], scenario.omega_in, scenario.T_oil)
        stepper.advance(step)
        t0 = time.perf_counter()
        for k in range(1, n):
            stepper.set_inputs(pressures[k], scenario.omega_in, scenario.T_oil)
            stepper.advance((k + 1) * step)
        best = min(best, time.perf_counter() - t0)
    return best


def speed_rounds(system: SystemDescription, step: float = 1e-3, rounds: int = 3) -> dict:
    """The shipped package in libcosim at ``step`` to the stop time, the kernel alone doing
    the same steps (:func:`kernel_alone_time`, just before and just after the package's run:
    their mean) and libcosim stepping three trivial FMUs
    (``masters.libcosim_stepping_floor``: the master's own cost), measured back to back in
    each of ``rounds`` rounds, so that each round's ratio compares runs of the same moment
    (this machine's speed moves by 2x within a minute).  Stepping only: steps 2..n; the
    package's first step (libcosim initialises the system in it) is reported apart.

    Returns the per-round figures (``rounds``), the median round's (``libcosim_wall_s``,
    ``kernel_wall_s``, ``libcosim_floor_wall_s``, ``first_step_s``: one moment's figures,
    not bests of different moments) and ``ratio``, the median of the rounds' libcosim /
    kernel alone.  Raises ImportError without libcosim."""
    import statistics

    from wetclutch_core.cosim import masters

    per_round = []
    for _ in range(rounds):
        before = kernel_alone_time(system, step, repeat=1)
        run = masters.run_libcosim(system.path, step, system.stop_time)
        after = kernel_alone_time(system, step, repeat=1)
        kernel = 0.5 * (before + after)  # the kernel around the package's run: one moment
        floor = masters.libcosim_stepping_floor(system.path, step, system.stop_time)
        per_round.append({"libcosim_wall_s": run.wall_time_s, "kernel_wall_s": kernel,
                          "libcosim_floor_wall_s": floor,
                          "first_step_s": run.first_step_time_s,
                          "ratio": run.wall_time_s / kernel})
    middle = sorted(per_round, key=lambda r: r["ratio"])[(len(per_round) - 1) // 2]
    return {"step_s": step, "t_end_s": system.stop_time,
            "timed_steps": round(system.stop_time / step) - 1,
            **{key: value for key, value in middle.items() if key != "ratio"},
            "ratio": statistics.median(r["ratio"] for r in per_round),
            "rounds": per_round}


def measure_speed(system: SystemDescription, progress=print, step: float = 1e-3) -> dict:
    """:func:`speed_rounds` (5 rounds) and the same package with every FMU step in Python
    (``WETCLUTCH_FMU_PYTHON_STEP=1``, docs/FMU.md "Compiled steps"), for the study."""
    import os

    from wetclutch_core.cosim import masters

    if system.parameter_set != system.bound_parameter_set:
        return {}
    try:
        result = speed_rounds(system, step, rounds=5)
    except ImportError:
        return {}
    previous = os.environ.get(PYTHON_STEP_VARIABLE)
    os.environ[PYTHON_STEP_VARIABLE] = "1"  # read by each FMU instance when instantiated
    try:
        python_wall = masters.run_libcosim(system.path, step, system.stop_time).wall_time_s
    finally:
        if previous is None:
            os.environ.pop(PYTHON_STEP_VARIABLE, None)
        else:
            os.environ[PYTHON_STEP_VARIABLE] = previous
    result["libcosim_python_steps_wall_s"] = python_wall
    progress(f"libcosim {result['libcosim_wall_s']:.3f} s (every step in Python "
             f"{python_wall:.3f} s; libcosim alone {result['libcosim_floor_wall_s']:.3f} s), "
             f"kernel alone {result['kernel_wall_s']:.3f} s: median of the rounds "
             f"{result['ratio']:.2f}x")
    return result


def write_study(docs_dir: Path, study: dict, system: SystemDescription) -> list[Path]:
    """docs_dir/COSIMULATION.md, docs_dir/figures/cosim_*.png, docs_dir/cosim_study.json."""
    from wetclutch_core.cosim.figures import plot_error_vs_step, plot_lockup, plot_scenario
    from wetclutch_core.io import write_text_atomic
    from wetclutch_core.jsonsafe import json_safe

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
            "speed": study.get("speed", {}), "stability": stability_summary(system)}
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
    old = dataclasses.replace(lin, mean_torque=True, hub_model=False)
    steps = (1e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2, 1e-1)
    worst = {m: {f"{h:g}": stability.worst_radius(m, lin, h) for h in steps}
             for m in stability.MASTERS}
    return {"linearisation": lin.__dict__, "worst_radius": worst,
            "worst_radius_previous_exchange": {
                m: {f"{h:g}": stability.worst_radius(m, old, h) for h in steps}
                for m in ("jacobi", "gauss-seidel")},
            "largest_stable_step_s": {m: stability.largest_stable_step(m, lin)
                                      for m in stability.MASTERS},
            "largest_stable_step_previous_exchange_s": {
                m: stability.largest_stable_step(m, old) for m in stability.MASTERS},
            "fmu_step_limits_s": stability.default_step_limits(),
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
    prev = stab["worst_radius_previous_exchange"]
    radius = ["| h [s] | " + " | ".join(stab["worst_radius"]) + " | "
              + " | ".join(f"{m}, previous exchange" for m in prev) + " |",
              "|---|" + "---|" * (len(stab["worst_radius"]) + len(prev))]
    for h in next(iter(stab["worst_radius"].values())):
        radius.append(f"| {h} | " + " | ".join(f"{stab['worst_radius'][m][h]:.4f}"
                                               for m in stab["worst_radius"]) + " | "
                      + " | ".join(f"{prev[m][h]:.4f}" for m in prev) + " |")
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
    third = ["| master | h [ms] | engagement time [s] | vs converged | vs monolithic | "
             "locked torque [N m] | p-p / T_r | bindings read back | no failure, engagement, "
             "ripple |", "|---|---|---|---|---|---|---|---|---|"]
    for m in data["masters"]:
        if "error" in m:
            h = f"{1e3 * m['step_s']:g}" if "step_s" in m else ""
            third.append(f"| {m['master']} | {h} | {m['error']} | | | | | | NO |")
            continue
        lo, hi = m["locked_torque_range_Nm"]
        p = m["parameters_read_back"]
        third.append(f"| {m['master']} | {1e3 * m['step_s']:g} | "
                     f"{m['engagement_time_s']:.4f} | "
                     f"{_pct(m.get('engagement_vs_converged_rel', math.nan))} | "
                     f"{_pct(m['engagement_time_rel'])} | {lo:.2f} .. {hi:.2f} | "
                     f"{100 * m['locked_torque_peak_to_peak_per_T_r']:.3f} % | "
                     + ", ".join(f"{k} = {v:.4g}" for k, v in p.items()) + " | "
                     + ", ".join(_yes(v) for v in m["acceptance"].values()) + " |")
    speed = data.get("speed") or {}
    if speed:
        kernel = speed["kernel_wall_s"]
        extra = []
        if "libcosim_python_steps_wall_s" in speed:
            extra = [
                f"| the same, every FMU step in Python (`{PYTHON_STEP_VARIABLE}=1`) | "
                f"{speed['libcosim_python_steps_wall_s']:.3f} | "
                f"{speed['libcosim_python_steps_wall_s'] / kernel:.2f} |",
                "| libcosim alone: three trivial FMUs (the master's own stepping) | "
                f"{speed['libcosim_floor_wall_s']:.3f} | "
                f"{speed['libcosim_floor_wall_s'] / kernel:.2f} |"]
        n = speed.get("timed_steps", round(speed["t_end_s"] / speed["step_s"]))
        rounds = speed.get("rounds", [])
        per_round = ", ".join(f"{r['ratio']:.2f}" for r in rounds)
        speed_table = "\n".join([
            "| run (steps 2..n, the median round) | wall [s] | x kernel alone |",
            "|---|---|---|",
            f"| libcosim, shipped .ssp, h = {1e3 * speed['step_s']:g} ms | "
            f"{speed['libcosim_wall_s']:.3f} | {speed['libcosim_wall_s'] / kernel:.2f} |", *extra,
            f"| kernel alone (Stepper.advance x {n}) | {speed['kernel_wall_s']:.3f} | 1 |"])
        if rounds:
            speed_table += (
                f"\n\nThe ratio libcosim / kernel alone per round (each round's runs back to "
                f"back): {per_round}; median **{speed['ratio']:.2f}** (target <= 3). The "
                f"package's first step, in which libcosim initialises the system (start values, "
                f"parameter bindings, initial-value iterations) and every FMU takes its first "
                f"step in Python: {speed['first_step_s']:.3f} s (the median round; per round "
                + ", ".join(f"{r['first_step_s']:.3f}" for r in rounds) + " s).")
    else:
        speed_table = "(not measured: libcosim not installed, or another parameter set)"

    shipped = {r["method"]: r for r in rows
               if math.isclose(r["step_s"], 1e-3) and "error" not in r}
    exchange = [f"| method | drivetrain.{COUPLING_TORQUE} + hub model (shipped) | "
                f"drivetrain.{END_TORQUE}, hub speed only (previous) |", "|---|---|---|"]
    for e in data.get("exchange", []):
        ours = shipped.get(e["method"])
        mean = _pct(ours["difference"]["engagement_time_rel"]) if ours else "n/a"
        end = f"failed: {e['error']}" if "error" in e \
            else _pct(e["difference"]["engagement_time_rel"])
        exchange.append(f"| {e['method']} | {mean} | {end} |")
    h_j, h_o = stab["largest_stable_step_s"], stab["largest_stable_step_previous_exchange_s"]
    limits, h_max = stab["fmu_step_limits_s"], stab["h_max_s"]
    text = TEMPLATE.read_text(encoding="utf-8")
    return text.format(
        set=data["parameter_set"], I_h=lin["hub_inertia"], I_L=lin["load_inertia"],
        k=lin["stiffness"], c=lin["damping"],
        f_locked=math.sqrt(lin["stiffness"] / lin["load_inertia"]) / (2 * math.pi),
        zeta=lin["damping"] / (2 * math.sqrt(lin["stiffness"] * lin["load_inertia"])),
        h_jacobi=_limit(h_j["jacobi"], h_max), h_gs=_limit(h_j["gauss-seidel"], h_max),
        h_implicit=_limit(h_j["implicit"], h_max),
        h_jacobi_old=h_o["jacobi"] * 1e3, h_gs_old=h_o["gauss-seidel"] * 1e3,
        h_limit_hub=_limit(limits["max_step_hub_model"], h_max),
        h_limit_speed=limits["max_step_speed_only"] * 1e3,
        radius_table="\n".join(radius), speed_table=speed_table,
        study_table="\n".join(table), masters_table="\n".join(third),
        t_conv=t_conv, window=mono["locked_window_s"][0],
        T_r=mono["T_r_Nm"], ripple_limit=100 * ACCEPTANCE["locked_ripple"],
        t_e_limit=100 * ENGAGEMENT_LIMIT_SMALL, t_e_limit_large=100 * ENGAGEMENT_LIMIT_LARGE,
        exchange_table="\n".join(exchange), h_converged=converged["step_s"] * 1e3,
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
               tolerance: float = CouplingOptions.tolerance,
               ssv: str | Path | None = None) -> dict:
    """Co-simulate the SSP package ``ssp`` on the paper's scenario and compare with the
    monolithic clutch FMU (its own rigid shaft) at the same step; ``None`` takes the ssd's
    value (step, method, DefaultExperiment stop time, bound parameter set); ``ssv``: a
    system-level parameter set over it (e.g. ``optimize``'s ``best_profile.ssv``: the pressure
    component runs its table).  Returns the comparison of
    :func:`~wetclutch_core.cosim.compare.compare`.  Raises CosimError."""
    with read_system(ssp, parameter_set, ssv) as system:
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
