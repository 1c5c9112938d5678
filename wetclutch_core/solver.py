"""The stiff solver: a compiled, adaptive, L-stable Rosenbrock method (Rodas3).

Why Rosenbrock: the squeeze films make the problem extremely stiff (film damping over plate
mass reaches 1e9..1e12 1/s at small gaps) and strongly nonlinear; a linearly implicit method
needs no Newton iteration, so a step costs exactly one Jacobian, one LU factorisation, three
right-hand sides (one with the Jacobian) and four solves, and cannot fail to converge.

The method is Rodas3 (Sandu, Verwer, Blom, Spee, Carmichael, Potra 1997, "Benchmarking stiff
ODE solvers for atmospheric chemistry problems II: Rosenbrock solvers", Atmos. Environ. 31;
the coefficients as in KPP's Rosenbrock integrator): four stages, order 3, an embedded
solution of order 2, both stiffly accurate and L-stable.  Contract of one step (K_i = h k_i,
gamma = 1/2, f_t = df/dt)::

    W  = I - h gamma J
    W K1 = h gamma (F0 + h f_t / 2)
    W K2 = h gamma (F0 + 4 K1 / h + 3 h f_t / 2)                  (Y2 = y: no new rhs)
    W K3 = h gamma (f(t + h, y + 2 K1) + (K1 - K2) / h)
    W K4 = h gamma (f(t + h, Y4) + (K1 - K2 - 8 K3 / 3) / h),     Y4 = y + 2 K1 + K3
    y_new = Y4 + K4,   err = K4  (= y_new minus the embedded solution Y4)

Why Rodas3 and not Shampine's ode23s (used before): both cost two new right-hand sides and
one LU per trial step, but ode23s' 3rd-order error estimate is not damped for the stiff
components, which drive the step size where the films hold the plates quasi-steady (the piston
velocity during the slip, the plates in their Karnopp bands); Rodas3's embedded pair is, and it
is one order higher.  On the paper scenario (default set, n = 8) it takes 3399 + 710
accepted + rejected steps against ode23s' 5870 + 921, and both converge to the same solution
under tightened tolerances (tests/test_solver.py, bench/bench_convergence.py).

W is never formed: x' = v holds exactly, so W k = b reduces to an (n+2)-square system in
(k_v, k_w) (``model`` returns the Jacobian in those blocks): a banded block (half-width 2, the
wave springs' reach) bordered by the shaft's row and column, solved by a banded LU with partial
pivoting and a Schur complement, O(n) per step.  The energy quadratures are taken explicitly
(their Jacobian rows set to zero).

Error control: a step is accepted when max_i |err_i| / (atol_i + rtol max(|y_i|, |y_new,i|))
<= 1 (err of order h^3: the step factor is 0.9 err^(-1/3), step_control.py).  The absolute
tolerances are per kind of state (SolverOptions).  Counters of right-hand side evaluations,
Jacobians, LU factorisations and accepted/rejected steps are kept.

Two entry points: :class:`Stepper` (``advance(t_next)`` with inputs held, full state copy and
restore) and :func:`simulate` (a whole scenario, recorded at every accepted step).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from wetclutch_core.interface import (
    ShaftMode,
    check_operating_point,
    nominal_inputs,
    shaft_mode_of,
)
from wetclutch_core.metrics import MetricTrace
from wetclutch_core.model import (
    N_INPUTS,
    U_OMEGA_OUT_EXT,
    U_P0,
    U_P_LAG0,
    U_SHAFT_MODE,
    U_T_LAG,
    StateLayout,
    initial_state,
    make_inputs,
    output_names,
    output_row,
    output_table,
    pack_parameters,
    piston_pressure_at,
)
from wetclutch_core.parameters import ClutchParameters
from wetclutch_core.rosenbrock import (  # noqa: F401  (re-exported)
    COUNT_ACCEPTED,
    COUNT_JACOBIAN,
    COUNT_LU,
    COUNT_REJECTED,
    COUNT_RHS,
    COUNTER_NAMES,
    ERROR_EXPONENT,
    GAMMA,
    MIN_FACTOR,
    N_COUNTERS,
    STATUS_BUFFER_FULL,
    STATUS_DONE,
    STATUS_MESSAGES,
    STATUS_NON_FINITE,
    STATUS_STEP_TOO_SMALL,
    STATUS_TOO_MANY_STEPS,
    allocate_workspace,
    band_crossing,
    error_norm,
    integrate,
    next_step_factor,
    rosenbrock_stages,
)
from wetclutch_core.solver_options import (  # noqa: F401  (re-exported)
    MAX_RTOL,
    STICK_BAND_RESOLUTION,
    SolverOptions,
)


def counters_dict(counters: np.ndarray) -> dict[str, int]:
    """The solver counters by name."""
    return {name: int(counters[k]) for k, name in enumerate(COUNTER_NAMES)}


class SolverError(RuntimeError):
    """The integrator could not reach the requested time (the state is left at ``t``)."""

    def __init__(self, message: str, t: float) -> None:
        super().__init__(f"{message} at t = {t:.9g} s")
        self.t = t


# ---------------------------------------------------------------------------------------
# Python-level API
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class KernelSetup:
    """What both entry points (:class:`Stepper`, :func:`simulate`) hand to the kernels: the
    validated options, the state layout, the packed parameters and the tolerance vector."""

    params: ClutchParameters
    options: SolverOptions
    layout: StateLayout
    P: np.ndarray
    atol: np.ndarray

    @classmethod
    def build(cls, params: ClutchParameters, options: SolverOptions | None = None
              ) -> KernelSetup:
        options = options or SolverOptions()
        options.validate()
        layout = StateLayout(params.n_pairs)
        bands = ((params.spline_velocity_eps, params.slip_eps) if params.stick_friction
                 else (math.inf, math.inf))
        return cls(params, options, layout, pack_parameters(params),
                   options.atol_vector(layout, *bands))

    def kernel_arguments(self, max_steps: int | None = None) -> tuple:
        """The arguments of :func:`integrate` after U: P, rtol, atol, h_min, h_max, max_steps."""
        o = self.options
        return (self.P, o.rtol, self.atol, o.h_min, o.h_max,
                o.max_steps if max_steps is None else max_steps)

    def integrate(self, t: float, t_end: float, y: np.ndarray, h: float, U: np.ndarray,
                  counters: np.ndarray, rec_t: np.ndarray, rec_y: np.ndarray, n_rec: int,
                  max_steps: int | None = None) -> tuple[int, float, float, int]:
        """:func:`integrate` with this setup's parameters and options."""
        return integrate(t, t_end, y, h, U, *self.kernel_arguments(max_steps), counters, rec_t,
                         rec_y, n_rec)


@dataclass
class StepperState:
    """Everything that determines the stepper's future: copy it to replay bit-identically."""

    t: float
    y: np.ndarray
    h: float
    counters: np.ndarray
    #: piston pressure at t (the memory of the actuator lag, MODEL.md 11b); NaN: not recorded
    p_piston: float = math.nan
    #: the lag's closed form as held at t: piston pressure ``p_lag0`` at ``t_lag`` under the
    #: control pressure ``p_lag_control`` (restored as is when the restoring stepper holds the
    #: same control, so that the replay is bit-identical; NaN: not recorded)
    p_lag0: float = math.nan
    t_lag: float = math.nan
    p_lag_control: float = math.nan

    #: the fields that hold the actuator lag's memory (MODEL.md 11b)
    LAG_MEMORY = ("p_piston", "p_lag0", "t_lag", "p_lag_control")

    def copy(self) -> StepperState:
        return dataclasses.replace(self, y=self.y.copy(), counters=self.counters.copy())

    def forget_lag(self) -> None:
        """Clear the actuator lag's memory (NaN: not recorded)."""
        for name in self.LAG_MEMORY:
            setattr(self, name, math.nan)

    def to_document(self) -> dict[str, Any]:
        """Every field as JSON-ready data, floats as ``float.hex`` text (an exact round trip,
        also for NaN and inf); :meth:`from_document` is its inverse."""
        doc: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "y":
                doc[f.name] = [float(v).hex() for v in value]
            elif f.name == "counters":
                doc[f.name] = [int(c) for c in value]
            else:
                doc[f.name] = float(value).hex()
        return doc

    @classmethod
    def from_document(cls, doc: dict[str, Any]) -> StepperState:
        """The state :meth:`to_document` wrote (KeyError, ValueError or TypeError when ``doc``
        is not one)."""
        values: dict[str, Any] = {}
        for f in fields(cls):
            raw = doc[f.name]
            if f.name == "y":
                values[f.name] = np.array([float.fromhex(v) for v in raw])
            elif f.name == "counters":
                values[f.name] = np.array(raw, dtype=np.int64)
            else:
                values[f.name] = float.fromhex(raw)
        return cls(**values)


class Stepper:
    """Persistent integrator: ``advance(t_next)`` with inputs held over the step.

    Inputs (SI, ``interface.INPUTS``): control pressure [Pa], input speed [rad/s], oil
    temperature [K], and by the shaft mode (``interface.ShaftMode``) the output speed imposed
    by another model [rad/s] or the load torque on the output shaft [N m].
    :meth:`get_state` / :meth:`set_state` copy and restore the full solver state (time, state
    vector, next step size, counters) so that a restored stepper replays bit-identically.
    """

    def __init__(self, params: ClutchParameters, options: SolverOptions | None = None,
                 t0: float = 0.0) -> None:
        self.params = params
        self._setup = KernelSetup.build(params, options)
        self.options = self._setup.options
        self.layout = self._setup.layout
        self._P = self._setup.P
        self._kernel_arguments = self._setup.kernel_arguments()
        self._no_rec_t = np.empty(0)
        self._no_rec_y = np.empty((0, self.layout.size))
        self.state = StepperState(t0, initial_state(params), self.options.h_initial,
                                  np.zeros(N_COUNTERS, dtype=np.int64))
        nominal = nominal_inputs(params)
        self.inputs = make_inputs(nominal["p_control"], nominal["omega_in"], nominal["T_oil"],
                                  t_lag=t0)
        #: (arguments of the last set_inputs, its warnings, whether the speed is imposed)
        self._held: tuple = (None, (), False)
        self._out = np.empty(len(output_names(params.n_pairs)))

    @property
    def t(self) -> float:
        return self.state.t

    @property
    def y(self) -> np.ndarray:
        return self.state.y

    def set_inputs(self, p_control: float, omega_in: float, T_oil: float,
                   omega_out_ext: float = 0.0, *, T_load: float = 0.0,
                   shaft_mode: ShaftMode | int = ShaftMode.OWN) -> list[str]:
        """Hold these inputs (SI, names of ``interface.INPUTS``) from now on.

        ``shaft_mode`` (:class:`~wetclutch_core.interface.ShaftMode` or its code) says which of
        ``omega_out_ext`` / ``T_load`` is used; an unused one is ignored, whatever its value.
        Raises :class:`~wetclutch_core.interface.OperatingPointError` (a ValueError) naming
        every input outside the envelope, or a ValueError for an unknown shaft mode, and keeps
        the previous inputs then; returns the envelope's warnings.
        """
        given = (p_control, omega_in, T_oil, omega_out_ext, T_load, shaft_mode)
        if given == self._held[0]:  # a host holding its inputs: nothing to check again
            return list(self._held[1])
        mode = shaft_mode_of(shaft_mode)
        warnings = check_operating_point(
            {"p_control": p_control, "omega_in": omega_in, "T_oil": T_oil,
             "omega_out_ext": omega_out_ext, "T_load": T_load}, mode)
        # the actuator lag (MODEL.md 11b) continues from the piston pressure reached so far;
        # under the same control pressure its closed form is the same: keep its anchor
        if p_control == self.inputs[U_P0]:
            p_lag, t_lag = self.inputs[U_P_LAG0], self.inputs[U_T_LAG]
        else:
            p_lag, t_lag = piston_pressure_at(self.state.t, self.inputs, self._P), self.state.t
        self.inputs = make_inputs(p_control, omega_in, T_oil, omega_out_ext, p_slope=0.0,
                                  t_ref=0.0, T_load=T_load, shaft_mode=mode, p_lag0=p_lag,
                                  t_lag=t_lag)
        self._held = (given, tuple(warnings), mode == ShaftMode.IMPOSED_SPEED)
        return warnings

    def adopt_inputs(self, U: np.ndarray, given: dict[str, float]) -> None:
        """Hold ``U`` as the inputs that ``set_inputs(**given, shaft_mode=...)`` in the held
        shaft mode made (the compiled FMU step, ``fmu_step``, applies inputs itself: the
        stepper takes its result over without checking again)."""
        if U.shape != (N_INPUTS,):
            raise ValueError("adopt_inputs: U has the wrong size")
        mode = ShaftMode(int(U[U_SHAFT_MODE]))
        self.inputs = U
        key = (given["p_control"], given["omega_in"], given["T_oil"], given["omega_out_ext"],
               given["T_load"], mode)
        self._held = (key, (), mode == ShaftMode.IMPOSED_SPEED)

    @property
    def shaft_mode(self) -> ShaftMode:
        """The shaft mode of the held inputs."""
        return ShaftMode(int(self.inputs[U_SHAFT_MODE]))

    def advance(self, t_next: float) -> None:
        """Integrate to ``t_next`` with the held inputs; raise SolverError on failure.

        On failure the state stays at the last successful time (``self.t``).
        """
        st = self.state
        if not math.isfinite(t_next) or t_next < st.t:
            raise ValueError(f"advance: t_next = {t_next!r} must be finite and >= t = {st.t!r}")
        if self._held[2]:  # imposed speed: the output speed comes from outside
            st.y[self.layout.omega_out] = self.inputs[U_OMEGA_OUT_EXT]
        status, t, h, _ = integrate(st.t, t_next, st.y, st.h, self.inputs,
                                    *self._kernel_arguments, st.counters, self._no_rec_t,
                                    self._no_rec_y, 0)
        st.t = t
        st.h = h
        if status != STATUS_DONE:
            raise SolverError(STATUS_MESSAGES[status], t)

    def outputs(self) -> dict[str, float]:
        """The quantities of ``model.output_names`` at the current time."""
        output_row(self.state.t, self.state.y, self.inputs, self._P, self._out)
        return dict(zip(output_names(self.params.n_pairs), self._out.tolist(), strict=True))

    def output_vector(self) -> np.ndarray:
        """Like :meth:`outputs`, as the raw array (no dict built)."""
        output_row(self.state.t, self.state.y, self.inputs, self._P, self._out)
        return self._out

    def get_state(self) -> StepperState:
        state = self.state.copy()
        state.p_piston = piston_pressure_at(state.t, self.inputs, self._P)
        state.p_lag0, state.t_lag = float(self.inputs[U_P_LAG0]), float(self.inputs[U_T_LAG])
        state.p_lag_control = float(self.inputs[U_P0])
        return state

    def set_state(self, state: StepperState) -> None:
        if state.y.shape != (self.layout.size,):
            raise ValueError("state does not belong to this model (size mismatch)")
        if not (np.all(np.isfinite(state.y)) and math.isfinite(state.t)
                and math.isfinite(state.h) and state.h > 0):
            raise ValueError("state has a non-finite time, step size or state vector")
        self.state = state.copy()
        if math.isfinite(state.p_lag0) and state.p_lag_control == self.inputs[U_P0]:
            self.inputs = self.inputs.copy()  # the same control: the saved closed form
            self.inputs[U_P_LAG0] = state.p_lag0
            self.inputs[U_T_LAG] = state.t_lag
        elif math.isfinite(state.p_piston):  # re-anchor the actuator lag at the restored time
            self.inputs = self.inputs.copy()
            self.inputs[U_P_LAG0] = state.p_piston
            self.inputs[U_T_LAG] = state.t
        # the live state keeps no lag memory of its own (the held inputs do): a later
        # rollback to a snapshot of it must not bring back this state's anchor
        self.state.forget_lag()

    def reset(self) -> None:
        """Back to the initial state and nominal inputs."""
        self.__init__(self.params, self.options, 0.0)

    @property
    def counters(self) -> dict[str, int]:
        return counters_dict(self.state.counters)


@dataclass
class SimulationResult:
    """Time series at every accepted step, with the scenario and solver statistics."""

    params: ClutchParameters
    scenario: object
    times: np.ndarray
    states: np.ndarray
    outputs: np.ndarray
    output_names: list[str]
    counters: dict[str, int]
    wall_time_s: float  # solver only (integration), without compilation / cache load
    startup_time_s: float = 0.0  # JIT compilation or cache load in this call (first call only)
    #: the process's CPU time over the same span as wall_time_s (time.process_time): on a
    #: machine shared with other jobs it does not count the time the process waited for a core
    cpu_time_s: float = math.nan
    #: where the scenario's inputs lie outside the range of a law (interface envelope)
    warnings: list[str] = field(default_factory=list)
    #: the metrics' per-step trace of a run recorded at an output interval (None: ``times``
    #: are the solver's steps themselves); metrics.compute_metrics reads it
    trace: MetricTrace | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.times
        try:
            return self.outputs[:, self.output_names.index(name)]
        except ValueError:
            raise KeyError(f"no output {name!r}; available: time, "
                           f"{', '.join(self.output_names)}") from None

    def gaps(self) -> np.ndarray:
        """(n_times, n+1) array of the gaps h_0..h_n [m]."""
        i = self.output_names.index("gap_0")
        return self.outputs[:, i:i + self.params.n_pairs + 1]

    def to_csv(self, path, columns: list[str] | None = None) -> None:
        """Write ``time`` and the outputs to CSV atomically (temp file, then rename)."""
        from wetclutch_core.io import write_csv_atomic

        names = columns or self.output_names
        data = np.column_stack([self.times] + [self[n] for n in names])
        write_csv_atomic(path, ["time"] + list(names), data)


#: with ``progress``, the integrator hands control back at least every this many recorded
#: steps (a buffer-full return, which resumes exactly: the results do not change)
PROGRESS_STEPS = 1000


def _output_times(t0: float, t1: float, dt: float) -> list[float]:
    """The multiples of ``dt`` inside ``(t0, t1)``, then ``t1``; none within 1e-9 s (relative
    to t1) of either end: 230 * 0.01 = 2.3000000000000003 is the breakpoint 2.3, not a row
    of its own after it."""
    tol = 1e-9 * max(1.0, abs(t1))
    first, last = math.floor(t0 / dt) + 1, math.ceil(t1 / dt)
    inside = [k * dt for k in range(first, last) if t0 + tol < k * dt < t1 - tol]
    return [*inside, t1]


def simulate(params: ClutchParameters, scenario, options: SolverOptions | None = None,
             progress=None, output_interval: float | None = None) -> SimulationResult:
    """Simulate a scenario (``scenarios.Scenario``) from the paper's initial state.

    The control-pressure schedule is piecewise linear; the integrator is restarted at every
    breakpoint so that no step straddles a kink.  Every accepted step is recorded, or, with
    ``output_interval`` [s], only the states at ``0, dt, 2 dt, ...`` and at the breakpoints
    (the integrator stops at each of them, as a co-simulation master's communication points;
    memory then grows with ``t_end / dt``, not with the solver's steps).  ``progress``
    (optional callable) receives the simulated time after each segment and at least every
    :data:`PROGRESS_STEPS` steps.
    """
    setup = KernelSetup.build(params, options)
    scenario.validate()
    if output_interval is not None and not (math.isfinite(output_interval)
                                            and output_interval > 0):
        raise ValueError(f"output_interval = {output_interval!r} s: must be finite and > 0")
    layout = setup.layout
    y = initial_state(params)
    counters = np.zeros(N_COUNTERS, dtype=np.int64)
    capacity = 4096
    rec_t = np.empty(capacity)
    rec_y = np.empty((capacity, layout.size))
    rec_u = np.empty((capacity, N_INPUTS))
    rec_t[0] = 0.0
    rec_y[0] = y
    n_rec = 1
    t = 0.0
    h = setup.options.h_initial
    startup0 = time.perf_counter()
    # a zero-length call compiles (or loads from the cache) every kernel before the clock
    # starts, so that wall_time_s measures the integration alone
    setup.integrate(0.0, 0.0, y.copy(), h, make_inputs(0.0, 0.0, 300.0),
                    np.zeros(N_COUNTERS, dtype=np.int64), rec_t, rec_y, 0, max_steps=1)
    output_table(rec_t[:0], rec_y[:0], rec_u[:0], setup.P, np.empty((0, len(output_names(1)))))
    startup = time.perf_counter() - startup0
    wall0 = time.perf_counter()
    cpu0 = time.process_time()
    p_lag = 0.0  # piston pressure at the start of each segment (actuator lag, MODEL.md 11b)
    step_t = np.empty(TRACE_CHUNK)
    step_y = np.empty((TRACE_CHUNK, layout.size))
    trace_parts: list[MetricTrace] = []
    for t0, t1, p0, slope in scenario.segments():
        U = make_inputs(p0, scenario.omega_in, scenario.T_oil, p_slope=slope, t_ref=t0,
                        p_lag0=p_lag, t_lag=t0)
        if n_rec == 1:
            rec_u[0] = U
        if output_interval is not None and not trace_parts:  # the initial state
            trace_parts.append(_trace_chunk(setup, rec_t[:1], rec_y[:1], U))
        start = n_rec
        stops = [t1] if output_interval is None else _output_times(t0, t1, output_interval)
        for stop in stops:
            while True:
                if output_interval is not None:  # record the stop only (below)
                    # every step goes to the metrics' trace (in chunks), not to the record
                    status, t, h, n_step = setup.integrate(t, stop, y, h, U, counters,
                                                           step_t, step_y, 0)
                    if n_step:
                        trace_parts.append(_trace_chunk(setup, step_t[:n_step],
                                                        step_y[:n_step], U))
                    if status == STATUS_BUFFER_FULL:
                        continue  # the chunk was full: go on from its last step
                    if status == STATUS_DONE and n_rec >= capacity:
                        status = STATUS_BUFFER_FULL
                    elif status == STATUS_DONE:
                        rec_t[n_rec], rec_y[n_rec] = t, y
                        n_rec += 1
                else:
                    # with progress: a buffer that seems full every PROGRESS_STEPS steps
                    limit = min(capacity, n_rec + PROGRESS_STEPS) if progress else capacity
                    status, t, h, n_rec = setup.integrate(t, stop, y, h, U, counters,
                                                          rec_t[:limit], rec_y[:limit], n_rec)
                    if status == STATUS_BUFFER_FULL and n_rec < capacity:
                        progress(t)
                        continue
                rec_u[start:n_rec] = U
                start = n_rec
                if status == STATUS_BUFFER_FULL:
                    capacity *= 2
                    rec_t = np.resize(rec_t, capacity)
                    rec_y = np.resize(rec_y, (capacity, layout.size))
                    rec_u = np.resize(rec_u, (capacity, N_INPUTS))
                    continue
                if status != STATUS_DONE:
                    raise SolverError(STATUS_MESSAGES[status], t)
                break
            if progress is not None and output_interval is not None:
                progress(t)
        p_lag = piston_pressure_at(t1, U, setup.P)
        if progress is not None:
            progress(t)
    wall = time.perf_counter() - wall0
    cpu = time.process_time() - cpu0
    times = rec_t[:n_rec].copy()
    states = rec_y[:n_rec].copy()
    names = output_names(params.n_pairs)
    out = np.empty((n_rec, len(names)))
    output_table(times, states, rec_u[:n_rec], setup.P, out)
    trace = MetricTrace.concatenate(trace_parts) if output_interval is not None else None
    return SimulationResult(params, copy.copy(scenario), times, states, out, names,
                            counters_dict(counters), wall, startup,
                            warnings=scenario.envelope_warnings(), trace=trace, cpu_time_s=cpu)


#: steps per chunk of the metrics' trace of a run with an output interval
TRACE_CHUNK = 2048


def _trace_chunk(setup: KernelSetup, times: np.ndarray, states: np.ndarray,
                 U: np.ndarray) -> MetricTrace:
    """The metrics' trace (metrics.MetricTrace) of a chunk of accepted steps under inputs U."""
    names = output_names(setup.params.n_pairs)
    out = np.empty((len(times), len(names)))
    output_table(times, states, np.repeat(U[None, :], len(times), axis=0), setup.P, out)
    return MetricTrace.from_rows(times.copy(), out, names, states, setup.params.n_pairs)
