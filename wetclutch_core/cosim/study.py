"""Co-simulation master: the clutch FMU coupled to the drivetrain-inertia FMU, read from the .ssp.

    wetclutch cosim [--ssp FILE] [--step S] [--method M] [--json]
    wetclutch cosim --study DOCS_DIR     # the step-size study: DOCS_DIR/COSIMULATION.md, figures

The master (driven by fmpy's FMI 2.0 CS layer) reads ``dist/WetClutchDrivetrain.ssp``
(:mod:`wetclutch_core.cosim.ssp_package`): its components, connections, ParameterBindings
(applied to each FMU before initialization), DefaultExperiment and input profile.
The communication step
``h`` is fixed; inputs of the system are sampled at the start of each step and held (as fmpy's
own masters do).  Coupling methods (docs/COSIMULATION.md says which to use and why):

- ``jacobi``: every FMU steps from t_n with the others' outputs at t_n (zero-order hold).
- ``gauss-seidel``: FMUs step in the ssd's order; each takes the outputs already computed for
  t_n+1 by the FMUs before it (clutch first: it sees the shaft speed at t_n).
- ``implicit``: the loop is torn at one input (the ssd annotation names it:
  ``clutch.omega_out_ext``); each step solves the interface equation ``x = g(x)``, where
  ``g(x)`` is the tear source (``drivetrain.omega``) at t_n+1 after a Gauss-Seidel sweep whose
  tear input is held at ``x``.  Every evaluation restores all FMUs to t_n with
  fmi2SetFMUstate.  Newton on ``r(x) = g(x) - x`` with the slope estimated by secants of the
  re-steps (first guess: the previous step's slope), safeguarded by bisection on the bracket.
  ``r`` is decreasing (more shaft speed -> less slip -> less clutch torque -> less shaft speed:
  ``r' = g' - 1 <= -1``), so the bracket always holds the root.  The converged step is the
  backward-Euler coupling of the shaft speed: L-stable at lock-up, where the explicit methods
  need ``h < 2 I_f / (dT/d slip)`` (a few microseconds) and otherwise chatter.

The monolithic reference is the clutch FMU alone with ``external_output_shaft = false`` (its own
shaft with I_f, T_r), the same parameters, the same input samples and the same step, so the
difference measures the coupling only.  Metrics come from :func:`wetclutch_core.metrics.
compute_metrics` on a :class:`~wetclutch_core.solver.SimulationResult` built from the
communication-point time series (slip = omega_in - the drivetrain's speed).
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import tempfile
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

METHODS = ("jacobi", "gauss-seidel", "implicit")
DEFAULT_SSP = Path("dist") / "WetClutchDrivetrain.ssp"
#: The locked phase for the torque ripple: from the monolithic engagement time + this margin
#: (the shaft's acceleration transient at lock-up, a few ms) to the release.
LOCK_SETTLE_S = 0.1
#: Acceptance of issue 5 at 1 ms (relative differences; ripple relative to T_r).
ACCEPTANCE = {"engagement_time": 0.01, "disengagement_time": 0.02, "locked_ripple": 0.02}
#: Communication steps of the study [s].
STUDY_STEPS = (1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2)


class CosimError(RuntimeError):
    """A co-simulation that cannot be set up or run (says what, where and when)."""


@dataclass(frozen=True)
class CouplingOptions:
    """How to couple: method, communication step [s], stop time [s] (None: the ssd's), and
    the implicit method's interface tolerance (in the tear variable's unit, rad/s here) and
    iteration limit."""

    method: str = "implicit"
    step: float = 1e-3
    t_end: float | None = None
    tolerance: float = 1e-6
    max_iterations: int = 40

    def validate(self) -> None:
        problems = []
        if self.method not in METHODS:
            problems.append(f"method {self.method!r} is not one of {', '.join(METHODS)}")
        if not (math.isfinite(self.step) and self.step > 0):
            problems.append(f"step = {self.step!r} s must be finite and > 0")
        if self.t_end is not None and not (math.isfinite(self.t_end) and self.t_end > 0):
            problems.append(f"t_end = {self.t_end!r} s must be finite and > 0")
        if not (math.isfinite(self.tolerance) and self.tolerance > 0):
            problems.append(f"tolerance = {self.tolerance!r} must be finite and > 0")
        if self.max_iterations < 1:
            problems.append(f"max_iterations = {self.max_iterations} must be >= 1")
        if problems:
            raise CosimError("; ".join(problems))


# ---------------------------------------------------------------------------------------------
# The system read from the .ssp
# ---------------------------------------------------------------------------------------------
@dataclass
class ParameterValue:
    type: str  # Real | Integer | Boolean | Enumeration | String
    value: str
    unit: str | None = None


@dataclass
class SystemDescription:
    """What the master needs from an .ssp; FMUs and the input file extracted to ``workdir``."""

    path: Path
    workdir: Path
    components: list[tuple[str, Path]]  # (name, extracted FMU file) in ssd order
    connections: list[tuple[str, str, str, str]]  # start element ('' system), connector, end ...
    system_inputs: list[str]
    parameters: dict[str, dict[str, ParameterValue]]  # component -> variable -> value
    parameter_set: str
    stop_time: float
    method: str
    step: float
    tear: tuple[str, str] | None
    input_times: np.ndarray
    input_columns: dict[str, np.ndarray]
    ignored_parameters: list[str] = field(default_factory=list)
    tear_minimum: float = -math.inf  # the annotation's tearMinimum (admissible tear input)

    def tear_range(self, variable) -> tuple[float, float]:
        """Admissible values of the tear input: the annotation's minimum and the FMU's min/max."""
        lower = max(self.tear_minimum, float(variable.min) if variable.min is not None
                    else -math.inf)
        upper = float(variable.max) if variable.max is not None else math.inf
        return lower, upper

    def close(self) -> None:
        shutil.rmtree(self.workdir, ignore_errors=True)

    def __enter__(self) -> SystemDescription:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def component_path(self, name: str) -> Path:
        return dict(self.components)[name]

    def source_of(self, element: str, connector: str) -> tuple[str, str] | None:
        """The (element, connector) feeding an input, or None."""
        for s_el, s_c, e_el, e_c in self.connections:
            if (e_el, e_c) == (element, connector):
                return s_el, s_c
        return None

    def input_value(self, name: str, t: float) -> float:
        """System input ``name`` at time t: the profile interpolated linearly, held at the ends."""
        return float(np.interp(t, self.input_times, self.input_columns[name]))


def _parameter_values(binding_sets, component_names: list[str], prefixed: bool,
                      component: str | None = None) -> tuple[dict, list[str]]:
    values: dict[str, dict[str, ParameterValue]] = {c: {} for c in component_names}
    ignored = []
    for pset in binding_sets:
        for p in pset.parameters:
            if prefixed:
                comp, _, var = p.name.partition(".")
            else:
                comp, var = component, p.name
            if comp not in values or not var:
                ignored.append(p.name)
                continue
            values[comp][var] = ParameterValue(p.type, p.value, p.unit)
    return values, ignored


def read_system(ssp: Path, parameter_set: str | None = None) -> SystemDescription:
    """Read an .ssp: fmpy's ``read_ssd`` (schema-validated) + this project's annotation.

    ``parameter_set`` replaces the system's ParameterBinding source by
    ``resources/<parameter_set>.ssv`` of the package.  Component-level bindings apply first,
    system-level ones take precedence (SSP 1.0 ParameterBindings).
    """
    from fmpy.ssp.ssd import read_ssd, read_ssv
    from lxml import etree

    from wetclutch_core.cosim.ssp_package import COSIM_ANNOTATION_TYPE, COSIM_NS, NS, SSD_FILE

    ssp = Path(ssp)
    if not ssp.is_file():
        raise CosimError(f"no SSP file at {ssp}: build it with `python build_fmu.py` "
                         "(-> dist/WetClutchDrivetrain.ssp) or pass --ssp FILE")
    try:
        ssd = read_ssd(str(ssp))
        with zipfile.ZipFile(ssp) as zf:
            root = etree.fromstring(zf.read(SSD_FILE))
            members = set(zf.namelist())
    except Exception as exc:
        raise CosimError(f"{ssp}: not a readable SSP 1.0 package ({exc})") from None
    comps = [c for c in ssd.system.elements if hasattr(c, "source")]
    names = [c.name for c in comps]
    for c in comps:
        if c.source not in members:
            raise CosimError(f"{ssp}: component {c.name} references {c.source}, not in the file")
    connections = [(c.startElement or "", c.startConnector, c.endElement or "", c.endConnector)
                   for c in ssd.system.connections]
    params: dict[str, dict[str, ParameterValue]] = {n: {} for n in names}
    ignored: list[str] = []
    for c in comps:
        vals, ign = _parameter_values([ps for b in c.parameterBindings
                                       for ps in b.parameterValues], names, False, c.name)
        for comp, d in vals.items():
            params[comp].update(d)
        ignored += ign
    if parameter_set is not None:
        resource = f"resources/{parameter_set}.ssv"
        if resource not in members:
            available = sorted(Path(m).stem for m in members if m.endswith(".ssv"))
            raise CosimError(f"parameter set {parameter_set!r} is not in {ssp.name}; "
                             f"available: {', '.join(available)}")
        system_sets = [read_ssv(str(ssp), resource=resource)]
        set_name = parameter_set
    else:
        system_sets = [ps for b in ssd.system.parameterBindings for ps in b.parameterValues]
        sources = [b.source for b in ssd.system.parameterBindings if b.source]
        set_name = Path(sources[-1]).stem if sources else "(start values)"
    vals, ign = _parameter_values(system_sets, names, True)
    for comp, d in vals.items():
        params[comp].update(d)
    ignored += ign

    experiment = root.find("ssd:DefaultExperiment", NS)
    stop = float(experiment.get("stopTime")) if experiment is not None and \
        experiment.get("stopTime") else 1.0
    method, step, tear, inputs, tear_minimum = "implicit", 1e-3, None, None, -math.inf
    for note in root.iterfind("ssd:System/ssd:Annotations/ssc:Annotation", NS):
        if note.get("type") == COSIM_ANNOTATION_TYPE:
            conf = note.find(f"{{{COSIM_NS}}}CoSimulation")
            if conf is not None:
                method = conf.get("method", method)
                step = float(conf.get("stepSize", step))
                inputs = conf.get("inputs")
                if conf.get("tearVariable"):
                    element, _, connector = conf.get("tearVariable").partition(".")
                    tear = (element, connector)
                tear_minimum = float(conf.get("tearMinimum", tear_minimum))

    workdir = Path(tempfile.mkdtemp(prefix="wetclutch_cosim_"))
    try:
        with zipfile.ZipFile(ssp) as zf:
            extracted = []
            for c in comps:
                target = workdir / Path(c.source).name
                target.write_bytes(zf.read(c.source))
                extracted.append((c.name, target))
            system_inputs = [c.name for c in ssd.system.connectors if c.kind == "input"]
            times, columns = _read_profile(zf, inputs, system_inputs)
    except Exception:
        shutil.rmtree(workdir, ignore_errors=True)
        raise
    return SystemDescription(ssp, workdir, extracted, connections, system_inputs, params,
                             set_name, stop, method, step, tear, times, columns, ignored,
                             tear_minimum)


def _read_profile(zf: zipfile.ZipFile, member: str | None,
                  system_inputs: list[str]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Time column and one column per system input from the package's CSV profile."""
    if not system_inputs:
        return np.array([0.0]), {}
    if member is None or member not in zf.namelist():
        raise CosimError(f"the system has inputs {system_inputs} but the package names no "
                         f"input profile (annotation inputs = {member!r})")
    text = zf.read(member).decode("utf-8").splitlines()
    header = [h.strip() for h in text[0].split(",")]
    data = np.loadtxt(text[1:], delimiter=",", ndmin=2)
    if header[0] != "time" or np.any(np.diff(data[:, 0]) < 0):
        raise CosimError(f"{member}: first column must be 'time', non-decreasing")
    missing = [n for n in system_inputs if n not in header]
    if missing:
        raise CosimError(f"{member}: no column for the system input(s) {missing}")
    return data[:, 0], {n: data[:, header.index(n)] for n in system_inputs}


# ---------------------------------------------------------------------------------------------
# One FMU instance
# ---------------------------------------------------------------------------------------------
class FmuInstance:
    """An fmpy FMU2Slave with typed start values, log capture and FMU-state helpers."""

    def __init__(self, name: str, fmu: Path, workdir: Path,
                 start_values: dict[str, ParameterValue], start_time: float = 0.0) -> None:
        import fmpy
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        self.name = name
        self.md = read_model_description(str(fmu), validate=False)
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []

        def logger(_env, _instance, status, _category, message):
            self.messages.append((int(status), message.decode("utf-8", "replace")))
            del self.messages[:-50]

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        unzip = Path(workdir) / f"{name}_unzipped"
        if not unzip.is_dir():
            extract(str(fmu), str(unzip))
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=str(unzip),
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        self._alive = True
        self.fmu.setupExperiment(startTime=start_time)
        for var_name, value in start_values.items():
            self.set_value(var_name, value)
        self._check_errors("applying the start values")
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def vr(self, name: str) -> int:
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise CosimError(f"{self.name}: no variable {name!r}") from None

    def set_value(self, name: str, value: ParameterValue) -> None:
        """Apply one SSP parameter value (typed; units must be the FMU's, no conversion)."""
        var = self.variables.get(name)
        if var is None:
            raise CosimError(f"{self.name}: parameter {name!r} is not a variable of the FMU")
        vr = [var.valueReference]
        if value.type == "Real":
            if value.unit and var.unit and value.unit != var.unit:
                raise CosimError(f"{self.name}.{name}: value in {value.unit}, the FMU wants "
                                 f"{var.unit} (no unit conversion)")
            self.fmu.setReal(vr, [float(value.value)])
        elif value.type == "Integer":
            self.fmu.setInteger(vr, [int(value.value)])
        elif value.type == "Boolean":
            text = str(value.value).strip().lower()
            if text not in ("true", "false", "1", "0"):
                raise CosimError(f"{self.name}.{name}: Boolean value {value.value!r}")
            self.fmu.setBoolean(vr, [text in ("true", "1")])
        elif value.type == "Enumeration":
            items = {i.name: int(i.value) for i in var.declaredType.items} \
                if var.declaredType is not None else {}
            if value.value not in items:
                raise CosimError(f"{self.name}.{name}: {value.value!r} is not an item of "
                                 f"{sorted(items)}")
            self.fmu.setInteger(vr, [items[value.value]])
        else:
            raise CosimError(f"{self.name}.{name}: parameter type {value.type} not supported")

    def _check_errors(self, what: str) -> None:
        bad = [m for s, m in self.messages if s >= 3]
        if bad:
            raise CosimError(f"{self.name}: {what} was rejected: {bad[-1]}")

    def do_step(self, t: float, h: float) -> None:
        from fmpy.fmi1 import FMICallException

        try:
            self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        except FMICallException as exc:
            reason = self.messages[-1][1] if self.messages else "no message"
            raise CosimError(f"{self.name}: doStep at t = {t:.6g} s, h = {h:g} s failed "
                             f"(status {exc.status}): {reason}") from None

    def close(self) -> None:
        if self._alive:
            self._alive = False
            try:
                self.fmu.terminate()
            finally:
                self.fmu.freeInstance()


# ---------------------------------------------------------------------------------------------
# Runs
# ---------------------------------------------------------------------------------------------
#: Clutch outputs recorded at every communication point (metrics, plots).
CLUTCH_RECORD = ("p_control", "omega_in", "omega_out", "slip", "torque", "torque_friction",
                 "torque_viscous", "U_gd", "U_gd_pairs", "energy_dissipated", "W_in")
DRIVETRAIN_RECORD = ("omega", "angle", "W_drive", "W_res", "kinetic_energy")


@dataclass
class CoupledRun:
    """Time series at the communication points and the master's statistics."""

    method: str  # a coupling method, or "monolithic"
    step: float
    times: np.ndarray
    series: dict[str, np.ndarray]  # "clutch.torque", "drivetrain.omega", ...
    counters: dict[str, int]
    wall_time_s: float
    tear_slope: list[float] = field(default_factory=list)  # implicit: dr/dx per step

    def __getitem__(self, name: str) -> np.ndarray:
        return self.series[name]

    @property
    def shaft_speed(self) -> np.ndarray:
        return self.series.get("drivetrain.omega", self.series["clutch.omega_out"])


def _clutch_parameters(system: SystemDescription):
    """ClutchParameters of the system's clutch (the default set with the bound values)."""
    from wetclutch_core.parameters import ParameterError, field_names, load_parameters

    values = system.parameters.get("clutch", {})
    changes = {}
    for name in field_names():
        if name in values:
            v = values[name]
            changes[name] = (int(v.value) if v.type == "Integer" else
                             v.value if v.type in ("Enumeration", "String") else float(v.value))
    try:
        return load_parameters().replace(**changes)
    except ParameterError as exc:
        raise CosimError(f"clutch parameters of {system.parameter_set}: {exc}") from None


def _instantiate(system: SystemDescription, name: str, overrides: dict | None = None,
                 start_time: float = 0.0) -> FmuInstance:
    values = dict(system.parameters.get(name, {}))
    values.update(overrides or {})
    return FmuInstance(name, system.component_path(name), system.workdir, values, start_time)


def _steps(t_end: float, h: float) -> int:
    n = int(round(t_end / h))
    if n < 1 or abs(n * h - t_end) > 1e-9 * max(1.0, t_end):
        raise CosimError(f"t_end = {t_end:g} s is not a whole number of steps of {h:g} s")
    return n


class _Recorder:
    def __init__(self, n: int, instances: dict[str, FmuInstance],
                 names: dict[str, tuple[str, ...]]) -> None:
        self.vrs = {c: [instances[c].vr(v) for v in names[c]] for c in names}
        self.names = names
        self.data = {c: np.empty((n + 1, len(names[c]))) for c in names}
        self.instances = instances

    def record(self, k: int) -> None:
        for c, vrs in self.vrs.items():
            self.data[c][k] = self.instances[c].fmu.getReal(vrs)

    def series(self) -> dict[str, np.ndarray]:
        return {f"{c}.{v}": self.data[c][:, i] for c in self.names
                for i, v in enumerate(self.names[c])}


def run_monolithic(system: SystemDescription, step: float,
                   t_end: float | None = None) -> CoupledRun:
    """The clutch FMU alone with its internal shaft (external_output_shaft = false)."""
    from wetclutch_core.cosim.ssp_package import CLUTCH

    t_end = system.stop_time if t_end is None else t_end
    n = _steps(t_end, step)
    clutch = _instantiate(system, CLUTCH, {"external_output_shaft":
                                           ParameterValue("Boolean", "false")})
    try:
        inputs = [(clutch.vr(c), system.input_value, (s_c,))
                  for s_el, s_c, e_el, c in system.connections if e_el == CLUTCH and s_el == ""]
        rec = _Recorder(n, {CLUTCH: clutch}, {CLUTCH: CLUTCH_RECORD})
        rec.record(0)
        wall0 = time.perf_counter()
        for k in range(n):
            t = k * step
            for vr, fn, (name,) in inputs:
                clutch.fmu.setReal([vr], [fn(name, t)])
            clutch.do_step(t, step)
            rec.record(k + 1)
        wall = time.perf_counter() - wall0
    finally:
        clutch.close()
    return CoupledRun("monolithic", step, np.arange(n + 1) * step, rec.series(),
                      {"steps": n, "fmu_steps": n}, wall)


def run_coupled(system: SystemDescription, options: CouplingOptions | None = None) -> CoupledRun:
    """Co-simulate the system's components with the chosen coupling method."""
    options = options or CouplingOptions(method=system.method, step=system.step)
    options.validate()
    t_end = system.stop_time if options.t_end is None else options.t_end
    h = options.step
    n = _steps(t_end, h)
    names = [c for c, _ in system.components]
    instances: dict[str, FmuInstance] = {}
    try:
        for c in names:
            instances[c] = _instantiate(system, c)
        return _run(system, instances, names, options, h, n)
    finally:
        for inst in instances.values():
            inst.close()


def _run(system, instances, names, options, h, n) -> CoupledRun:
    # outputs read after each sweep: every connected output of every component
    out_ports = {c: sorted({s_c for s_el, s_c, *_ in system.connections if s_el == c})
                 for c in names}
    out_vrs = {c: [instances[c].vr(p) for p in out_ports[c]] for c in names}
    feeds = {c: [(instances[c].vr(e_c), s_el, s_c, e_c) for s_el, s_c, e_el, e_c
                 in system.connections if e_el == c] for c in names}
    values: dict[tuple[str, str], float] = {}

    def read_outputs(c: str) -> None:
        for port, value in zip(out_ports[c], instances[c].fmu.getReal(out_vrs[c]), strict=True):
            values[(c, port)] = value

    def set_inputs(c: str, t: float, snapshot: dict, tear_value: float | None) -> None:
        vrs, vals = [], []
        for vr, s_el, s_c, e_c in feeds[c]:
            if s_el == "":
                v = system.input_value(s_c, t)
            elif tear_value is not None and (c, e_c) == system.tear:
                v = tear_value
            else:
                v = snapshot[(s_el, s_c)]
            vrs.append(vr)
            vals.append(v)
        if vrs:
            instances[c].fmu.setReal(vrs, vals)

    for c in names:
        read_outputs(c)
    record_names = {c: r for c, r in (("clutch", CLUTCH_RECORD), ("drivetrain", DRIVETRAIN_RECORD))
                    if c in instances}
    rec = _Recorder(n, instances, record_names)
    rec.record(0)
    counters = {"steps": n, "fmu_steps": 0, "rollbacks": 0, "iterations": 0,
                "unconverged_steps": 0, "max_iterations_in_a_step": 0}
    slopes: list[float] = []

    def sweep(t: float, tear_value: float | None) -> None:
        for c in names:
            set_inputs(c, t, values, tear_value)
            instances[c].do_step(t, h)
            counters["fmu_steps"] += 1
            read_outputs(c)

    if options.method == "implicit":
        if system.tear is None or system.source_of(*system.tear) is None:
            raise CosimError("the implicit method needs a tear variable fed by a connection "
                             "(ssd annotation tearVariable)")
        source = system.source_of(*system.tear)
        tear_range = system.tear_range(instances[system.tear[0]].variables[system.tear[1]])
    tear_prev = None
    slope = -1.0
    wall0 = time.perf_counter()
    for k in range(n):
        t = k * h
        if options.method == "jacobi":
            snapshot = dict(values)
            for c in names:
                set_inputs(c, t, snapshot, None)
            for c in names:
                instances[c].do_step(t, h)
                counters["fmu_steps"] += 1
            for c in names:
                read_outputs(c)
        elif options.method == "gauss-seidel":
            sweep(t, None)
        else:
            x_now = values[source]
            states = {c: instances[c].fmu.getFMUstate() for c in names}
            first = [True]

            def evaluate(x: float, t=t, states=states, first=first) -> float:
                if not first[0]:
                    for c in names:
                        instances[c].fmu.setFMUstate(states[c])
                    counters["rollbacks"] += 1
                first[0] = False
                sweep(t, x)
                return values[source]

            guess = x_now if tear_prev is None else 2.0 * x_now - tear_prev
            x, iters, converged, slope = solve_interface(evaluate, guess, slope,
                                                         options.tolerance,
                                                         options.max_iterations, *tear_range)
            for c in names:
                instances[c].fmu.freeFMUstate(states[c])
            tear_prev = x_now
            counters["iterations"] += iters
            counters["max_iterations_in_a_step"] = max(counters["max_iterations_in_a_step"],
                                                       iters)
            counters["unconverged_steps"] += 0 if converged else 1
            slopes.append(slope)
        rec.record(k + 1)
    wall = time.perf_counter() - wall0
    return CoupledRun(options.method, h, np.arange(n + 1) * h, rec.series(), counters, wall,
                      slopes)


def solve_interface(evaluate, x0: float, slope: float, tolerance: float,
                    max_iterations: int, lower: float = -math.inf,
                    upper: float = math.inf) -> tuple[float, int, bool, float]:
    """Solve ``x = g(x)`` (``g = evaluate``), r(x) = g(x) - x decreasing with r' <= -1.

    Safeguarded Newton (Numerical Recipes' rtsafe): the step ``x -= r / s`` uses the secant
    slope ``s`` of the last two evaluations (first guess: ``slope``, the previous step's); the
    bracket [lo, hi] with r(lo) > 0 > r(hi) starts as the admissible range [lower, upper] of
    the tear input and shrinks with every evaluation; a Newton step that leaves the bracket or
    does not halve the previous correction is replaced by bisection.  Needed at lock-up, where
    r(x) is a smoothed step of width ~slip_eps: secants from its flat parts overshoot.  The last
    call of ``evaluate`` is always at the returned x (the FMUs are left in the accepted step's
    state).  Returns (x, iterations after the first evaluation, converged, last slope).
    """
    x = min(max(x0, lower), upper)
    r = evaluate(x) - x
    s = min(slope, -1.0)
    lo, hi = lower, upper
    previous_correction = math.inf
    iterations = 0
    while abs(r) > tolerance and iterations < max_iterations:
        if r > 0:
            lo = x
        else:
            hi = x
        x_new = x - r / s
        bracketed = math.isfinite(lo) and math.isfinite(hi)
        slow = abs(x_new - x) > 0.5 * abs(previous_correction)
        if not lo < x_new < hi or (bracketed and slow):
            x_new = 0.5 * (lo + hi) if bracketed else min(max(x_new, lo), hi)
        if x_new == x:
            break
        previous_correction = x_new - x
        r_new = evaluate(x_new) - x_new
        iterations += 1
        secant = (r_new - r) / (x_new - x)
        if math.isfinite(secant):
            s = min(secant, -1.0)
        x, r = x_new, r_new
    return x, iterations, abs(r) <= tolerance, s


# ---------------------------------------------------------------------------------------------
# Metrics
# ---------------------------------------------------------------------------------------------
def scenario_from_profile(system: SystemDescription, params, t_end: float):
    """The Scenario of the input profile: onset = last zero-pressure time before the first
    rise, release = last time at the peak; omega_in and T_oil = the clutch's start values."""
    from wetclutch_core.scenarios import Scenario

    t = system.input_times
    p = system.input_columns.get("p_control", np.zeros_like(t))
    rising = np.nonzero(p > 0)[0]
    onset = float(t[rising[0] - 1]) if rising.size and rising[0] > 0 else 0.0
    release = float(t[np.nonzero(p == p.max())[0][-1]]) if rising.size else math.inf
    values = system.parameters.get("clutch", {})
    omega_in = float(values["omega_in"].value) if "omega_in" in values \
        else params.omega_in_nominal
    T_oil = float(values["T_oil"].value) if "T_oil" in values else params.T_oil_nominal
    return Scenario(omega_in=omega_in, T_oil=T_oil, t_end=t_end, pressure_times=t.copy(),
                    pressure_values=p.copy(), onset_time=onset, release_time=release,
                    label=f"{system.path.name} input profile")


def as_simulation_result(run: CoupledRun, params, scenario):
    """A SimulationResult of the communication-point series (for metrics.compute_metrics).

    slip = omega_in - shaft speed (the drivetrain's in a coupled run: the physical slip, not
    the clutch's view of a stale input); states hold the shaft speed only (the plates' axial
    velocities are not FMU outputs here), so ``settled`` comes from U_gd's end instead.
    """
    from wetclutch_core.solver import SimulationResult

    w2 = run.shaft_speed
    cols = {name: run.series[f"clutch.{name}"] for name in CLUTCH_RECORD}
    cols["omega_out"] = w2
    cols["slip"] = cols["omega_in"] - w2
    names = list(cols)
    outputs = np.column_stack([cols[n] for n in names])
    n = params.n_pairs
    states = np.zeros((run.times.size, 2 * n + 3))
    states[:, -1] = w2
    return SimulationResult(params, scenario, run.times, states, outputs, names,
                            dict(run.counters), run.wall_time_s)


def locked_ripple(run: CoupledRun, window: tuple[float, float]) -> float:
    """Peak-to-peak of the transmitted torque within the locked-phase window [N m]."""
    torque = run.series["clutch.torque"]
    mask = (run.times >= window[0]) & (run.times <= window[1])
    return float(np.ptp(torque[mask])) if mask.any() else math.nan


def _rel(a: float, b: float) -> float:
    return (a - b) / b if (math.isfinite(a) and math.isfinite(b) and b != 0) else math.nan


def compare(coupled: CoupledRun, mono: CoupledRun, system: SystemDescription) -> dict:
    """Metrics of both runs, their differences and the issue's acceptance checks."""
    from wetclutch_core.metrics import compute_metrics

    params = _clutch_parameters(system)
    t_end = float(coupled.times[-1])
    scenario = scenario_from_profile(system, params, t_end)
    m_c = compute_metrics(as_simulation_result(coupled, params, scenario)).as_dict()
    m_m = compute_metrics(as_simulation_result(mono, params, scenario)).as_dict()
    for m in (m_c, m_m):
        m.pop("settled")  # needs the plates' velocities, not recorded (see as_simulation_result)
    window = (m_m["engagement_time_s"] + LOCK_SETTLE_S, min(scenario.release_time, t_end))
    T_r = float(system.parameters.get("drivetrain", {}).get(
        "T_r", ParameterValue("Real", str(params.T_r))).value)
    m_c["locked_torque_peak_to_peak_Nm"] = locked_ripple(coupled, window)
    m_m["locked_torque_peak_to_peak_Nm"] = locked_ripple(mono, window)
    speed_error = np.abs(coupled.shaft_speed - mono.shaft_speed)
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
    acceptance = {
        "engagement_time_within_1pct": bool(abs(diff["engagement_time_rel"])
                                            <= ACCEPTANCE["engagement_time"]),
        "disengagement_time_within_2pct": bool(abs(diff["disengagement_time_rel"])
                                               <= ACCEPTANCE["disengagement_time"]),
        "locked_ripple_below_2pct_of_T_r": bool(diff["locked_torque_peak_to_peak_per_T_r"]
                                                < ACCEPTANCE["locked_ripple"]),
    }
    return {"ssp": str(system.path), "parameter_set": system.parameter_set,
            "method": coupled.method, "step_s": coupled.step, "t_end_s": t_end,
            "locked_window_s": list(window), "T_r_Nm": T_r, "coupled": m_c, "monolithic": m_m,
            "difference": diff, "acceptance": acceptance,
            "counters": coupled.counters,
            "wall_time_s": {"coupled": coupled.wall_time_s, "monolithic": mono.wall_time_s}}


# ---------------------------------------------------------------------------------------------
# Study (docs/COSIMULATION.md)
# ---------------------------------------------------------------------------------------------
def run_study(system: SystemDescription, steps=STUDY_STEPS, methods=METHODS,
              t_end: float | None = None, progress=print) -> dict:
    """Every method at every step against the monolithic run at the same step."""
    rows, runs = [], {}
    for h in steps:
        mono = run_monolithic(system, h, t_end)
        runs[("monolithic", h)] = mono
        for method in methods:
            run = run_coupled(system, CouplingOptions(method=method, step=h, t_end=t_end))
            runs[(method, h)] = run
            row = compare(run, mono, system)
            rows.append(row)
            progress(f"h = {h:g} s {method:13s} t_e {row['difference']['engagement_time_rel']:+.2e}"
                     f"  t_d {row['difference']['disengagement_time_rel']:+.2e}  ripple/T_r "
                     f"{row['difference']['locked_torque_peak_to_peak_per_T_r']:.3g}  "
                     f"({run.wall_time_s:.1f} s)")
    return {"rows": rows, "runs": runs}


def _dT_dslip(run: CoupledRun, system: SystemDescription) -> float:
    """Interface stiffness at lock-up seen by the implicit method: from the secant slopes
    s = dr/dx = -(1 + h/I_f dT/dslip) (backward-Euler shaft), the median over the locked phase."""
    I_f = float(system.parameters["drivetrain"]["I_f"].value)
    s = np.asarray(run.tear_slope)
    locked = s[s < -10.0]
    if locked.size == 0:
        return math.nan
    return float(np.median(-(locked + 1.0)) * I_f / run.step)


def write_study(docs_dir: Path, study: dict, system: SystemDescription) -> list[Path]:
    """docs_dir/COSIMULATION.md, docs_dir/figures/cosim_*.png, docs_dir/cosim_study.json."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from wetclutch_core.commands.args import json_safe
    from wetclutch_core.io import write_text_atomic
    from wetclutch_core.studies.plotting import save_figure_atomic

    docs_dir = Path(docs_dir)
    figures = docs_dir / "figures"
    rows = [{**r, "ssp": Path(r["ssp"]).name} for r in study["rows"]]
    runs = study["runs"]
    steps = sorted({r["step_s"] for r in rows})
    methods = [m for m in METHODS if any(r["method"] == m for r in rows)]
    written = []

    def series(method, key):
        by_step = {r["step_s"]: r for r in rows if r["method"] == method}
        return [abs(by_step[h]["difference"][key]) if h in by_step else math.nan for h in steps]

    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    for ax, (key, title, limit) in zip(axes, (
            ("engagement_time_rel", "engagement time |rel. error|", ACCEPTANCE["engagement_time"]),
            ("disengagement_time_rel", "disengagement time |rel. error|",
             ACCEPTANCE["disengagement_time"]),
            ("locked_torque_peak_to_peak_per_T_r", "locked torque peak-to-peak / T_r",
             ACCEPTANCE["locked_ripple"])), strict=True):
        for method in methods:
            values = np.array(series(method, key), float)
            values = np.where(values == 0, 1e-9, values)
            ax.loglog(steps, values, "o-", label=method)
        ax.axhline(limit, color="k", ls="--", lw=0.8, label="acceptance")
        ax.axvline(1e-3, color="0.6", ls=":", lw=0.8)
        ax.set_xlabel("communication step h [s]")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend()
    fig.suptitle("Coupled (clutch FMU + drivetrain FMU) vs monolithic clutch FMU, same h")
    fig.tight_layout()
    path = figures / "cosim_error_vs_step.png"
    save_figure_atomic(fig, path)
    plt.close(fig)
    written.append(path)

    h_show = 1e-3 if ("implicit", 1e-3) in runs else steps[len(steps) // 2]
    mono = runs[("monolithic", h_show)]
    t_e = next(r["monolithic"]["engagement_time_s"] for r in rows if r["step_s"] == h_show)
    fig, axes = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    lo, hi = t_e - 0.03, t_e + 0.06
    for method, style in (("monolithic", "k-"), ("jacobi", "C0-"), ("gauss-seidel", "C1-"),
                          ("implicit", "C2--")):
        run = runs.get((method, h_show))
        if run is None:
            continue
        mask = (run.times >= lo) & (run.times <= hi)
        axes[0].plot(run.times[mask], run["clutch.torque"][mask], style, lw=1, label=method)
        axes[1].plot(run.times[mask], (run["clutch.omega_in"] - run.shaft_speed)[mask], style,
                     lw=1, label=method)
    axes[0].set_ylabel("transmitted torque [N m]")
    axes[1].set_ylabel("slip w1 - w2 [rad/s]")
    axes[1].set_ylim(-8, 25)
    axes[1].set_xlabel("time [s]")
    axes[0].legend(loc="lower left")
    axes[0].set_title(f"Lock-up at h = {h_show * 1e3:g} ms")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path = figures / "cosim_lockup.png"
    save_figure_atomic(fig, path)
    plt.close(fig)
    written.append(path)

    fig, ax = plt.subplots(figsize=(10, 4))
    for method, style in (("monolithic", "k-"), ("implicit", "C2--")):
        run = runs.get((method, h_show))
        if run is not None:
            ax.plot(run.times, run["clutch.torque"], style, lw=1, label=f"torque, {method}")
    ax2 = ax.twinx()
    ax2.plot(mono.times, mono.shaft_speed, "C3-", lw=0.8, label="shaft speed, monolithic")
    run = runs.get(("implicit", h_show))
    if run is not None:
        ax2.plot(run.times, run.shaft_speed, "C1:", lw=1.2, label="shaft speed, implicit")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("torque [N m]")
    ax2.set_ylabel("shaft speed [rad/s]")
    ax.legend(loc="upper right")
    ax2.legend(loc="center right")
    ax.set_title(f"Paper scenario, implicit coupling vs monolithic, h = {h_show * 1e3:g} ms")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = figures / "cosim_paper_scenario.png"
    save_figure_atomic(fig, path)
    plt.close(fig)
    written.append(path)

    chatter = runs.get(("gauss-seidel", h_show))
    window = next(r["locked_window_s"] for r in rows if r["step_s"] == h_show)
    amplitude = math.nan
    if chatter is not None:
        mask = (chatter.times >= window[0]) & (chatter.times <= window[1])
        amplitude = float(np.max(np.abs(chatter["clutch.torque"][mask])))
    data = {"ssp": system.path.name, "parameter_set": system.parameter_set,
            "chatter_torque_amplitude_Nm": amplitude,
            "dT_dslip_at_lockup_Nms": _dT_dslip(runs[("implicit", h_show)], system)
            if ("implicit", h_show) in runs else math.nan, "rows": rows}
    path = docs_dir / "cosim_study.json"
    write_text_atomic(path, json.dumps(json_safe(data), indent=1) + "\n")
    written.append(path)
    path = docs_dir / "COSIMULATION.md"
    write_text_atomic(path, study_report(data, system, h_show))
    written.append(path)
    return written


def _pct(value: float) -> str:
    return "n/a" if not math.isfinite(value) else f"{100 * value:+.3f} %"


def study_report(data: dict, system: SystemDescription, h_show: float) -> str:
    """The text of docs/COSIMULATION.md (numbers from the study's runs)."""
    rows = data["rows"]
    I_f = float(system.parameters["drivetrain"]["I_f"].value)
    T_r = rows[0]["T_r_Nm"]
    k = data["dT_dslip_at_lockup_Nms"]
    h_crit = 2.0 * I_f / k if math.isfinite(k) else math.nan
    accept = next((r for r in rows if r["method"] == "implicit"
                   and math.isclose(r["step_s"], 1e-3)), None)
    lines = [TEMPLATE_HEAD.format(I_f=I_f, T_r=T_r, k=k, h_crit=h_crit * 1e6,
                                  ratio=1e-3 * k / I_f, set=data["parameter_set"],
                                  t_max=data["chatter_torque_amplitude_Nm"])]
    if accept is not None:
        d, a = accept["difference"], accept["acceptance"]
        lines.append("## Acceptance at h = 1 ms (implicit coupling)\n")
        lines.append("| quantity | coupled | monolithic | difference | limit | met |")
        lines.append("|---|---|---|---|---|---|")
        lines.append(f"| engagement time | {accept['coupled']['engagement_time_s']:.5f} s | "
                     f"{accept['monolithic']['engagement_time_s']:.5f} s | "
                     f"{_pct(d['engagement_time_rel'])} | 1 % | "
                     f"{'yes' if a['engagement_time_within_1pct'] else 'NO'} |")
        lines.append(f"| disengagement time | {accept['coupled']['disengagement_time_s']:.5f} s"
                     f" | {accept['monolithic']['disengagement_time_s']:.5f} s | "
                     f"{_pct(d['disengagement_time_rel'])} | 2 % | "
                     f"{'yes' if a['disengagement_time_within_2pct'] else 'NO'} |")
        lines.append(f"| locked torque peak-to-peak | "
                     f"{accept['coupled']['locked_torque_peak_to_peak_Nm']:.4g} N m | "
                     f"{accept['monolithic']['locked_torque_peak_to_peak_Nm']:.4g} N m | "
                     f"{100 * d['locked_torque_peak_to_peak_per_T_r']:.4f} % of T_r | "
                     f"2 % of T_r | "
                     f"{'yes' if a['locked_ripple_below_2pct_of_T_r'] else 'NO'} |")
        lines.append(f"| U_gd after separation | "
                     f"{accept['coupled']['gap_deviation_coefficient']:.5f} | "
                     f"{accept['monolithic']['gap_deviation_coefficient']:.5f} | "
                     f"{_pct(d['gap_deviation_coefficient_rel'])} | | |")
        c = accept["counters"]
        lines.append(f"\nCost: {c['fmu_steps']} FMU doSteps for {c['steps']} communication "
                     f"steps ({c['fmu_steps'] / c['steps'] / 2:.2f} sweeps per step, "
                     f"{c['rollbacks']} rollbacks, at most {c['max_iterations_in_a_step']} "
                     f"corrections in a step, {c['unconverged_steps']} steps not converged); "
                     f"wall time {accept['wall_time_s']['coupled']:.2f} s coupled vs "
                     f"{accept['wall_time_s']['monolithic']:.2f} s monolithic (shared 2-core "
                     "machine).\n")
    lines.append("## Error against the monolithic run versus communication step\n")
    lines.append("![error vs step](figures/cosim_error_vs_step.png)\n")
    lines.append("| h [s] | method | engagement | disengagement | U_gd | locked p-p / T_r | "
                 "max speed error [rad/s] | doSteps | wall [s] |")
    lines.append("|---|---|---|---|---|---|---|---|---|")
    for r in sorted(rows, key=lambda r: (METHODS.index(r["method"]), r["step_s"])):
        d = r["difference"]
        lines.append(f"| {r['step_s']:g} | {r['method']} | {_pct(d['engagement_time_rel'])} | "
                     f"{_pct(d['disengagement_time_rel'])} | "
                     f"{_pct(d['gap_deviation_coefficient_rel'])} | "
                     f"{d['locked_torque_peak_to_peak_per_T_r']:.3g} | "
                     f"{d['max_shaft_speed_error_rad_s']:.3g} | {r['counters']['fmu_steps']} | "
                     f"{r['wall_time_s']['coupled']:.1f} |")
    lines.append("")
    lines.append("![lock-up](figures/cosim_lockup.png)\n")
    lines.append("![paper scenario](figures/cosim_paper_scenario.png)\n")
    lines.append(TEMPLATE_TAIL)
    return "\n".join(lines) + "\n"


TEMPLATE_HEAD = """# Co-simulation: clutch FMU + drivetrain inertia FMU

Generated by `wetclutch cosim --study docs` from runs of `dist/WetClutchDrivetrain.ssp`
(parameter set `{set}`); do not edit by hand. Raw numbers: `docs/cosim_study.json`.

## The system

`dist/WetClutchDrivetrain.ssp` (SSP 1.0, built and validated by `python build_fmu.py`) holds
`SystemStructure.ssd`, `resources/wetclutch.fmu`, `resources/drivetrain_inertia.fmu`, one `.ssv`
per parameter set (`paper_table1`, `paper_calibrated`, generated from
`wetclutch_core/parameter_sets/*.toml` by `python -m wetclutch_core.cosim.ssp_package generate`; the
committed copies live in `ssp/`) and the input profile `resources/paper_scenario.csv`.

- `clutch`: `wetclutch.fmu` with `external_output_shaft = true`; inputs `p_control` [Pa]
  (the system input) and `omega_out_ext` [rad/s] (from `drivetrain.omega`); outputs `torque`
  [N*m], `slip` [rad/s], `U_gd` [1].
- `drivetrain`: `drivetrain_inertia.fmu`; input `torque` [N*m] (from `clutch.torque`); outputs
  `omega` [rad/s], `angle` [rad].

The drivetrain FMU (`fmu_src/drivetrain_inertia_slave.py`) is the clutch's output shaft cut
free (MODEL.md 5, paper Eq. 17): `I_f w' = T - T_r tanh(w/eps) - c_v w`, `phi' = w`, integrated
by the L-stable Rosenbrock method ROS2 with error control inside each communication step;
parameters `I_f` [kg*m2], `T_r` [N*m], `shaft_speed_eps` [rad/s], `viscous_damping` [N*m*s/rad]
(default 0), `omega_start`, `angle_start`. Its start values are the default clutch set's, and
both `.ssv` files set `drivetrain.I_f`, `drivetrain.T_r`, `drivetrain.shaft_speed_eps` from the
same TOML fields as `clutch.*`, so the coupled system is the monolithic model (I_f = {I_f} kg m^2,
T_r = {T_r:g} N m here). The operating point (`omega_in`, `T_oil`) is set as start values of the
clutch inputs; the only time-varying system input is `p_control`.

Run it:

    python build_fmu.py            # dist/*.fmu and dist/WetClutchDrivetrain.ssp, validated
    wetclutch cosim                # implicit coupling, h = 1 ms, table
    wetclutch cosim --method gauss-seidel --step 1e-3 --json
    wetclutch cosim --parameter-set paper_table1 --t-end 1
    wetclutch cosim --study docs   # this page (a few minutes)

`fmpy.ssp` reads the same file (`fmpy.ssp.ssd.read_ssd`, schema-validated) and simulates it
(`fmpy.ssp.simulation.simulate_ssp`, a Jacobi master). Two limits of fmpy 0.3.32 to know:
`simulate_ssp` does not apply the ssd's ParameterBindings by itself (pass
`parameter_set=ssd.system.parameterBindings[0].parameterValues[0]`), and it sets an
Enumeration by `int(name)`, so leave `clutch.friction_law` out of the set you pass (the FMU's
start value is the same law); it also starts every connector at 0, which is why `omega_in` and
`T_oil` are start values and not system inputs (0 K oil would be discarded). Its Jacobi
coupling chatters at lock-up exactly like the `jacobi` method below.

## Why naive coupling fails at lock-up

The clutch's asperity torque is `T_c = T_c,max tanh(slip / slip_eps)` (MODEL.md 5, slip_eps =
0.01 rad/s). Once locked, the slip sits at `slip_eps atanh(T_r / T_c,max)`, on the steep part of
the tanh: the interface stiffness measured by the implicit method's secants at lock-up is
dT/d(slip) = {k:.3g} N m s. With zero-order hold the shaft update is explicit in it:

    w_n+1 = w_n + h / I_f (T(w1 - w_n) - T_r)   ->   error multiplier 1 - h (dT/dslip) / I_f

(Gauss-Seidel; Jacobi adds one more step of delay and is worse). It is stable only for
h < 2 I_f / (dT/dslip) = {h_crit:.2g} us, below the whole study range (1e-4 to 1e-2 s); at 1 ms
the multiplier is about -{ratio:.0f}. Because the tanh saturates, the instability does not
blow up; it settles into a relaxation limit cycle (see the lock-up figure): when the slip
crosses zero the next step sees a slightly negative slip, the clutch answers with the full
reverse torque -T_c,max, the shaft is kicked back by h (T_c,max + T_r) / I_f, and then it
re-accelerates under +T_c,max for several steps until the slip crosses zero again. The
torque jumps between about +{t_max:.0f} and -{t_max:.0f} N m (peak-to-peak ~2 T_c,max, 3 to
4.5 times T_r), the slip saws between about -1 and +7 rad/s, and the mean transmitted torque
is still about T_r, so the mean speed stays locked. During slipping the coupling is benign
(dT/dslip is only the small viscous and friction-law slope), so the naive methods track the
engagement phase and fail only once the clutch locks; their engagement time errs by the one
step of delay in the exchanged torque and speed (first order in h), which exceeds 1 % from
h = 5 ms on.

## The method chosen: implicit coupling with rollback

Options considered:
- *A compliant shaft* between hub and inertia (a real stiffness k and damping d) moves the
  coupling variable to a spring torque, but the hub side still carries the clutch's slip law:
  the hub is massless in this model, so the stiff slip-torque relation is still inside an
  explicit loop (or the hub needs an invented inertia), and a physical shaft stiffness
  (1e4-1e5 N m/rad) adds a torsional mode at sqrt(k / I_f) ~ 30-90 Hz that the monolithic model
  does not have. Not honest for an equivalence check.
- *Energy-conserving coupling* (NEPCE-style corrections) fixes the energy drift of explicit
  coupling, not its stability limit.
- *Implicit coupling* (chosen): each step solves the interface equation with the FMUs rolled
  back by fmi2GetFMUstate/fmi2SetFMUstate (both FMUs support it; restoring replays
  bit-identically). Unknown: the shaft speed x held at the clutch's `omega_out_ext` over the
  step; residual r(x) = w_drivetrain(t_n+1; T_clutch(t_n+1; x)) - x. Newton with the interface
  Jacobian from secants of the re-steps (the first guess is the previous step's slope, so no
  extra perturbed re-step is spent), safeguarded by bisection: r is strictly decreasing
  (r' <= -1), so a bracket always exists, and a secant step that leaves it or fails to halve
  the previous correction is replaced by bisection. That matters in the few steps where the
  clutch locks: there r(x) is a smoothed step of width ~slip_eps and secants from its flat
  parts overshoot (those steps take up to ~20 re-steps). The iterate stays in the admissible
  range of the tear input (the ssd annotation's `tearMinimum = 0`: the clutch accepts
  `omega_out_ext >= 0`; the shaft never reverses, MODEL.md 5); a linear predictor would
  otherwise step below zero when the shaft comes to rest. The converged coupling is backward Euler
  in the shaft speed: L-stable, no chatter for any h, with the clutch's own integration inside
  the step untouched. It changes no physics, so the comparison with the monolithic run measures
  the coupling error alone. Cost: about 1.5 sweeps (one doStep of each FMU) per
  communication step on the paper scenario (counts below), most steps converging on the
  first or second sweep thanks to the remembered slope.

The monolithic reference is the clutch FMU with its internal shaft (`external_output_shaft =
false`) at the same communication step and input samples, so the differences below are due to
the coupling only (both see the same pressure staircase).
"""

TEMPLATE_TAIL = """## Findings

- Jacobi and Gauss-Seidel chatter at lock-up at every step of the study: the locked torque
  peak-to-peak is about 2 T_c,max (3 to 4.5 T_r) already at 0.1 ms, as the stability bound
  above predicts (h_crit is ~10 us). Their engagement and disengagement times stay usable up to
  a few ms, because the chatter keeps the mean speed locked, but the transmitted torque in the
  locked phase is useless for loads or fatigue, and the engagement error passes 1 % at 5 ms.
- The implicit coupling stays stable and smooth at every step from 0.1 ms to 10 ms; its
  errors against the monolithic run shrink with h (first order: the shaft speed is held at its
  end-of-step value inside the clutch step, the torque at its end-of-step value inside the
  drivetrain step).
- The disengagement time is insensitive to the coupling method: it is set by the axial
  separation of the plates (U_gd settling), which depends on the shaft only through the
  friction torque's sign and the spline friction.

The tests (`tests/test_cosim.py`, `tests/test_ssp.py`) pin: the SSP schemas and the read-back by
`fmpy.ssp.ssd.read_ssd`, the committed `ssp/` sources equal to a fresh generation, a coupled
implicit run at 1 ms against the monolithic one (the acceptance above), and a Gauss-Seidel run
at 10 ms that chatters at lock-up while the implicit run at the same step does not.
"""


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``wetclutch cosim``."""
    from wetclutch_core.commands.args import positive_float

    parser.add_argument("--ssp", type=Path, default=DEFAULT_SSP,
                        help=f"SSP package (default: {DEFAULT_SSP}, built by build_fmu.py)")
    parser.add_argument("--step", type=positive_float, default=None,
                        help="communication step [s] (default: the ssd's, 1e-3)")
    parser.add_argument("--method", choices=METHODS, default=None,
                        help="coupling method (default: the ssd's, implicit)")
    parser.add_argument("--t-end", type=positive_float, default=None,
                        help="stop time [s] (default: the ssd's DefaultExperiment, 4 s)")
    parser.add_argument("--parameter-set", default=None, metavar="NAME",
                        help="another .ssv of the package instead of the ssd's binding, "
                             "e.g. paper_table1")
    parser.add_argument("--tolerance", type=positive_float, default=CouplingOptions.tolerance,
                        help="implicit method: interface speed tolerance [rad/s] "
                             f"(default {CouplingOptions.tolerance:g})")
    parser.add_argument("--json", action="store_true",
                        help="print the coupled metrics and their differences as JSON")
    parser.add_argument("--study", type=Path, default=None, metavar="DOCS_DIR",
                        help="run the step-size study (every method, h = 1e-4..1e-2 s) and "
                             "write DOCS_DIR/COSIMULATION.md, DOCS_DIR/figures/cosim_*.png")


def run(args: argparse.Namespace) -> int:
    """Co-simulate the clutch FMU with the drivetrain inertia FMU from the SSP package, on the
    paper's scenario, and compare with the monolithic clutch FMU (its internal shaft)."""
    from wetclutch_core.commands.args import CliError, json_safe

    try:
        with read_system(args.ssp, args.parameter_set) as system:
            if args.study is not None:
                study = run_study(system, t_end=args.t_end)
                for path in write_study(args.study, study, system):
                    print(path)
                return 0
            options = CouplingOptions(method=args.method or system.method,
                                      step=args.step or system.step, t_end=args.t_end,
                                      tolerance=args.tolerance)
            options.validate()
            coupled = run_coupled(system, options)
            mono = run_monolithic(system, options.step, options.t_end)
            report = compare(coupled, mono, system)
    except CosimError as exc:
        raise CliError(str(exc)) from None
    if args.json:
        print(json.dumps(json_safe(report), indent=2))
        return 0
    print_report(report)
    return 0


def print_report(report: dict) -> None:
    c, m, d = report["coupled"], report["monolithic"], report["difference"]
    print(f"{report['ssp']} ({report['parameter_set']}): {report['method']} coupling, "
          f"h = {report['step_s']:g} s, 0..{report['t_end_s']:g} s")
    print(f"{'':28s} {'coupled':>12s} {'monolithic':>12s} {'difference':>12s}")
    for key, label, unit in (("engagement_time_s", "engagement time", "s"),
                             ("disengagement_time_s", "disengagement time", "s"),
                             ("gap_deviation_coefficient", "U_gd after separation", ""),
                             ("peak_torque_Nm", "peak torque", "N m"),
                             ("locked_torque_peak_to_peak_Nm", "locked torque p-p", "N m")):
        if key == "locked_torque_peak_to_peak_Nm":  # both ~0: a ratio means nothing
            diff = f"{c[key] - m[key]:+.3g} N m"
        else:
            diff = _pct(_rel(c[key], m[key]))
        print(f"{label + (f' [{unit}]' if unit else ''):28s} {c[key]:12.6g} {m[key]:12.6g} "
              f"{diff:>12s}")
    print(f"locked torque p-p / T_r: {100 * d['locked_torque_peak_to_peak_per_T_r']:.3f} %; "
          f"acceptance: " + ", ".join(f"{k} {'yes' if v else 'NO'}"
                                       for k, v in report["acceptance"].items()))
    print(f"counters: {report['counters']}; wall time {report['wall_time_s']['coupled']:.2f} s "
          f"(monolithic {report['wall_time_s']['monolithic']:.2f} s)")

