"""The optimum in the SSP system in libcosim against the monolithic run (`optimize --ssp-check`).

The shipped ``WetClutchDrivetrain.ssp`` (pressure profile, clutch with its hub, compliant
driveline) is loaded by libcosim as any SSP user loads it (``CosimExecution.from_ssp_file``),
and the optimum's parameter set ``best_profile.ssv`` (written by ``optimize`` next to
``best_profile.toml``: the table as the pressure-profile FMU's knots ``profile_n``,
``profile_t_k``, ``profile_p_k``) is applied as initial values (:func:`apply_ssv`): the
pressure component itself drives the clutch with the optimum's table, nothing is overridden.
The clutch's ``omega_in`` and ``T_oil`` start at the report point.

The monolithic run is ``wetclutch simulate --profile best_profile.toml`` at the same point (the
kernel with its own rigid shaft of I_f = I_hub + I_load).  Two runs of the .ssp:

- ``rigid`` (the check, :data:`RIGID_STEP_S`): the same package with the drivetrain's shaft
  :data:`RIGID_FACTOR` times stiffer (its damping ratio kept: c x sqrt(factor)), the system the
  monolithic run models.  Its engagement time and heat must be within 1 % (``within_1pct``).
- ``shipped`` (reported): the package as shipped, compliant shaft (k = 5e3 N m/rad), at
  :data:`STEP_S`.  Its heat differs from the rigid model's by about 1 % whatever the step (the
  light hub turns and the shaft winds up while the load still sticks: less slip, less heat;
  docs/OPTIMIZE.md measures it at 1, 0.5 and 0.25 ms and against the shaft's stiffness): a
  difference of the system, not of the profile, so it is reported, not judged.

Compared: the engagement time (first communication point after the onset with |slip| <= 1 % of
w1, as cosim.compare.master_metrics), the energy dissipated up to the release (the definition
of ``energy_dissipated_J``), the peak torque and the lock-up overshoot over the plateau
T(release), each read from libcosim's series at the communication points.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

SSP = "WetClutchDrivetrain.ssp"
#: the shipped (compliant) package's run
STEP_S = 1e-3
#: the rigid-limit run: the shaft RIGID_FACTOR x stiffer (its torsional mode ~10x faster)
RIGID_FACTOR = 100.0
RIGID_STEP_S = 2.5e-4
TOLERANCE = 0.01
RECORDED = ("clutch.slip", "clutch.torque", "clutch.energy_dissipated", "clutch.p_control")
#: what must be within TOLERANCE of the monolithic run
CHECKED = ("engagement_time_s", "energy_dissipated_J")


def required_files() -> tuple[str, ...]:
    return (SSP,)


def package_problems(ssp: Path) -> list[str]:
    """Why the package cannot run a profile's .ssv (empty if it can): its pressure component's
    FMU has no table (a package built before the table knots)."""
    import zipfile

    from wetclutch_core.cosim.ssp_package import COMPONENT_FMUS, PRESSURE

    member = f"resources/{COMPONENT_FMUS[PRESSURE]}"
    try:
        with zipfile.ZipFile(ssp) as zf, zipfile.ZipFile(zf.open(member)) as fmu:
            description = fmu.read("modelDescription.xml").decode("utf-8")
    except (OSError, KeyError, zipfile.BadZipFile) as exc:
        return [f"{ssp.name}: cannot read {member} ({exc})"]
    if 'name="profile_n"' not in description:
        return [f"{ssp.name}: its pressure-profile FMU has no table (profile_n): a package built "
                "before the table knots; rebuild it with python build_fmu.py"]
    return []


def ssv_values(path: Path) -> dict[str, tuple[str, float | int]]:
    """``component.name`` -> (SSP type, value) of a system-level .ssv (schema-validated)."""
    from fmpy.ssp.ssd import read_ssv

    out = {}
    for p in read_ssv(str(path)).parameters:
        out[p.name] = (p.type, int(p.value) if p.type == "Integer" else float(p.value))
    return out


def apply_ssv(execution, values: dict[str, tuple[str, float | int]]) -> None:
    """Set each ``component.name`` of ``values`` as an initial value in a libcosim execution
    (what a libcosim user does with a parameter set outside the package).  Raises ValueError
    naming a component or variable the package does not have."""
    for name, (kind, value) in values.items():
        component, _, variable = name.partition(".")
        index = execution.slave_index_from_instance_name(component)
        if index is None or index < 0:
            raise ValueError(f"{name}: the package has no component {component!r}")
        vr = next((v.reference for v in execution.slave_variables(index)
                   if v.name.decode() == variable), None)
        if vr is None:
            raise ValueError(f"{name}: component {component!r} has no variable {variable!r}")
        if kind == "Integer":
            execution.integer_initial_value(index, vr, int(value))
        else:
            execution.real_initial_value(index, vr, float(value))


def rigid_driveline_values(factor: float = RIGID_FACTOR) -> dict[str, tuple[str, float]]:
    """The drivetrain's shaft ``factor`` x stiffer, its damping ratio kept (c x sqrt(factor))."""
    from wetclutch_core.cosim.driveline import DrivelineParameters

    d = DrivelineParameters()
    return {"drivetrain.k_shaft": ("Real", d.shaft_stiffness * factor),
            "drivetrain.c_shaft": ("Real", d.shaft_damping * math.sqrt(factor))}


def run_profile_in_libcosim(ssp: Path, ssv: Path, omega_in: float, T_oil: float,
                            t_end: float, step: float = STEP_S,
                            extra: dict[str, tuple[str, float | int]] | None = None
                            ) -> dict[str, np.ndarray]:
    """The series of :data:`RECORDED` (and ``time``) of the package in libcosim with the
    parameter set ``ssv`` (and ``extra`` values) applied; libcosim's own stepping, nothing
    overridden."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(step * 1e9)))
    n = int(round(t_end / step))
    values = dict(ssv_values(Path(ssv)), **(extra or {}))
    values["clutch.omega_in"] = ("Real", float(omega_in))
    values["clutch.T_oil"] = ("Real", float(T_oil))
    apply_ssv(execution, values)

    def ref(name: str) -> tuple[int, int]:
        component, variable = name.split(".", 1)
        index = execution.slave_index_from_instance_name(component)
        vr = next(v.reference for v in execution.slave_variables(index)
                  if v.name.decode() == variable)
        return index, vr

    observer = CosimObserver.create_time_series(buffer_size=n + 2)
    execution.add_observer(observer)
    refs = {name: ref(name) for name in RECORDED}
    for name in RECORDED:
        observer.start_time_series(*refs[name], CosimVariableType.REAL)
    if not execution.simulate_until(target_time=int(round(n * step * 1e9))):
        raise RuntimeError(f"libcosim stopped before t = {t_end:g} s")
    series = {}
    times = None
    for name in RECORDED:
        index, vr = refs[name]
        t_ns, _, values_ = observer.time_series_real_samples(index, vr, 0, n + 1)
        t_last, _, last = observer.time_series_real_samples(index, vr, n, 1)
        series[name] = np.asarray(list(values_) + list(last), float)
        times = np.asarray(list(t_ns) + list(t_last), float) * 1e-9
    series["time"] = times
    observer = None  # free the execution (FMUs, threads) with its last reference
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


def _compare(cosim: dict, mono: dict) -> dict:
    return {k: (cosim[k] / mono[k] - 1.0) if mono.get(k) else math.nan for k in cosim}


def check_profile(profile, point: dict, params, fmu_dir: Path, t_end: float,
                  ssv: Path | None = None) -> dict:
    """A profile at an operating point: libcosim's runs of the .ssp with the profile's .ssv
    (``ssv``; else one written to a temporary file) against the monolithic run."""
    import tempfile

    from wetclutch_core.profiles import write_profile_ssv
    from wetclutch_core.studies.optimize.report import point_scenario, simulate_summary

    scenario = point_scenario(profile, point, params, t_end)
    _, mono = simulate_summary(profile, point, params, t_end)
    ssp = Path(fmu_dir) / SSP
    with tempfile.TemporaryDirectory(prefix="wetclutch_ssp_check_") as tmp:
        if ssv is None:
            ssv = Path(tmp) / "profile.ssv"
            write_profile_ssv(profile, ssv)
        runs = {}
        for label, step, extra in (("rigid", RIGID_STEP_S, rigid_driveline_values()),
                                   ("shipped", STEP_S, None)):
            series = run_profile_in_libcosim(ssp, Path(ssv), scenario.omega_in, scenario.T_oil,
                                             t_end, step, extra)
            cosim = series_metrics(series, scenario.omega_in, profile.onset_time,
                                   profile.release_time)
            runs[label] = {"step_s": step, "libcosim": cosim,
                           "difference_rel": _compare(cosim, mono)}
    runs["rigid"]["driveline"] = {k: v for k, (_, v) in rigid_driveline_values().items()}
    rel = runs["rigid"]["difference_rel"]
    return {"ssp": str(ssp), "ssv": str(ssv), "point": dict(point),
            "tolerance_rel": TOLERANCE, "step_s": RIGID_STEP_S,
            "libcosim": runs["rigid"]["libcosim"], "difference_rel": rel,
            "monolithic": {k: mono[k] for k in runs["rigid"]["libcosim"]},
            "rigid": runs["rigid"], "shipped": runs["shipped"],
            "checked": list(CHECKED),
            "within_1pct": bool(all(abs(rel[k]) <= TOLERANCE for k in CHECKED))}


def ssp_check(res, params, fmu_dir: Path, out: Path | None = None) -> dict:
    """The optimum in libcosim vs the monolithic run, at the report point (the point where the
    optimum's objective is worst), with the .ssv ``optimize`` wrote in ``out``."""
    from wetclutch_core.studies.optimize.report import BEST_SSV

    problem = res.problem
    best = res.best
    if best is None:
        return {"within_1pct": False, "error": "no feasible optimum to check"}
    values = [r.get(problem.objectives[0], math.nan) for r in best.rows]
    worst = int(np.nanargmax(values)) if any(map(math.isfinite, values)) else 0
    ssv = Path(out) / BEST_SSV if out is not None and (Path(out) / BEST_SSV).is_file() else None
    return check_profile(best.profile(problem.kind), problem.points[worst], params, fmu_dir,
                         res.t_end, ssv)
