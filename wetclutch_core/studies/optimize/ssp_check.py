"""The optimum in the SSP system in libcosim against the monolithic run (`optimize --ssp-check`).

The shipped ``WetClutchDrivetrain.ssp`` (pressure profile, clutch with its hub, compliant
driveline) is loaded by libcosim as any SSP user loads it (``CosimExecution.from_ssp_file``).
The pressure-profile FMU can only describe the paper's trapezoid (five parameters, and its step
is built into the FMU binary), so the optimum's table reaches the clutch another way: libcosim's
override manipulator sets the clutch's ``p_control`` input at every communication point to the
table's value (the value a table input of an FMU host holds over the step), replacing what the
pressure component sends.  The clutch's ``omega_in`` and ``T_oil`` start at the report point.

The monolithic run is ``wetclutch simulate --profile best_profile.toml`` at the same point (the
kernel with its own rigid shaft).  Compared: the engagement time (first communication point
after the onset with |slip| <= 1 % of w1, as cosim.compare.master_metrics), the energy
dissipated up to the release, the peak torque and the lock-up overshoot over the plateau
T(release), each read from libcosim's series at the communication points.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

SSP = "WetClutchDrivetrain.ssp"
STEP_S = 1e-3
TOLERANCE = 0.01
RECORDED = ("clutch.slip", "clutch.torque", "clutch.energy_dissipated", "clutch.p_control")
#: what must be within TOLERANCE of the monolithic run
CHECKED = ("engagement_time_s", "energy_dissipated_J", "peak_torque_Nm")


def required_files() -> tuple[str, ...]:
    return (SSP,)


def run_profile_in_libcosim(ssp: Path, profile, omega_in: float, T_oil: float,
                            t_end: float, step: float = STEP_S) -> dict[str, np.ndarray]:
    """The series of :data:`RECORDED` (and ``time``) of the package in libcosim with the
    clutch's p_control set from the profile's table at every communication point."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(step * 1e9)))
    n = int(round(t_end / step))

    def ref(name: str) -> tuple[int, int]:
        component, variable = name.split(".", 1)
        index = execution.slave_index_from_instance_name(component)
        vr = next(v.reference for v in execution.slave_variables(index)
                  if v.name.decode() == variable)
        return index, vr

    clutch, vr_omega = ref("clutch.omega_in")
    execution.real_initial_value(clutch, vr_omega, float(omega_in))
    execution.real_initial_value(*ref("clutch.T_oil"), float(T_oil))
    _, vr_p = ref("clutch.p_control")
    manipulator = CosimManipulator.create_override()
    execution.add_manipulator(manipulator)
    observer = CosimObserver.create_time_series(buffer_size=n + 2)
    execution.add_observer(observer)
    refs = {name: ref(name) for name in RECORDED}
    for name in RECORDED:
        observer.start_time_series(*refs[name], CosimVariableType.REAL)
    for k in range(n):
        manipulator.slave_real_values(clutch, [vr_p], [float(profile.pressure(k * step))])
        if not execution.step(1):
            raise RuntimeError(f"libcosim stopped at t = {k * step:g} s")
    series = {}
    times = None
    for name in RECORDED:
        index, vr = refs[name]
        t_ns, _, values = observer.time_series_real_samples(index, vr, 0, n + 1)
        t_last, _, last = observer.time_series_real_samples(index, vr, n, 1)
        series[name] = np.asarray(list(values) + list(last), float)
        times = np.asarray(list(t_ns) + list(t_last), float) * 1e-9
    series["time"] = times
    observer = manipulator = None  # free the execution (FMUs, threads) with its last reference
    return series


def series_metrics(series: dict[str, np.ndarray], omega_in: float, onset: float,
                   release: float) -> dict[str, float]:
    """Engagement time, energy up to the release, peak torque and overshoot of a series."""
    from wetclutch_core.metrics import MetricDefinitions

    t = series["time"]
    slip = np.abs(series["clutch.slip"])
    torque = series["clutch.torque"]
    hits = np.nonzero((t > onset) & (slip <= MetricDefinitions().slip_fraction * omega_in))[0]
    t_e = float(t[hits[0]]) if hits.size else math.nan
    inside = (t >= onset) & (t <= release)
    plateau = float(np.interp(release, t, torque))
    return {"engagement_time_s": t_e,
            "energy_dissipated_J": float(np.interp(release, t,
                                                   series["clutch.energy_dissipated"])),
            "peak_torque_Nm": float(np.max(np.abs(torque))),
            "lockup_overshoot_Nm": max(float(np.max(torque[inside])) - plateau, 0.0)}


def ssp_check(res, params, fmu_dir: Path, out: Path | None = None) -> dict:
    """The optimum (and the baseline) in libcosim vs the monolithic run, at the report point."""
    from wetclutch_core.studies.optimize.report import point_scenario, simulate_summary

    problem = res.problem
    name = problem.objectives[0]
    best = res.best
    if best is None:
        return {"within_1pct": False, "error": "no feasible optimum to check"}
    rows = best.rows
    worst = int(np.nanargmax([r.get(name, math.nan) for r in rows]))
    point = problem.points[worst]
    out_check = {"ssp": str(Path(fmu_dir) / SSP), "step_s": STEP_S, "point": dict(point),
                 "tolerance_rel": TOLERANCE}
    for role, profile in (("optimum", best.profile(problem.kind)),):
        scenario = point_scenario(profile, point, params, res.t_end)
        _, mono = simulate_summary(profile, point, params, res.t_end)
        series = run_profile_in_libcosim(Path(fmu_dir) / SSP, profile, scenario.omega_in,
                                         scenario.T_oil, res.t_end)
        cosim = series_metrics(series, scenario.omega_in, profile.onset_time,
                               profile.release_time)
        rel = {k: (cosim[k] / mono[k] - 1.0) if mono.get(k) else math.nan for k in cosim}
        out_check[role] = {"libcosim": cosim,
                           "monolithic": {k: mono[k] for k in cosim},
                           "difference_rel": rel}
    diffs = out_check["optimum"]["difference_rel"]
    out_check["within_1pct"] = bool(all(abs(diffs[k]) <= TOLERANCE for k in CHECKED))
    out_check["checked"] = list(CHECKED)
    return out_check
