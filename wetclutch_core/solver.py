"""The stiff solver: a compiled, adaptive, L-stable Rosenbrock method (Shampine's ode23s).

Why Rosenbrock: the squeeze films make the problem extremely stiff (film damping over plate
mass reaches 1e9..1e12 1/s at small gaps) and strongly nonlinear; a linearly implicit method
needs no Newton iteration, so a step costs exactly one Jacobian, one LU factorisation, three
right-hand sides and three solves, and cannot fail to converge.  The 2nd-order solution is
L-stable, the embedded 3rd-order estimate drives the step size.

Contract of one step (Shampine & Reichelt 1997, d = 1/(2 + sqrt 2), e32 = 6 + sqrt 2)::

    W  = I - h d J,          T = df/dt
    k1 = W^-1 (F0 + h d T),  F1 = f(t + h/2, y + h k1 / 2)
    k2 = W^-1 (F1 - k1) + k1,  y_new = y + h k2,  F2 = f(t + h, y_new)
    k3 = W^-1 (F2 - e32 (k2 - F1) - 2 (k1 - F0) + h d T)
    err = h (k1 - 2 k2 + k3) / 6

W is never formed: x' = v holds exactly, so W k = b reduces to an (n+2)-square system in
(k_v, k_w) (``model`` returns the Jacobian in those blocks): a banded block (half-width 2, the
wave springs' reach) bordered by the shaft's row and column, solved by a banded LU with partial
pivoting and a Schur complement, O(n) per step.  The energy quadratures are taken explicitly
(their Jacobian rows set to zero), which makes them a midpoint rule.

Error control: a step is accepted when max_i |err_i| / (atol_i + rtol max(|y_i|, |y_new,i|))
<= 1.  The absolute tolerances are per kind of state (SolverOptions).  Counters of right-hand
side evaluations, Jacobians, LU factorisations and accepted/rejected steps are kept.

Two entry points: :class:`Stepper` (``advance(t_next)`` with inputs held, full state copy and
restore) and :func:`simulate` (a whole scenario, recorded at every accepted step).
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, fields

import numpy as np
from numba import njit

from wetclutch_core.interface import ShaftMode, check_operating_point
from wetclutch_core.model import (
    N_INPUTS,
    U_OMEGA_OUT_EXT,
    U_SHAFT_MODE,
    StateLayout,
    evaluate,
    initial_state,
    make_inputs,
    output_names,
    output_row,
    output_table,
    pack_parameters,
    resolve_shaft_mode,
)
from wetclutch_core.parameters import ClutchParameters

D_GAMMA = 1.0 / (2.0 + math.sqrt(2.0))
E32 = 6.0 + math.sqrt(2.0)

# integrator status codes
STATUS_DONE = 0
STATUS_BUFFER_FULL = 1
STATUS_STEP_TOO_SMALL = 2
STATUS_TOO_MANY_STEPS = 3
STATUS_NON_FINITE = 4
STATUS_MESSAGES = {
    STATUS_DONE: "done",
    STATUS_BUFFER_FULL: "recording buffer full",
    STATUS_STEP_TOO_SMALL: "step size fell below h_min",
    STATUS_TOO_MANY_STEPS: "too many steps",
    STATUS_NON_FINITE: "state became non-finite",
}

# counter indices
C_RHS, C_JAC, C_LU, C_ACCEPTED, C_REJECTED = range(5)
N_COUNTERS = 5


class SolverError(RuntimeError):
    """The integrator could not reach the requested time (the state is left at ``t``)."""

    def __init__(self, message: str, t: float) -> None:
        super().__init__(f"{message} at t = {t:.9g} s")
        self.t = t


MAX_RTOL = 1e-2


@dataclass(frozen=True)
class SolverOptions:
    """Tolerances and step limits of the Rosenbrock solver.

    Defaults were chosen by convergence study (README, tests/test_solver.py): the engagement
    time changes by < 0.1 % when rtol and every atol are made 100x tighter.
    """

    rtol: float = 1e-4
    atol_x: float = 1e-9  # m, displacements (gaps are O(10 um) when engaged)
    atol_v: float = 1e-5  # m/s, axial velocities
    atol_omega: float = 1e-3  # rad/s, output shaft speed
    atol_energy: float = 1e-2  # J, energy quadratures
    h_initial: float = 1e-6  # s
    h_min: float = 1e-14  # s
    h_max: float = 0.02  # s
    max_steps: int = 5_000_000

    def tightened(self, factor: float) -> SolverOptions:
        """All tolerances divided by ``factor``."""
        return SolverOptions(
            rtol=self.rtol / factor, atol_x=self.atol_x / factor, atol_v=self.atol_v / factor,
            atol_omega=self.atol_omega / factor, atol_energy=self.atol_energy / factor,
            h_initial=self.h_initial, h_min=self.h_min, h_max=self.h_max,
            max_steps=self.max_steps)

    def validate(self) -> None:
        problems = [f"{f.name} = {getattr(self, f.name)!r} must be a finite number > 0"
                    for f in fields(self)
                    if not (math.isfinite(getattr(self, f.name)) and getattr(self, f.name) > 0)]
        if not problems and self.h_min >= self.h_max:
            problems.append("h_min must be smaller than h_max")
        if not problems and self.rtol > MAX_RTOL:
            problems.append(f"rtol = {self.rtol!r} must be <= {MAX_RTOL:g} (looser tolerances "
                            "give wrong metrics, e.g. engagement 2.1 s instead of 0.5 s at 1)")
        if problems:
            raise ValueError("solver options: " + "; ".join(problems))

    def atol_vector(self, layout: StateLayout) -> np.ndarray:
        atol = np.empty(layout.size)
        atol[layout.x] = self.atol_x
        atol[layout.v] = self.atol_v
        atol[layout.omega_out] = self.atol_omega
        atol[layout.quadratures] = self.atol_energy
        return atol


# ---------------------------------------------------------------------------------------
# compiled linear algebra and the stepping loop
# ---------------------------------------------------------------------------------------
#: half-bandwidth of the reduced matrix: wave springs couple element i to i +- 2
BAND = 2


@njit(cache=True)
def band_lu_factor(A, piv, kl, ku):
    """In-place LU with partial pivoting of a banded matrix held in dense storage.

    A has kl sub- and ku super-diagonals; row interchanges fill in up to kl + ku above the
    diagonal, which the caller must have zeroed.  Multipliers of step k stay in column k
    (applied progressively by :func:`band_lu_solve`, as LAPACK's gbtrf/gbtrs).  O(m kl (kl+ku)).
    Returns False if a pivot is zero or not finite.
    """
    m = A.shape[0]
    for k in range(m):
        i_max = min(k + kl, m - 1)
        p = k
        best = abs(A[k, k])
        for i in range(k + 1, i_max + 1):
            a = abs(A[i, k])
            if a > best:
                best = a
                p = i
        piv[k] = p
        if best == 0.0 or not np.isfinite(best):
            return False
        j_max = min(k + kl + ku, m - 1)
        if p != k:
            for j in range(k, j_max + 1):
                tmp = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = tmp
        inv = 1.0 / A[k, k]
        for i in range(k + 1, i_max + 1):
            A[i, k] *= inv
            lik = A[i, k]
            if lik != 0.0:
                for j in range(k + 1, j_max + 1):
                    A[i, j] -= lik * A[k, j]
    return True


@njit(cache=True)
def band_lu_solve(A, piv, b, kl, ku):
    """Solve A x = b in place with the factors of :func:`band_lu_factor`."""
    m = A.shape[0]
    for k in range(m):
        p = piv[k]
        if p != k:
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
        for i in range(k + 1, min(k + kl, m - 1) + 1):
            b[i] -= A[i, k] * b[k]
    for i in range(m - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, min(i + kl + ku, m - 1) + 1):
            s -= A[i, j] * b[j]
        b[i] = s / A[i, i]


@njit(cache=True)
def _factor_w(hd, Jvx, Jvv, Jvw, Jwx, J_ww, M, piv, z, r, schur):
    """Factor the reduced W = I - h d J on (k_v, k_w) (see module docstring)::

        [[A, u], [r, d]],  A = I - hd Jvv - hd^2 Jvx (banded),  u = -hd Jvw,
        r = -hd^2 Jwx,  d = 1 - hd J_ww,

    by a banded LU of A and the bordering: z = A^-1 u, schur = d - r z.
    """
    ne = Jvx.shape[0]
    hd2 = hd * hd
    for i in range(ne):
        for j in range(max(0, i - BAND), min(ne, i + 3 * BAND + 1)):
            M[i, j] = 0.0  # band plus the fill-in of pivoting
        for j in range(max(0, i - BAND), min(ne, i + BAND + 1)):
            M[i, j] = -hd * Jvv[i, j] - hd2 * Jvx[i, j]
        M[i, i] += 1.0
        z[i] = -hd * Jvw[i]
        r[i] = -hd2 * Jwx[i]
    if not band_lu_factor(M, piv, BAND, BAND):
        return False
    band_lu_solve(M, piv, z, BAND, BAND)
    s = 1.0 - hd * J_ww
    for i in range(ne):
        s -= r[i] * z[i]
    schur[0] = s
    return s != 0.0 and np.isfinite(s)


@njit(cache=True)
def _solve_w(hd, Jvx, Jwx, M, piv, z, r, schur, b, out, rhs):
    """out = W^-1 b using the factors of :func:`_factor_w`; x and quadrature rows explicit."""
    ne = Jvx.shape[0]
    e = b[2 * ne]
    for i in range(ne):
        s = b[ne + i]
        for j in range(max(0, i - BAND), min(ne, i + BAND + 1)):
            s += hd * Jvx[i, j] * b[j]
        rhs[i] = s
        e += hd * Jwx[i] * b[i]
    band_lu_solve(M, piv, rhs, BAND, BAND)
    for i in range(ne):
        e -= r[i] * rhs[i]
    k_w = e / schur[0]
    for i in range(ne):
        k_v = rhs[i] - z[i] * k_w
        out[ne + i] = k_v
        out[i] = b[i] + hd * k_v
    out[2 * ne] = k_w
    for i in range(2 * ne + 1, b.shape[0]):
        out[i] = b[i]


@njit(cache=True)
def integrate(t, t_end, y, h, U, P, rtol, atol, h_min, h_max, max_steps, counters,
              rec_t, rec_y, n_rec):
    """Advance y (in place) from t to t_end with inputs U held; optionally record steps.

    Returns (status, t, h_next, n_rec).  On any status other than done, y and t are those of
    the last accepted step, so the caller may resume or report.
    """
    N = y.shape[0]
    n = int(P[0])
    ne = n + 1
    Jvx = np.empty((ne, ne))
    Jvv = np.empty((ne, ne))
    Jvw = np.empty(ne)
    Jwx = np.empty(ne)
    M = np.zeros((ne, ne))
    piv = np.empty(ne, dtype=np.int64)
    z = np.empty(ne)
    border = np.empty(ne)
    schur = np.empty(1)
    ws = np.empty(4 * ne)
    F0 = np.empty(N)
    F1 = np.empty(N)
    F2 = np.empty(N)
    k1 = np.empty(N)
    k2 = np.empty(N)
    k3 = np.empty(N)
    ys = np.empty(N)
    b = np.empty(N)
    rhs = np.empty(ne)
    capacity = rec_t.shape[0]
    steps = 0
    if h > h_max:
        h = h_max
    if t_end - t <= 0.0:
        return STATUS_DONE, t, h, n_rec
    # runtime booleans, not literals: numba compiles one specialisation of evaluate, not two
    with_jacobian = ne > 0
    without_jacobian = not with_jacobian
    J_ww, dfdt = evaluate(t, y, U, P, F0, with_jacobian, Jvx, Jvv, Jvw, Jwx, ws)
    counters[C_RHS] += 1
    counters[C_JAC] += 1
    need_jac = False
    rejected_before = False
    while True:
        remaining = t_end - t
        if remaining <= 1e-15 * max(1.0, abs(t_end)):
            return STATUS_DONE, t_end, h, n_rec
        if steps >= max_steps:
            return STATUS_TOO_MANY_STEPS, t, h, n_rec
        if capacity > 0 and n_rec >= capacity:
            return STATUS_BUFFER_FULL, t, h, n_rec
        h_try = h
        last = False
        if h_try >= remaining:
            h_try = remaining
            last = True
        elif 2.0 * h_try > remaining:
            h_try = 0.5 * remaining  # two equal steps rather than a step and a sliver
        if need_jac:
            J_ww, dfdt = evaluate(t, y, U, P, F0, with_jacobian, Jvx, Jvv, Jvw, Jwx, ws)
            counters[C_RHS] += 1
            counters[C_JAC] += 1
            need_jac = False
        hd = h_try * D_GAMMA
        counters[C_LU] += 1
        ok = _factor_w(hd, Jvx, Jvv, Jvw, Jwx, J_ww, M, piv, z, border, schur)
        err = math.inf
        if ok:
            for i in range(N):
                b[i] = F0[i]
            b[ne] += hd * dfdt  # explicit time dependence: the piston row only
            _solve_w(hd, Jvx, Jwx, M, piv, z, border, schur, b, k1, rhs)
            for i in range(N):
                ys[i] = y[i] + 0.5 * h_try * k1[i]
            evaluate(t + 0.5 * h_try, ys, U, P, F1, without_jacobian, Jvx, Jvv, Jvw, Jwx, ws)
            for i in range(N):
                b[i] = F1[i] - k1[i]
            _solve_w(hd, Jvx, Jwx, M, piv, z, border, schur, b, k2, rhs)
            for i in range(N):
                k2[i] += k1[i]
                ys[i] = y[i] + h_try * k2[i]
            evaluate(t + h_try, ys, U, P, F2, without_jacobian, Jvx, Jvv, Jvw, Jwx, ws)
            for i in range(N):
                b[i] = F2[i] - E32 * (k2[i] - F1[i]) - 2.0 * (k1[i] - F0[i])
            b[ne] += hd * dfdt
            _solve_w(hd, Jvx, Jwx, M, piv, z, border, schur, b, k3, rhs)
            counters[C_RHS] += 2
            err = 0.0
            for i in range(N):
                e = h_try / 6.0 * (k1[i] - 2.0 * k2[i] + k3[i])
                scale = atol[i] + rtol * max(abs(y[i]), abs(ys[i]))
                r = abs(e) / scale
                if not (r <= err):  # also catches NaN
                    err = r if math.isfinite(r) else math.inf
        steps += 1
        if err <= 1.0:
            t = t_end if last else t + h_try
            for i in range(N):
                y[i] = ys[i]
            counters[C_ACCEPTED] += 1
            need_jac = True
            if capacity > 0:
                rec_t[n_rec] = t
                for i in range(N):
                    rec_y[n_rec, i] = y[i]
                n_rec += 1
            factor = 5.0 if err == 0.0 else min(5.0, 0.9 * err ** (-1.0 / 3.0))
            if rejected_before:
                factor = min(factor, 1.0)  # no growth right after a rejection (Hairer-Wanner)
            rejected_before = False
            h_new = h_try * factor
            if not last or h_new < h:
                h = h_new
            if h > h_max:
                h = h_max
            if last:
                return STATUS_DONE, t, h, n_rec
        else:
            counters[C_REJECTED] += 1
            repeated = rejected_before
            rejected_before = True
            if math.isfinite(err):
                factor = max(0.2, 0.9 * err ** (-1.0 / 3.0))
                if repeated:
                    # repeated rejection: the h^3 model of the estimate has failed (a stiff
                    # transient after an input step); cut harder
                    factor = min(factor, 0.1)
                h = h_try * factor
            else:
                h = h_try * 0.25
            if h < h_min:
                if not math.isfinite(err):
                    return STATUS_NON_FINITE, t, h, n_rec
                return STATUS_STEP_TOO_SMALL, t, h, n_rec


# ---------------------------------------------------------------------------------------
# Python-level API
# ---------------------------------------------------------------------------------------
@dataclass
class StepperState:
    """Everything that determines the stepper's future: copy it to replay bit-identically."""

    t: float
    y: np.ndarray
    h: float
    counters: np.ndarray

    def copy(self) -> StepperState:
        return StepperState(self.t, self.y.copy(), self.h, self.counters.copy())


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
        self.options = options or SolverOptions()
        self.options.validate()
        self.layout = StateLayout(params.n_pairs)
        self._P = pack_parameters(params)
        self._atol = self.options.atol_vector(self.layout)
        self._no_rec_t = np.empty(0)
        self._no_rec_y = np.empty((0, self.layout.size))
        self.state = StepperState(t0, initial_state(params), self.options.h_initial,
                                  np.zeros(N_COUNTERS, dtype=np.int64))
        self.inputs = make_inputs(params.p_max_nominal, params.omega_in_nominal,
                                  params.T_oil_nominal)
        self._out = np.empty(len(output_names(params.n_pairs)))

    @property
    def t(self) -> float:
        return self.state.t

    @property
    def y(self) -> np.ndarray:
        return self.state.y

    def set_inputs(self, p_control: float, omega_in: float, T_oil: float,
                   omega_out_ext: float = 0.0, external_shaft: bool = False, *,
                   T_load: float = 0.0, shaft_mode: ShaftMode | None = None) -> list[str]:
        """Hold these inputs (SI, names of ``interface.INPUTS``) from now on.

        ``shaft_mode`` (default ``OWN``, or ``IMPOSED_SPEED`` when ``external_shaft``) says
        which of ``omega_out_ext`` / ``T_load`` is used; an unused one is ignored, whatever its
        value.  Raises :class:`~wetclutch_core.interface.OperatingPointError` (a ValueError)
        naming every input outside the envelope, and keeps the previous inputs then; returns
        the envelope's warnings.
        """
        mode = resolve_shaft_mode(shaft_mode, external_shaft)
        warnings = check_operating_point(
            {"p_control": p_control, "omega_in": omega_in, "T_oil": T_oil,
             "omega_out_ext": omega_out_ext, "T_load": T_load}, mode)
        self.inputs = make_inputs(p_control, omega_in, T_oil, omega_out_ext, p_slope=0.0,
                                  t_ref=0.0, T_load=T_load, shaft_mode=mode)
        return warnings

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
        if self.shaft_mode == ShaftMode.IMPOSED_SPEED:  # the output speed comes from outside
            st.y[self.layout.omega_out] = self.inputs[U_OMEGA_OUT_EXT]
        o = self.options
        status, t, h, _ = integrate(st.t, t_next, st.y, st.h, self.inputs, self._P, o.rtol,
                                    self._atol, o.h_min, o.h_max, o.max_steps, st.counters,
                                    self._no_rec_t, self._no_rec_y, 0)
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
        return self.state.copy()

    def set_state(self, state: StepperState) -> None:
        if state.y.shape != (self.layout.size,):
            raise ValueError("state does not belong to this model (size mismatch)")
        if not (np.all(np.isfinite(state.y)) and math.isfinite(state.t)
                and math.isfinite(state.h) and state.h > 0):
            raise ValueError("state has a non-finite time, step size or state vector")
        self.state = state.copy()

    def reset(self) -> None:
        """Back to the initial state and nominal inputs."""
        self.__init__(self.params, self.options, 0.0)

    @property
    def counters(self) -> dict[str, int]:
        c = self.state.counters
        return {"rhs_evaluations": int(c[C_RHS]), "jacobian_evaluations": int(c[C_JAC]),
                "lu_factorizations": int(c[C_LU]), "accepted_steps": int(c[C_ACCEPTED]),
                "rejected_steps": int(c[C_REJECTED])}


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


def simulate(params: ClutchParameters, scenario, options: SolverOptions | None = None,
             progress=None) -> SimulationResult:
    """Simulate a scenario (``scenarios.Scenario``) from the paper's initial state.

    The control-pressure schedule is piecewise linear; the integrator is restarted at every
    breakpoint so that no step straddles a kink.  Every accepted step is recorded.
    ``progress`` (optional callable) receives the simulated time after each segment.
    """
    options = options or SolverOptions()
    options.validate()
    scenario.validate()
    layout = StateLayout(params.n_pairs)
    P = pack_parameters(params)
    atol = options.atol_vector(layout)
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
    h = options.h_initial
    startup0 = time.perf_counter()
    # a zero-length call compiles (or loads from the cache) every kernel before the clock
    # starts, so that wall_time_s measures the integration alone
    integrate(0.0, 0.0, y.copy(), h, make_inputs(0.0, 0.0, 300.0), P, options.rtol, atol,
              options.h_min, options.h_max, 1, np.zeros(N_COUNTERS, dtype=np.int64),
              rec_t, rec_y, 0)
    output_table(rec_t[:0], rec_y[:0], rec_u[:0], P, np.empty((0, len(output_names(1)))))
    startup = time.perf_counter() - startup0
    wall0 = time.perf_counter()
    for t0, t1, p0, slope in scenario.segments():
        U = make_inputs(p0, scenario.omega_in, scenario.T_oil, p_slope=slope, t_ref=t0)
        if n_rec == 1:
            rec_u[0] = U
        start = n_rec
        while True:
            status, t, h, n_rec = integrate(t, t1, y, h, U, P, options.rtol, atol,
                                            options.h_min, options.h_max, options.max_steps,
                                            counters, rec_t, rec_y, n_rec)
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
        if progress is not None:
            progress(t)
    wall = time.perf_counter() - wall0
    times = rec_t[:n_rec].copy()
    states = rec_y[:n_rec].copy()
    names = output_names(params.n_pairs)
    out = np.empty((n_rec, len(names)))
    output_table(times, states, rec_u[:n_rec], P, out)
    c = counters
    stats = {"rhs_evaluations": int(c[C_RHS]), "jacobian_evaluations": int(c[C_JAC]),
             "lu_factorizations": int(c[C_LU]), "accepted_steps": int(c[C_ACCEPTED]),
             "rejected_steps": int(c[C_REJECTED])}
    return SimulationResult(params, copy.copy(scenario), times, states, out, names, stats, wall,
                            startup)
