"""The shipped .ssp run by third-party masters: libcosim (libcosimpy), ecos (ecospy), fmpy.ssp.

Each runner loads the package as the master's own SSP reader does (no help from this project:
no hand-set parameters, no extra connections), steps it at a fixed communication step and
returns the communication-point series of :data:`RECORDED` plus the parameter values it read
back (proof that the ParameterBindings were applied).  What each master needs:

- libcosim: ``CosimExecution.from_ssp_file(path, step)``; the first ParameterBinding of each
  component is the default parameter set and is applied at initialisation.
- ecos: ``EcosSimulation(step, ssp_path=...)`` then ``init(parameter_set=NAME)``: ecos groups the
  components' bindings by the ParameterSet's ``name`` and applies only the one named;
  ``init()`` without a name applies none (ecos ``simulation.cpp``: a set is applied only when
  one is named).  ecospy 0.7 links ``libtbb.so.12`` without shipping it (pip ``tbb`` provides
  it; loaded here).
- fmpy.ssp (``simulate_ssp``): applies no binding by itself; it takes one ParameterSet whose
  names carry the component prefix (``resources/<set>.ssv``); it starts every connector at 0
  and records every step (memory ~ steps x connectors).  Its defaults are a 1 s run at
  10 ms steps: pass ``stop_time`` and ``step_size``.
A master that applies no binding runs the FMUs at their start values; the package's FMUs
start at the bound set's values (build_fmu.build_system_clutch_fmu, checked by
ssp_package.validate_ssp), so ``parameter_set=None`` runs the same coupled system.
All three are Jacobi masters (every FMU steps from t_n with the others' outputs at t_n).
"""

from __future__ import annotations

import ctypes
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: Variables recorded at every communication point (component.variable).
RECORDED = ("pressure.p_control", "clutch.torque", "clutch.omega_out", "clutch.slip",
            "drivetrain.torque", "drivetrain.omega",
            # the energy account (compare.ENERGY_TERMS; connectors of the ssd for fmpy.ssp)
            "clutch.W_in", "clutch.energy_dissipated", "clutch.hub_kinetic_energy",
            "drivetrain.W_res", "drivetrain.W_damp", "drivetrain.kinetic_energy",
            "drivetrain.spring_energy",
            # the metrics the clutch reads at its own solver steps (docs/FMU.md, "Metric
            # outputs"; connectors of the ssd for fmpy.ssp)
            "clutch.lockup_time", "clutch.peak_torque", "clutch.lockup_overshoot")
#: Parameter values read back after the run (bound by the .ssv, different from the FMUs'
#: start values only where the coupled system needs it: the hub inertia).
CHECKED_PARAMETERS = ("clutch.I_f", "drivetrain.k_shaft", "drivetrain.I_load")
MASTERS = ("libcosim", "ecos", "fmpy.ssp")
#: Masters that apply only the parameter set the ssd binds: libcosim its first binding, ecos
#: ``init(parameter_set=...)`` among the bound ones (another name gives the bound set's values
#: without a message, measured).  fmpy.ssp takes any set's prefixed .ssv.
BOUND_SET_ONLY = ("libcosim", "ecos")


@dataclass
class MasterRun:
    """Series at the communication points t_0..t_n of a third-party master."""

    master: str
    step: float
    times: np.ndarray
    series: dict[str, np.ndarray]
    parameters: dict[str, float]
    #: wall time of the stepping after the first communication step (loading, instantiation
    #: and the first step excluded) [s]
    wall_time_s: float = float("nan")
    #: wall time of the first communication step: the master's initialisation of the system
    #: (start values, parameter bindings, initial-value iterations) and that step [s]
    first_step_time_s: float = float("nan")

    def __getitem__(self, name: str) -> np.ndarray:
        return self.series[name]


def load_tbb() -> None:
    """Make ``libtbb.so.12`` (pip ``tbb``, in the environment's lib/) visible to ecospy."""
    for folder in (Path(sys.prefix) / "lib", Path(sys.base_prefix) / "lib"):
        candidate = folder / "libtbb.so.12"
        if candidate.is_file():
            ctypes.CDLL(str(candidate), mode=ctypes.RTLD_GLOBAL)
            return


def libcosim_stepping_floor(ssp: Path, step: float, t_end: float, instances: int = 3) -> float:
    """Wall time [s] of libcosim stepping ``instances`` copies of the package's pressure
    profile FMU (a source whose doStep is compiled: next to nothing) to ``t_end`` at
    ``step``, stepping only (after the first step, as :func:`run_libcosim`): the master's own
    cost per communication step, the floor under any system of that many FMUs."""
    import tempfile
    import zipfile

    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    with tempfile.TemporaryDirectory(prefix="wetclutch-floor-") as tmp:
        with zipfile.ZipFile(ssp) as zf:
            name = next(n for n in zf.namelist() if n.endswith("pressure_profile.fmu"))
            fmu = Path(zf.extract(name, tmp))
        execution = CosimExecution.from_step_size(step_size=int(round(step * 1e9)))
        for k in range(instances):
            execution.add_local_slave(CosimLocalSlave(fmu_path=str(fmu),
                                                      instance_name=f"source{k}"))
        n = int(round(t_end / step))
        wall, _ = _timed_libcosim_run(execution, n, step)
        del execution
    return wall


def _timed_libcosim_run(execution, n: int, step: float) -> tuple[float, float]:
    """Run a libcosim execution to step ``n``: (wall time of steps 2..n, of the first step).

    libcosim initialises the system inside its first step (the FMUs' start values and
    parameter bindings, initial-value iterations): that is start-up, not stepping, so the
    first step is timed apart."""
    wall0 = time.perf_counter()
    ok = execution.step(1)
    wall1 = time.perf_counter()
    if ok and n > 1:
        ok = execution.simulate_until(int(round(n * step * 1e9)))  # libcosimpy times are ns
    wall2 = time.perf_counter()
    if not ok:
        reached = execution.status().current_time * 1e-9
        raise RuntimeError(f"libcosim stopped at t = {reached:g} s of {n * step:g} s")
    return wall2 - wall1, wall1 - wall0


def run_libcosim(ssp: Path, step: float, t_end: float) -> MasterRun:
    """libcosim's fixed-step (Jacobi) algorithm on the package."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)

    execution = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(step * 1e9)))  # ns
    n = int(round(t_end / step))
    series_obs = CosimObserver.create_time_series(buffer_size=n + 2)
    last = CosimObserver.create_last_value()
    execution.add_observer(series_obs)
    execution.add_observer(last)
    refs = {}
    for name in RECORDED + CHECKED_PARAMETERS:
        component, variable = name.split(".", 1)
        index = execution.slave_index_from_instance_name(component)
        vr = next(v.reference for v in execution.slave_variables(index)
                  if v.name.decode() == variable)
        refs[name] = (index, vr)
        if name in RECORDED:
            series_obs.start_time_series(index, vr, CosimVariableType.REAL)
    wall, first_step = _timed_libcosim_run(execution, n, step)
    series, times = {}, None
    for name in RECORDED:
        index, vr = refs[name]
        # libcosimpy 0.0.6 trims a read by the count of step numbers equal to 0, which
        # drops one sample of a read that starts at step 0: read the last sample apart
        t_ns, _, values = series_obs.time_series_real_samples(index, vr, 0, n + 1)
        t_last, _, last_value = series_obs.time_series_real_samples(index, vr, n, 1)
        series[name] = np.asarray(list(values) + list(last_value), dtype=float)
        times = np.asarray(list(t_ns) + list(t_last), dtype=float) * 1e-9
    parameters = {name: float(last.last_real_values(*refs[name][:1], [refs[name][1]])[0])
                  for name in CHECKED_PARAMETERS}
    del series_obs, last, execution  # free the execution (its FMUs and worker threads) now
    return MasterRun("libcosim", step, times, series, parameters, wall, first_step)


def run_ecos(ssp: Path, step: float, t_end: float, parameter_set: str | None) -> MasterRun:
    """ecos's fixed-step (Jacobi) simulation of the package with ``parameter_set`` applied
    (None: ``init()`` with its default arguments, no binding applied)."""
    load_tbb()
    from ecospy import EcosSimulation

    sim = EcosSimulation(step_size=step, ssp_path=str(ssp))
    try:
        if parameter_set is None:
            sim.init()
        else:
            sim.init(parameter_set=parameter_set)
        n = int(round(t_end / step))
        data = np.empty((n + 1, len(RECORDED)))
        data[0] = [sim.get_real(name.replace(".", "::", 1)) for name in RECORDED]
        wall0 = time.perf_counter()
        for k in range(n):
            sim.step()
            data[k + 1] = [sim.get_real(name.replace(".", "::", 1)) for name in RECORDED]
        wall = time.perf_counter() - wall0
        parameters = {name: float(sim.get_real(name.replace(".", "::", 1)))
                      for name in CHECKED_PARAMETERS}
        sim.terminate()
    finally:
        sim.free()
    return MasterRun("ecos", step, np.arange(n + 1) * step,
                     {name: data[:, i] for i, name in enumerate(RECORDED)}, parameters, wall)


def run_fmpy_ssp(ssp: Path, step: float, t_end: float, parameter_set: str | None) -> MasterRun:
    """fmpy.ssp's ``simulate_ssp`` (Jacobi) with the prefixed ``resources/<set>.ssv`` (None:
    no ``parameter_set``, as ``simulate_ssp(path, stop_time=..., step_size=...)``)."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssv

    pset = None if parameter_set is None else read_ssv(
        str(ssp), resource=f"resources/{parameter_set}.ssv")
    result = simulate_ssp(str(ssp), stop_time=t_end - 0.5 * step, step_size=step,
                          parameter_set=pset)
    # simulate_ssp records the outputs after each step against the step's *start* time
    times = np.concatenate([[0.0], result["time"] + step])
    series = {}
    for name in RECORDED:
        values = result[name]
        series[name] = np.concatenate([[np.nan], values])
    if pset is None:  # what the FMUs started with: their start values
        values = _start_values(ssp)
    else:
        values = {p.name: float(p.value) for p in pset.parameters if p.type == "Real"}
    return MasterRun("fmpy.ssp", step, times, series,
                     {name: values[name] for name in CHECKED_PARAMETERS if name in values})


def _start_values(ssp: Path) -> dict[str, float]:
    """component.variable -> the start value of the :data:`CHECKED_PARAMETERS` in the
    package's FMUs (fmpy.ssp reads nothing back: without a parameter set it runs these)."""
    import tempfile
    import zipfile

    from fmpy import read_model_description

    from wetclutch_core.cosim.ssp_package import COMPONENT_FMUS

    found = {}
    with zipfile.ZipFile(ssp) as zf, tempfile.TemporaryDirectory(prefix="wetclutch_md_") as tmp:
        for component, fmu in COMPONENT_FMUS.items():
            path = Path(tmp) / fmu
            path.write_bytes(zf.read(f"resources/{fmu}"))
            for v in read_model_description(str(path), validate=False).modelVariables:
                name = f"{component}.{v.name}"
                if name in CHECKED_PARAMETERS and v.start is not None:
                    found[name] = float(v.start)
    return found
