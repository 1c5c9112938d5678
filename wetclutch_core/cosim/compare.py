"""Metrics of a co-simulation run against the monolithic run (MODEL.md 8), and the acceptance.

The monolithic reference is the clutch FMU with its own rigid shaft (I_f, T_r of the set),
driven by the same pressure source at the same communication step, so the differences measure
the coupling and the driveline's compliance together.  Metrics come from
:func:`wetclutch_core.metrics.compute_metrics` on a
:class:`~wetclutch_core.solver.SimulationResult` built from the recorded series, except the
engagement time, the peak torque and the lock-up overshoot where the clutch FMU provides
them: its outputs ``lockup_time``, ``peak_torque`` and ``lockup_overshoot`` are read at its
own solver steps (issue 27, item 2;
:func:`fmu_metric_outputs`), so they do not move with the master's step; the recorded
communication points would put t_e on the step grid and miss the short lock-up spike.
"""

from __future__ import annotations

import math

import numpy as np

from wetclutch_core.cosim.coupling import CoupledRun
from wetclutch_core.cosim.system import CosimError, SystemDescription

#: The locked phase for the torque ripple starts at the monolithic engagement time + this many
#: decay times 2 I_load / c_shaft of the driveline's locked torsional mode: its lock-up
#: transient (a real shaft rings) is physics, the ripple measures chatter of the coupling.
LOCK_SETTLE_DECAY_TIMES = 5.0
#: Settling margin when the system has no compliant driveline [s].
LOCK_SETTLE_S = 0.1
#: Acceptance at 1 ms (relative differences; ripple relative to T_r; the energy account's
#: largest |value| relative to the input work; the load's largest |speed| at rest [rad/s]).
ACCEPTANCE = {"engagement_time": 0.02, "disengagement_time": 0.02, "locked_ripple": 0.02,
              "energy_account": 0.01, "load_at_rest": 0.05}
#: The load is at rest from this time on while the clutch is open (the paper's release ends at
#: 2.3 s; issue 28's criterion) [s].
REST_FROM_S = 2.6
#: The system's energy account (component.variable, sign): input work - clutch loss - the
#: hub's kinetic energy - the drivetrain's resistance and damper work - its kinetic and spring
#: energy; 0 for an energy-true coupling (the hub-load exchange T h conserves energy only
#: where the exchanged impulse and the hub's speed agree).
ENERGY_TERMS = (("clutch.W_in", 1.0), ("clutch.energy_dissipated", -1.0),
                ("clutch.hub_kinetic_energy", -1.0), ("drivetrain.W_res", -1.0),
                ("drivetrain.W_damp", -1.0), ("drivetrain.kinetic_energy", -1.0),
                ("drivetrain.spring_energy", -1.0))


def energy_account(series: dict[str, np.ndarray]) -> dict[str, float]:
    """The system's energy account (:data:`ENERGY_TERMS`) over a run's recorded series:
    its value at the end and its largest |value|, in J and relative to the input work at the
    end; NaN where a term was not recorded or a value is not finite (a run that diverged)."""
    missing = [name for name, _ in ENERGY_TERMS if name not in series]
    nan = math.nan
    unknown = {"input_work_J": nan, "account_end_J": nan, "account_max_abs_J": nan,
               "account_end_rel": nan, "account_max_abs_rel": nan, "missing": missing}
    if missing:
        return unknown
    account = sum(sign * np.asarray(series[name], dtype=float) for name, sign in ENERGY_TERMS)
    account = account[1:] if np.isnan(account[0]) else account  # fmpy.ssp: no t = 0 values
    if account.size == 0 or not np.isfinite(account).all():
        return unknown
    w_in = float(series["clutch.W_in"][-1])
    end, worst = float(account[-1]), float(np.max(np.abs(account)))
    return {"input_work_J": w_in, "account_end_J": end, "account_max_abs_J": worst,
            "account_end_rel": end / w_in if w_in else math.nan,
            "account_max_abs_rel": worst / w_in if w_in else math.nan, "missing": []}


def load_at_rest(times: np.ndarray, series: dict[str, np.ndarray],
                 t_from: float = REST_FROM_S) -> float:
    """The load's largest |speed| [rad/s] from ``t_from`` on (NaN: not recorded or the run
    ends before; inf where a value is not finite)."""
    if "drivetrain.omega" not in series:
        return math.nan
    mask = np.asarray(times) >= t_from
    if not mask.any():
        return math.nan
    w = np.abs(np.asarray(series["drivetrain.omega"], dtype=float)[mask])
    return float(np.max(w)) if np.isfinite(w).all() else math.inf


def energy_acceptance(times, series) -> tuple[dict, dict[str, bool]]:
    """(the energy account and the load's speed at rest, the two acceptance checks)."""
    account = energy_account(series)
    rest = load_at_rest(times, series)
    return ({"energy_account": account, "load_speed_at_rest_rad_s": rest},
            {"energy_account_within_1pct": bool(account["account_max_abs_rel"]
                                                <= ACCEPTANCE["energy_account"]),
             "load_at_rest": bool(rest <= ACCEPTANCE["load_at_rest"])})


def scenario_of(system: SystemDescription, params, t_end: float):
    """The Scenario of the system's pressure source (its bound trapezoid, or its table when
    ``profile_n`` > 0) at the clutch's bound operating point."""
    from wetclutch_core.cosim.driveline import paper_profile
    from wetclutch_core.scenarios import Scenario

    n = int(system.real("pressure", "profile_n", 0.0))
    if n > 0:
        from wetclutch_core.profiles import Profile, _onset_release

        times = [system.real("pressure", f"profile_t_{k}", 0.0) for k in range(1, n + 1)]
        pressures = [system.real("pressure", f"profile_p_{k}", 0.0) for k in range(1, n + 1)]
        onset, release = _onset_release(times, pressures)
        table = Profile(tuple(times), tuple(pressures), onset, release)
        return table.scenario(system.real("clutch", "omega_in", params.omega_in_nominal),
                              system.real("clutch", "T_oil", params.T_oil_nominal), t_end,
                              f"{system.path.name} pressure source (table of {n} knots)")
    profile = paper_profile()
    v = {name: system.real("pressure", name, profile[name]) for name in profile}
    times = np.array([0.0, v["t_onset"], v["t_full"], v["t_release"], v["t_off"]])
    pressures = np.array([0.0, 0.0, v["p_max"], v["p_max"], 0.0])
    return Scenario(omega_in=system.real("clutch", "omega_in", params.omega_in_nominal),
                    T_oil=system.real("clutch", "T_oil", params.T_oil_nominal), t_end=t_end,
                    pressure_times=times, pressure_values=pressures,
                    onset_time=v["t_onset"], release_time=v["t_release"],
                    label=f"{system.path.name} pressure source")


def as_simulation_result(run: CoupledRun, params, scenario):
    """A SimulationResult of the recorded series (for metrics.compute_metrics).

    slip = omega_in - the clutch's output-shaft speed (the hub when coupled); states hold that
    speed only (the plates' axial velocities are not FMU outputs), so ``settled`` is dropped.
    """
    from wetclutch_core.model import StateLayout
    from wetclutch_core.solver import SimulationResult

    names = ("p_control", "omega_in", "omega_out", "slip", "torque", "torque_friction",
             "torque_viscous", "U_gd", "U_gd_pairs", "energy_dissipated", "W_in")
    cols = {name: run.series[f"clutch.{name}"] for name in names}
    outputs = np.column_stack([cols[n] for n in names])
    layout = StateLayout(params.n_pairs)
    states = np.zeros((run.times.size, layout.size))
    states[:, layout.v] = np.nan  # not recorded: metrics read U_gd at the end of the run
    states[:, layout.omega_out] = cols["omega_out"]
    return SimulationResult(params, scenario, run.times, states, outputs, list(names),
                            dict(run.counters), run.wall_time_s)


#: metric (compute_metrics' key) -> the clutch FMU output that gives it at the run's end,
#: read at the FMU's own solver steps (wetclutch_core.fmu_metrics)
FMU_METRIC_OUTPUTS = {"engagement_time_s": "clutch.lockup_time",
                      "peak_torque_Nm": "clutch.peak_torque",
                      "lockup_overshoot_Nm": "clutch.lockup_overshoot"}
#: the ones whose -1 means "not yet" (FMI outputs cannot be NaN)
NOT_YET_MEANS_NAN = ("engagement_time_s", "lockup_overshoot_Nm")


def fmu_metric_outputs(run) -> dict[str, float]:
    """The metrics the clutch FMU computed itself (:data:`FMU_METRIC_OUTPUTS`), as recorded
    at the last communication point of ``run`` (a :class:`CoupledRun` or a third-party
    master's run: ``series`` by component.variable): those the FMU has and the master
    recorded (an older FMU has none); a lockup_time or lockup_overshoot of -1 (not locked,
    no release seen) is NaN, as compute_metrics says "not reached"."""
    found = {}
    for key, name in FMU_METRIC_OUTPUTS.items():
        values = run.series.get(name)
        if values is None or not len(values) or not math.isfinite(float(values[-1])):
            continue
        value = float(values[-1])
        if key in NOT_YET_MEANS_NAN and value < 0.0:
            value = math.nan
        found[key] = value
    return found


def lock_settle_time(system: SystemDescription) -> float:
    """LOCK_SETTLE_DECAY_TIMES x 2 I_load / c_shaft [s] (LOCK_SETTLE_S without a shaft)."""
    inertia = system.real("drivetrain", "I_load")
    damping = system.real("drivetrain", "c_shaft")
    if math.isfinite(inertia) and math.isfinite(damping) and damping > 0:
        return LOCK_SETTLE_DECAY_TIMES * 2.0 * inertia / damping
    return LOCK_SETTLE_S


def locked_ripple(run: CoupledRun, window: tuple[float, float]) -> float:
    """Peak-to-peak of the transmitted torque within the locked-phase window [N m]."""
    torque = run.series["clutch.torque"]
    mask = (run.times >= window[0]) & (run.times <= window[1])
    return float(np.ptp(torque[mask])) if mask.any() else math.nan


def _rel(a: float, b: float) -> float:
    return (a - b) / b if (math.isfinite(a) and math.isfinite(b) and b != 0) else math.nan


def compare(coupled: CoupledRun, mono: CoupledRun, system: SystemDescription) -> dict:
    """Metrics of both runs, their differences and the acceptance checks."""
    from wetclutch_core.metrics import compute_metrics
    from wetclutch_core.parameters import ParameterError, load_parameters

    try:
        params = load_parameters(system.parameter_set)
    except (ParameterError, OSError) as exc:
        raise CosimError(f"parameter set {system.parameter_set!r}: {exc}") from None
    t_end = float(coupled.times[-1])
    scenario = scenario_of(system, params, t_end)
    m_c = compute_metrics(as_simulation_result(coupled, params, scenario)).as_dict()
    m_m = compute_metrics(as_simulation_result(mono, params, scenario)).as_dict()
    from_fmu = {}
    for label, m, run in (("coupled", m_c, coupled), ("monolithic", m_m, mono)):
        m.pop("settled")  # needs the plates' velocities, not recorded (see as_simulation_result)
        read = fmu_metric_outputs(run)
        m.update(read)  # read at the FMU's own solver steps, not at the master's points
        from_fmu[label] = sorted(read)
    window = (m_m["engagement_time_s"] + lock_settle_time(system),
              min(scenario.release_time, t_end))
    T_r = float(params.T_r)
    m_c["locked_torque_peak_to_peak_Nm"] = locked_ripple(coupled, window)
    m_m["locked_torque_peak_to_peak_Nm"] = locked_ripple(mono, window)
    n = min(coupled.times.size, mono.times.size)
    speed_error = np.abs(coupled.shaft_speed[:n] - mono.shaft_speed[:n])
    diff = {
        "engagement_time_rel": _rel(m_c["engagement_time_s"], m_m["engagement_time_s"]),
        "disengagement_time_rel": _rel(m_c["disengagement_time_s"],
                                       m_m["disengagement_time_s"]),
        "gap_deviation_coefficient_rel": _rel(m_c["gap_deviation_coefficient"],
                                              m_m["gap_deviation_coefficient"]),
        "peak_torque_rel": _rel(m_c["peak_torque_Nm"], m_m["peak_torque_Nm"]),
        "energy_dissipated_rel": _rel(m_c["energy_dissipated_J"], m_m["energy_dissipated_J"]),
        "locked_torque_peak_to_peak_per_T_r": m_c["locked_torque_peak_to_peak_Nm"] / T_r,
        "max_shaft_speed_error_rad_s": float(np.max(speed_error)),
    }
    energy, energy_checks = energy_acceptance(coupled.times, coupled.series)
    diff.update(energy)
    acceptance = {
        "engagement_time_within_2pct": bool(abs(diff["engagement_time_rel"])
                                            <= ACCEPTANCE["engagement_time"]),
        "disengagement_time_within_2pct": bool(abs(diff["disengagement_time_rel"])
                                               <= ACCEPTANCE["disengagement_time"]),
        "locked_ripple_within_2pct_of_T_r": bool(diff["locked_torque_peak_to_peak_per_T_r"]
                                                 <= ACCEPTANCE["locked_ripple"]),
        **energy_checks,
    }
    return {"ssp": str(system.path), "parameter_set": system.parameter_set,
            "method": coupled.method, "step_s": coupled.step, "t_end_s": t_end,
            "locked_window_s": list(window), "T_r_Nm": T_r, "coupled": m_c, "monolithic": m_m,
            "metrics_from_fmu_outputs": from_fmu,
            "difference": diff, "acceptance": acceptance, "counters": coupled.counters,
            "wall_time_s": {"coupled": coupled.wall_time_s, "monolithic": mono.wall_time_s}}


def master_metrics(run, mono: CoupledRun, mono_report: dict, system: SystemDescription) -> dict:
    """Engagement time and locked ripple of a third-party master's run (a
    :class:`~wetclutch_core.cosim.masters.MasterRun`) against the monolithic run.

    Engagement: the clutch FMU's ``lockup_time`` at the run's end, read at its own solver
    steps (:func:`fmu_metric_outputs`), where the master recorded it; else the first
    recorded time after the pressure onset with |slip| <= 1 % of omega_in (MODEL.md 8, as
    :func:`wetclutch_core.metrics.compute_metrics`), which falls on the step grid."""
    from wetclutch_core.metrics import MetricDefinitions

    onset = system.real("pressure", "t_onset")
    w1 = system.real("clutch", "omega_in")
    slip = np.abs(run["clutch.slip"])
    fraction = MetricDefinitions().slip_fraction
    hits = np.nonzero((run.times > onset) & (slip <= fraction * w1))[0]
    t_e = float(run.times[hits[0]]) if hits.size else math.nan
    from_fmu = fmu_metric_outputs(run)
    t_e = from_fmu.get("engagement_time_s", t_e)
    t_e_mono = mono_report["monolithic"]["engagement_time_s"]
    window = mono_report["locked_window_s"]
    mask = (run.times >= window[0]) & (run.times <= window[1])
    ripple = float(np.ptp(run["clutch.torque"][mask])) if mask.any() else math.nan
    T_r = mono_report["T_r_Nm"]
    energy, energy_checks = energy_acceptance(run.times, run.series)
    return {"master": run.master, "step_s": run.step, "engagement_time_s": t_e,
            "metrics_from_fmu_outputs": sorted(from_fmu),
            "peak_torque_Nm": from_fmu.get("peak_torque_Nm", float(np.max(np.abs(
                run["clutch.torque"])))),
            "monolithic_engagement_time_s": t_e_mono,
            "engagement_time_rel": _rel(t_e, t_e_mono),
            "locked_torque_peak_to_peak_Nm": ripple,
            "locked_torque_peak_to_peak_per_T_r": ripple / T_r,
            "locked_torque_range_Nm": [float(np.min(run["clutch.torque"][mask])),
                                       float(np.max(run["clutch.torque"][mask]))]
            if mask.any() else [math.nan, math.nan],
            "parameters_read_back": run.parameters, **energy,
            "acceptance": {"engagement_time_within_2pct": bool(
                abs(_rel(t_e, t_e_mono)) <= ACCEPTANCE["engagement_time"]),
                "locked_ripple_within_2pct_of_T_r": bool(
                    ripple / T_r <= ACCEPTANCE["locked_ripple"]), **energy_checks}}
