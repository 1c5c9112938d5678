"""The project's own fixed-step master: Jacobi, Gauss-Seidel and implicit coupling of the
system's FMUs, and the monolithic reference.

- ``jacobi``: every FMU steps from t_n with the others' outputs at t_n (zero-order hold).
- ``gauss-seidel``: FMUs step in the ssd's order (pressure, clutch, drivetrain); each takes the
  outputs already computed for t_n+1 by the FMUs before it.
- ``implicit``: the loop is torn at one input (the ssd annotation names it: ``clutch.T_load``);
  each step solves the interface equation ``x = g(x)``, ``g(x)`` = the tear source
  (``drivetrain.torque``) at t_n+1 after a Gauss-Seidel sweep with the tear input held at x.
  Every evaluation restores all FMUs to t_n with fmi2SetFMUstate; :func:`solve_interface`.
  ``r(x) = g(x) - x`` is decreasing (more load torque -> slower hub -> less shaft torque).

Inputs are held over each step (as fmpy's, libcosim's and ecos's masters do).  What is recorded
is bounded: at most :data:`MAX_SAMPLES` communication points (a longer run records every k-th),
and a run longer than :data:`MAX_COMMUNICATION_STEPS` is refused before any work.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from wetclutch_core.cosim.instance import FmuInstance
from wetclutch_core.cosim.system import CosimError, ParameterValue, SystemDescription

METHODS = ("jacobi", "gauss-seidel", "implicit")
#: Largest run accepted (communication steps, ~0.5 ms of wall time each for the three FMUs).
MAX_COMMUNICATION_STEPS = 2_000_000
#: Largest number of communication points recorded (memory ~ samples x recorded variables).
MAX_SAMPLES = 100_000
#: Variables recorded per component (those a component lacks are skipped).
RECORDED = {
    "pressure": ("p_control",),
    "clutch": ("p_control", "omega_in", "omega_out", "slip", "torque", "torque_friction",
               "torque_viscous", "U_gd", "U_gd_pairs", "energy_dissipated", "W_in", "T_load",
               "hub_kinetic_energy", "lockup_time", "peak_torque", "lockup_overshoot"),
    "drivetrain": ("omega_hub", "torque", "torque_mean", "torque_coupling", "omega", "angle",
                   "twist", "W_drive", "W_res", "W_damp", "kinetic_energy", "spring_energy"),
}


@dataclass(frozen=True)
class CouplingOptions:
    """How to couple: method, communication step [s], stop time [s] (None: the ssd's), and
    the implicit method's interface tolerance (in the tear variable's unit, N m here) and
    iteration limit."""

    method: str = "gauss-seidel"
    step: float = 1e-3
    t_end: float | None = None
    tolerance: float = 1e-6
    max_iterations: int = 40

    def validate(self) -> None:
        """Raise CosimError naming every invalid option."""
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


def communication_steps(t_end: float, h: float) -> int:
    """Number of steps of h in t_end; refused when not whole or beyond the budget."""
    n = int(round(t_end / h)) if math.isfinite(t_end / h) else -1
    if n > MAX_COMMUNICATION_STEPS:
        raise CosimError(f"t_end = {t_end:g} s at h = {h:g} s is {t_end / h:.3g} communication "
                         f"steps; the budget is {MAX_COMMUNICATION_STEPS:.3g} (about "
                         f"{MAX_COMMUNICATION_STEPS * 1e-3 / 60:.0f} min of wall time): "
                         "shorten --t-end or take a larger --step")
    if n < 1 or abs(n * h - t_end) > 1e-9 * max(1.0, t_end):
        raise CosimError(f"t_end = {t_end:g} s is not a whole number of steps of {h:g} s")
    return n


@dataclass
class CoupledRun:
    """Time series at the recorded communication points and the master's statistics."""

    method: str  # a coupling method, or "monolithic"
    step: float
    times: np.ndarray
    series: dict[str, np.ndarray]  # "clutch.torque", "drivetrain.omega", ...
    counters: dict[str, int]
    wall_time_s: float
    tear_slope: list[float] = field(default_factory=list)  # implicit: dr/dx, recorded steps

    def __getitem__(self, name: str) -> np.ndarray:
        return self.series[name]

    @property
    def shaft_speed(self) -> np.ndarray:
        """The clutch's output-shaft speed (the hub in the coupled system)."""
        return self.series["clutch.omega_out"]


class Recorder:
    """Records every ``stride``-th communication point, at most MAX_SAMPLES of them."""

    def __init__(self, n: int, instances: dict[str, FmuInstance]) -> None:
        self.stride = max(1, math.ceil((n + 1) / MAX_SAMPLES))
        rows = n // self.stride + 1
        self.names = {c: tuple(v for v in RECORDED.get(c, ()) if v in inst.variables)
                      for c, inst in instances.items()}
        self.vrs = {c: [instances[c].vr(v) for v in names] for c, names in self.names.items()}
        self.data = {c: np.empty((rows, len(names))) for c, names in self.names.items()}
        self.times = np.empty(rows)
        self.instances = instances
        self.rows = 0

    def record(self, k: int, t: float) -> bool:
        """Record communication point k (time t) when it is on the stride; True if it was."""
        if k % self.stride:
            return False
        for c, vrs in self.vrs.items():
            if vrs:
                self.data[c][self.rows] = self.instances[c].fmu.getReal(vrs)
        self.times[self.rows] = t
        self.rows += 1
        return True

    def series(self) -> dict[str, np.ndarray]:
        return {f"{c}.{v}": self.data[c][:self.rows, i] for c in self.names
                for i, v in enumerate(self.names[c])}


def _instantiate(system: SystemDescription, name: str, overrides: dict | None = None,
                 start_time: float = 0.0) -> FmuInstance:
    values = dict(system.parameters.get(name, {}))
    values.update(overrides or {})
    return FmuInstance(name, system.component_path(name), system.workdir, values, start_time)


def monolithic_overrides(system: SystemDescription) -> dict[str, ParameterValue]:
    """The clutch's own rigid shaft for the monolithic run (shaft mode OWN): I_f and T_r of
    the set's TOML (the coupled system gives the clutch only the hub,
    wetclutch_core.cosim.driveline)."""
    from wetclutch_core.interface import ShaftMode
    from wetclutch_core.parameters import ParameterError, load_parameters

    try:
        params = load_parameters(system.parameter_set)
    except (ParameterError, OSError) as exc:
        raise CosimError(f"monolithic reference: parameter set {system.parameter_set!r}: "
                         f"{exc}") from None
    return {"I_f": ParameterValue("Real", repr(params.I_f), "kg*m2"),
            "T_r": ParameterValue("Real", repr(params.T_r), "N*m"),
            "shaft_mode": ParameterValue("Integer", str(int(ShaftMode.OWN))),
            "T_load": ParameterValue("Real", "0.0", "N*m")}


def run_monolithic(system: SystemDescription, step: float,
                   t_end: float | None = None) -> CoupledRun:
    """The clutch FMU with its own rigid shaft (I_f, T_r of the set, T_load = 0), driven by
    the system's pressure source: Gauss-Seidel of the components without the drivetrain."""
    t_end = system.stop_time if t_end is None else t_end
    n = communication_steps(t_end, step)
    names = [c for c, _ in system.components if c != "drivetrain"]
    instances: dict[str, FmuInstance] = {}
    try:
        for c in names:
            instances[c] = _instantiate(system, c, monolithic_overrides(system)
                                        if c == "clutch" else None)
        links = [link for link in system.connections
                 if link[0] in instances and link[2] in instances]
        sub = SystemDescription(system.path, system.workdir,
                                [(c, system.component_path(c)) for c in names], links,
                                system.parameters, system.parameter_set, t_end, "gauss-seidel",
                                step, None)
        run = _run(sub, instances, names, CouplingOptions("gauss-seidel", step, t_end), step, n)
    finally:
        for inst in instances.values():
            inst.close()
    run.method = "monolithic"
    return run


def run_coupled(system: SystemDescription, options: CouplingOptions | None = None) -> CoupledRun:
    """Co-simulate the system's components with the chosen coupling method."""
    options = options or CouplingOptions(method=system.method, step=system.step)
    options.validate()
    t_end = system.stop_time if options.t_end is None else options.t_end
    n = communication_steps(t_end, options.step)
    names = [c for c, _ in system.components]
    instances: dict[str, FmuInstance] = {}
    try:
        for c in names:
            instances[c] = _instantiate(system, c)
        return _run(system, instances, names, options, options.step, n)
    finally:
        for inst in instances.values():
            inst.close()


def implicit_residual_source(system: SystemDescription) -> tuple[str, str] | None:
    """The output the implicit method makes equal to its tear variable: the tear's source,
    except for the hub-model coupling, where the source (``torque_coupling``) is the torque
    for the *next* step and the interface equation of the step just taken is the impulse
    balance with the shaft's step mean ``torque_mean`` (docs/COSIMULATION.md, "Coupling")."""
    source = system.source_of(*system.tear) if system.tear is not None else None
    if source is not None and source[1] == "torque_coupling":
        return (source[0], "torque_mean")
    return source


def _run(system: SystemDescription, instances: dict[str, FmuInstance], names: list[str],
         options: CouplingOptions, h: float, n: int) -> CoupledRun:
    """Step the instances n times with the chosen method; record at most MAX_SAMPLES points."""
    residual = implicit_residual_source(system) if options.method == "implicit" else None
    out_ports = {c: sorted({s_c for s_el, s_c, *_ in system.connections if s_el == c}
                           | ({residual[1]} if residual and residual[0] == c else set()))
                 for c in names}
    out_vrs = {c: [instances[c].vr(p) for p in out_ports[c]] for c in names}
    feeds = {c: [(instances[c].vr(e_c), s_el, s_c, e_c) for s_el, s_c, e_el, e_c
                 in system.connections if e_el == c] for c in names}
    values: dict[tuple[str, str], float] = {}

    def read_outputs(c: str) -> None:
        if out_vrs[c]:
            for port, value in zip(out_ports[c], instances[c].fmu.getReal(out_vrs[c]),
                                   strict=True):
                values[(c, port)] = value

    def set_inputs(c: str, snapshot: dict, tear_value: float | None) -> None:
        vrs, vals = [], []
        for vr, s_el, s_c, e_c in feeds[c]:
            tear = tear_value is not None and (c, e_c) == system.tear
            vrs.append(vr)
            vals.append(tear_value if tear else snapshot[(s_el, s_c)])
        if vrs:
            instances[c].fmu.setReal(vrs, vals)

    def sweep(t: float, tear_value: float | None) -> None:
        for c in names:
            set_inputs(c, values, tear_value)
            instances[c].do_step(t, h)
            counters["fmu_steps"] += 1
            read_outputs(c)

    for c in names:
        read_outputs(c)
    rec = Recorder(n, instances)
    rec.record(0, 0.0)
    counters = {"steps": n, "fmu_steps": 0, "rollbacks": 0, "iterations": 0,
                "unconverged_steps": 0, "max_iterations_in_a_step": 0, "record_stride":
                rec.stride}
    slopes: list[float] = []
    implicit = None
    if options.method == "implicit":
        if system.tear is None or system.source_of(*system.tear) is None:
            raise CosimError("the implicit method needs a tear variable fed by a connection "
                             "(ssd annotation tearVariable)")
        implicit = _ImplicitStep(instances, names, residual, options, counters, values,
                                 sweep)
    wall0 = time.perf_counter()
    for k in range(n):
        t = k * h
        if options.method == "jacobi":
            snapshot = dict(values)
            for c in names:
                set_inputs(c, snapshot, None)
            for c in names:
                instances[c].do_step(t, h)
                counters["fmu_steps"] += 1
            for c in names:
                read_outputs(c)
        elif implicit is None:
            sweep(t, None)
        else:
            implicit.step(t)
        if rec.record(k + 1, (k + 1) * h) and implicit is not None:
            slopes.append(implicit.slope)
    wall = time.perf_counter() - wall0
    return CoupledRun(options.method, h, rec.times[:rec.rows].copy(), rec.series(), counters,
                      wall, slopes)


class _ImplicitStep:
    """One implicit communication step: roll back, re-sweep, solve the interface equation."""

    def __init__(self, instances, names, source, options, counters, values, sweep) -> None:
        self.instances, self.names, self.source = instances, names, source
        self.options, self.counters, self.values, self.sweep = options, counters, values, sweep
        self.slope = -1.0
        self.tear_prev: float | None = None

    def step(self, t: float) -> None:
        instances, names, counters = self.instances, self.names, self.counters
        x_now = self.values[self.source]
        states = {c: instances[c].fmu.getFMUstate() for c in names}
        first = [True]

        def evaluate(x: float) -> float:
            if not first[0]:
                for c in names:
                    instances[c].fmu.setFMUstate(states[c])
                counters["rollbacks"] += 1
            first[0] = False
            self.sweep(t, x)
            return self.values[self.source]

        guess = x_now if self.tear_prev is None else 2.0 * x_now - self.tear_prev
        _, iters, converged, self.slope = solve_interface(
            evaluate, guess, self.slope, self.options.tolerance, self.options.max_iterations)
        for c in names:
            instances[c].fmu.freeFMUstate(states[c])
        self.tear_prev = x_now
        counters["iterations"] += iters
        counters["max_iterations_in_a_step"] = max(counters["max_iterations_in_a_step"], iters)
        counters["unconverged_steps"] += 0 if converged else 1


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
