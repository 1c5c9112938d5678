"""The optimum in the SSP system in libcosim against the monolithic run (`optimize --ssp-check`).

The shipped ``WetClutchDrivetrain.ssp`` (pressure profile, clutch with its hub, compliant
driveline) is loaded by libcosim as any SSP user loads it (``CosimExecution.from_ssp_file``).
The pressure-profile FMU can only describe the paper's trapezoid (five parameters, and its step
is built into the FMU binary), so the optimum's table reaches the clutch another way: libcosim's
override manipulator sets the clutch's ``p_control`` input at every communication point to the
table's mean over the coming step (:func:`step_mean_pressure`: the value held over the step
that gives the piston the table's impulse), replacing what the pressure component sends.  The
clutch's ``omega_in`` and ``T_oil`` start at the report point.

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
CHECKED = ("engagement_time_s", "energy_dissipated_J")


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
        manipulator.slave_real_values(clutch, [vr_p], [step_mean_pressure(profile, k * step,
                                                                          step)])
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


def step_mean_pressure(profile, t: float, step: float) -> float:
    """The table's mean over [t, t + step] [Pa]: the value held over the step that gives the
    piston the table's pressure impulse (exact for the piecewise-linear table: its rows inside
    the step and the step's ends, trapezoids)."""
    times = np.asarray(profile.times, float)
    inside = times[(times > t) & (times < t + step)]
    knots = np.concatenate([[t], inside, [t + step]])
    # a jump at a row inside the step: the right limit holds after it (np.interp takes the
    # last of repeated rows), the left limit before it
    values = [float(profile.pressure(x)) for x in knots]
    left = [_left_limit(profile, x) for x in knots]
    area = sum(0.5 * (values[i] + left[i + 1]) * (knots[i + 1] - knots[i])
               for i in range(len(knots) - 1))
    return area / step


def _left_limit(profile, x: float) -> float:
    """p(x-) of the table (the value before a jump at x)."""
    times = list(profile.times)
    if x in times:
        k = times.index(x)  # the first of repeated rows: the value arriving from the left
        return float(profile.pressures[k])
    return float(profile.pressure(x))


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


def check_profile(profile, point: dict, params, fmu_dir: Path, t_end: float) -> dict:
    """A profile at an operating point: libcosim's SSP run against the monolithic run."""
    from wetclutch_core.studies.optimize.report import point_scenario, simulate_summary

    scenario = point_scenario(profile, point, params, t_end)
    _, mono = simulate_summary(profile, point, params, t_end)
    series = run_profile_in_libcosim(Path(fmu_dir) / SSP, profile, scenario.omega_in,
                                     scenario.T_oil, t_end)
    cosim = series_metrics(series, scenario.omega_in, profile.onset_time, profile.release_time)
    rel = {k: (cosim[k] / mono[k] - 1.0) if mono.get(k) else math.nan for k in cosim}
    return {"ssp": str(Path(fmu_dir) / SSP), "step_s": STEP_S, "point": dict(point),
            "tolerance_rel": TOLERANCE, "libcosim": cosim,
            "monolithic": {k: mono[k] for k in cosim}, "difference_rel": rel,
            "checked": list(CHECKED),
            "within_1pct": bool(all(abs(rel[k]) <= TOLERANCE for k in CHECKED))}


def ssp_check(res, params, fmu_dir: Path, out: Path | None = None) -> dict:
    """The optimum in libcosim vs the monolithic run, at the report point (the point where the
    optimum's objective is worst)."""
    problem = res.problem
    best = res.best
    if best is None:
        return {"within_1pct": False, "error": "no feasible optimum to check"}
    values = [r.get(problem.objectives[0], math.nan) for r in best.rows]
    worst = int(np.nanargmax(values)) if any(map(math.isfinite, values)) else 0
    return check_profile(best.profile(problem.kind), problem.points[worst], params, fmu_dir,
                         res.t_end)
