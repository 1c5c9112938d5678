"""The driveline beyond the clutch as an FMI 2.0 Co-Simulation slave (pythonfmu), pure Python:
a torsionally compliant shaft from the clutch hub to the load inertia.

Physics (docs/COSIMULATION.md; the paper's output shaft, MODEL.md 5, split at a real shaft):

    theta' = w_h - w,     T_shaft = k theta + c (w_h - w)
    I_load w' = T_shaft - T_r sgn(w) - c_v w,     sgn(w) = tanh(w / shaft_speed_eps),   phi' = w

``w_h`` is the input ``omega_hub`` (the clutch FMU's output-shaft speed ``omega_out``), held over
each communication step (canInterpolateInputs = false); the output ``torque`` = T_shaft at the
communication point, ``torque_mean`` = int T_shaft dt / h over the last step, the load torque
the clutch hub should hold over the next step (the clutch's input ``T_load``): the hub is then
braked by exactly the impulse the load was pushed with, where the end value would hand over a
torque off by about c a h / 2 in steady acceleration a (docs/COSIMULATION.md).  With
I_hub + I_load = I_f the rigid limit k -> inf is the clutch's monolithic shaft.  Energy
bookkeeping: ``W_drive`` = int T_shaft w_h dt (work received from the hub), ``W_res`` =
int (T_r sgn(w) + c_v w) w dt, ``W_damp`` = int c (w_h - w)^2 dt; ``kinetic_energy`` +
``spring_energy`` = I_load w^2/2 + k theta^2/2 = W_drive - W_res - W_damp + its start value.

Coupling (docs/COSIMULATION.md, "Coupling"): with the clutch's hub model connected
(``hub_torque``, ``hub_damping``, ``hub_inertia``, ``hub_slip``, ``hub_time``,
``hub_load_torque``) the shaft is driven over a step by the hub's predicted mean speed instead
of ``omega_hub``, and ``torque_coupling`` is the load torque for the hub's next step that solves
the linearly implicit interface equation (:func:`coupling_torque`): stable at any step of a
Jacobi or Gauss-Seidel master (``wetclutch_core.cosim.stability``).  A step larger than the
coupling supports (:data:`COUPLING_FILE`, written at build time) is refused with fmi2Error.

Integration: in closed form (:func:`linear_exact_advance`): the shaft with its loss linearised
at the step's start is linear with constant coefficients, so the step and every quadrature are
sums of exponentials of the 2x2 system's eigenvalues, taken in one piece where an a-priori
bound puts the linearisation error below a tenth of the tolerance (the load spinning or held at
standstill: nearly every step), else in step-doubled exponential Rosenbrock-Euler substeps (the
break-away).  Where that does not reach the tolerance within its substep budget, the
L-stable two-stage Rosenbrock method ROS2 (Verwer et al., SIAM J. Sci.
Comput. 20, 1999; gamma = 1 + 1/sqrt 2) with its embedded first-order solution for step-size
control (the step factor and its SAFETY / MIN_FACTOR / MAX_FACTOR are the core solver's,
``wetclutch_core/step_control.py``, shipped in the FMU as ``wetclutch_step_control.py``), on
(theta, w) with the exact 2x2 Jacobian, takes the step; the angle and the work integrals are
quadratures (the lower-triangular rows of the Jacobian).  L-stability matters at standstill,
where d(T_r sgn)/dw = T_r / shaft_speed_eps makes the load equation stiff (lambda ~ -2e5 1/s).

Contract like the clutch FMU (docs/FMU.md): no Python exception escapes (pythonfmu would turn
it into fmi2Fatal); a doStep the FMI state machine forbids (bad step size, wrong communication
point, wrong mode) is logged with status fmi2Error, one that cannot be taken (non-finite input,
integration failure) with fmi2Discard, the state staying at the step's start; invalid sets are
logged with status fmi2Error and ignored (the project's binary returns these statuses).  FMU
state (get/set/serialize) is every value plus the integrator state; restoring replays
bit-identically.  Serialization is JSON with ``float.hex`` numbers.  The FMI layer (mode checks,
get/set dispatch, communication-point checks, state framing) is
``wetclutch_fmu_common.ProjectSlave``, shared with the clutch FMU.
"""

from __future__ import annotations

import cmath
import json
import math
from pathlib import Path
from typing import Any

from wetclutch_fmu_common import (
    MODE_STEP,
    TIME_MATCH_RTOL,
    CatalogueVariable,
    ProjectSlave,
    RealVariablesOnly,
    hex_floats,
    standard_log_categories,
)

try:  # the copy of wetclutch_core/step_control.py that build_fmu.py puts into the resources
    from wetclutch_step_control import next_step_factor
except ImportError:  # run from fmu_src/ (the build, the tests)
    from wetclutch_core.step_control import next_step_factor

MODEL_IDENTIFIER = "drivetrain_inertia"
HERE = Path(__file__).resolve().parent
#: Written by build_fmu.py into the FMU's resources: the declaration and start value of every
#: shaft parameter (wetclutch_core.cosim.driveline.drivetrain_declarations of the project's
#: default clutch set; name -> start, unit, description, tunable, positive).
DEFAULTS_FILE = "drivetrain_inertia_defaults.json"
STATE_FORMAT = "drivetrain-shaft-fmu-state"
STATE_VERSION = 4
#: ROS2 coefficient gamma = 1 + 1/sqrt(2) (L-stable choice).
ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
#: Step-size exponent: the embedded (Euler) error estimate of ROS2 is O(h^2).
ERROR_EXPONENT = -0.5
#: Largest number of substeps in one communication step before the step is discarded.
MAX_SUBSTEPS = 100_000
#: Strictly positive lower bounds are written as this tiny FMI min (FMI has no open bound).
POSITIVE_MIN = 1e-12
#: Written by build_fmu.py: the largest communication steps the coupling supports (from the
#: stability analysis wetclutch_core.cosim.stability of the default system): with the hub
#: model connected and with the hub speed alone.
COUPLING_FILE = "drivetrain_inertia_coupling.json"


def coupling_limits() -> dict[str, float]:
    """``{"max_step_hub_model", "max_step_speed_only"}`` [s]: the build-time file, else the
    stability analysis of the default system (run from fmu_src/: the build, the tests)."""
    path = HERE / COUPLING_FILE
    if path.is_file():
        data = json.loads(path.read_text(encoding="utf-8"))
        return {name: float(data[name]) for name in ("max_step_hub_model",
                                                     "max_step_speed_only")}
    from wetclutch_core.cosim.stability import default_step_limits

    return default_step_limits()


def shaft_parameters() -> dict[str, dict[str, Any]]:
    """The shaft parameters: the build-time file, else the core's default driveline.

    The FMU carries the file, so at run time it needs nothing from ``wetclutch_core`` (its
    step control is the bundled copy ``wetclutch_step_control``).
    """
    path = HERE / DEFAULTS_FILE
    if path.is_file():
        return json.loads(path.read_text(encoding="utf-8"))
    from wetclutch_core.cosim.driveline import drivetrain_declarations
    from wetclutch_core.parameters import load_parameters

    return drivetrain_declarations(load_parameters())


class Variable(CatalogueVariable):
    """One Real FMU variable (the attributes build_fmu.complete_model_description reads)."""

    def __init__(self, name: str, causality: str, variability: str, description: str,
                 unit: str | None, start: float | None = None, min_value: float | None = None,
                 max_value: float | None = None, display_unit: str | None = None) -> None:
        super().__init__(name, "Real", causality, variability, description, unit, start,
                         min_value, max_value, display_unit=display_unit)


def build_catalogue(shaft: dict[str, dict[str, Any]]) -> list[Variable]:
    """Input, parameters and outputs in value-reference order (the one declaration); the shaft
    parameters from ``shaft`` (:func:`shaft_parameters`)."""
    eps = POSITIVE_MIN
    return [
        Variable("omega_hub", "input", "continuous",
                 "speed of the clutch hub, the shaft's driving end (the clutch's omega_out)",
                 "rad/s", 0.0, display_unit="rpm"),
        Variable("hub_torque", "input", "continuous",
                 "torque T_c + T_v driving the hub (the clutch's torque): hub model",
                 "N*m", 0.0),
        Variable("hub_damping", "input", "continuous",
                 "the hub's slip damping D (the clutch's hub_damping): hub model",
                 "N*m*s/rad", 0.0),
        Variable("hub_inertia", "input", "continuous",
                 "the hub's inertia (the clutch's hub_inertia); 0 = no hub model: the hub "
                 "speed is held as given (steps up to max_step_speed_only)", "kg*m2", 0.0, 0.0),
        Variable("hub_slip", "input", "continuous",
                 "the clutch's slip omega_in - omega_hub (the clutch's slip): the hub model "
                 "locks the hub at omega_in when it would pass it within a step", "rad/s", 0.0),
        Variable("hub_time", "input", "continuous",
                 "the time the hub inputs refer to (the clutch's hub_time)", "s", 0.0),
        Variable("hub_load_torque", "input", "continuous",
                 "the load torque the hub held over its last step (the clutch's "
                 "load_torque_held)", "N*m", 0.0),
        *(Variable(name, "parameter", "tunable" if d["tunable"] else "fixed", d["description"],
                   d["unit"], float(d["start"]), eps if d["positive"] else 0.0)
          for name, d in shaft.items()),
        Variable("viscous_damping", "parameter", "tunable",
                 "viscous bearing damping c_v of the load (0 = the paper's shaft)",
                 "N*m*s/rad", 0.0, 0.0),
        Variable("omega_start", "parameter", "fixed", "load speed at the start time",
                 "rad/s", 0.0, display_unit="rpm"),
        Variable("twist_start", "parameter", "fixed", "shaft twist at the start time", "rad",
                 0.0),
        Variable("angle_start", "parameter", "fixed", "load angle at the start time", "rad",
                 0.0),
        Variable("solver_rtol", "parameter", "fixed",
                 "relative tolerance of the ROS2 integrator (absolute: solver_rtol * "
                 "shaft_speed_eps for the speed)", "1", 1e-6, eps, 0.1),
        Variable("torque", "output", "continuous",
                 "shaft torque k theta + c (omega_hub - omega), the load torque on the hub",
                 "N*m"),
        Variable("omega", "output", "continuous", "load speed w", "rad/s",
                 display_unit="rpm"),
        Variable("angle", "output", "continuous", "load angle phi = int w dt", "rad"),
        Variable("twist", "output", "continuous", "shaft twist theta = int (w_h - w) dt",
                 "rad"),
        Variable("resistance_torque", "output", "continuous",
                 "T_r tanh(w/eps) + c_v w, the torque the load loses", "N*m"),
        Variable("kinetic_energy", "output", "continuous", "I_load w^2 / 2", "J"),
        Variable("spring_energy", "output", "continuous", "k theta^2 / 2", "J"),
        Variable("W_drive", "output", "continuous", "work received, int torque * omega_hub dt",
                 "J"),
        Variable("W_res", "output", "continuous", "work lost to resistance and bearing damping",
                 "J"),
        Variable("W_damp", "output", "continuous", "work lost in the shaft's damping", "J"),
        Variable("torque_mean", "output", "continuous",
                 "mean shaft torque over the last communication step, int T_shaft dt / h (the "
                 "shaft torque before the first step): the load torque to hold on the hub over "
                 "the next step, so that hub and load exchange the same impulse",
                 "N*m"),
        Variable("torque_coupling", "output", "continuous",
                 "the load torque the hub is to hold over the next step: the mean shaft "
                 "torque over it predicted with the hub model (docs/COSIMULATION.md, "
                 "\"Coupling\"); torque_mean when no hub model is connected", "N*m"),
    ]


class ShaftState:
    """Integrator state: time, twist, load speed, angle, the work integrals, next substep."""

    __slots__ = ("t", "twist", "omega", "angle", "W_drive", "W_res", "W_damp", "impulse",
                 "torque_mean", "h", "torque_coupling", "hub", "w_pred")

    def __init__(self, t: float, twist: float, omega: float, angle: float,
                 W_drive: float = 0.0, W_res: float = 0.0, W_damp: float = 0.0,
                 impulse: float = 0.0, torque_mean: float = math.nan,
                 h: float = 0.0, torque_coupling: float = math.nan,
                 hub: tuple[float, ...] = (math.nan,) * 6, w_pred: float = math.nan) -> None:
        self.t, self.twist, self.omega, self.angle = t, twist, omega, angle
        self.W_drive, self.W_res, self.W_damp, self.h = W_drive, W_res, W_damp, h
        # impulse = int T_shaft dt over the last communication step, torque_mean = impulse /
        # step (NaN before the first step: the output torque_mean is then the shaft torque)
        self.impulse, self.torque_mean = impulse, torque_mean
        # the published load torque for the hub's next step (NaN: k theta, before a step) and
        # the hub inputs of the last step (hub_time, omega_hub, hub_torque, hub_damping,
        # hub_inertia, hub_slip): the hub's state at this step's start under Gauss-Seidel
        self.torque_coupling, self.hub = torque_coupling, tuple(hub)
        # the hub speed the model predicted for this step's end (Jacobi; NaN otherwise)
        self.w_pred = w_pred

    def as_tuple(self) -> tuple[float, ...]:
        return (self.t, self.twist, self.omega, self.angle, self.W_drive, self.W_res,
                self.W_damp, self.impulse, self.torque_mean, self.h, self.torque_coupling,
                *self.hub, self.w_pred)

    @classmethod
    def from_tuple(cls, values) -> ShaftState:
        values = tuple(values)
        return cls(*values[:11], hub=values[11:17], w_pred=values[17])


class ShaftModel:
    """The parameters of one step and the right-hand side with its Jacobian."""

    __slots__ = ("hub", "inertia", "T_r", "eps", "k", "c", "damping")

    def __init__(self, hub: float, inertia: float, T_r: float, eps: float, k: float, c: float,
                 damping: float) -> None:
        self.hub, self.inertia, self.T_r, self.eps = hub, inertia, T_r, eps
        self.k, self.c, self.damping = k, c, damping

    def shaft_torque(self, twist: float, omega: float) -> float:
        """T_shaft = k theta + c (w_h - w)."""
        return self.k * twist + self.c * (self.hub - omega)

    def rhs(self, twist: float, omega: float) -> tuple[float, ...]:
        """(theta', w', phi', W_drive', W_res', W_damp', J') at (theta, w); J = int T_shaft dt."""
        sgn = math.tanh(omega / self.eps)
        loss = self.T_r * sgn + self.damping * omega
        torque = self.shaft_torque(twist, omega)
        rel = self.hub - omega
        return (rel, (torque - loss) / self.inertia, omega, torque * self.hub, loss * omega,
                self.c * rel * rel, torque)

    def jacobian(self, twist: float, omega: float) -> tuple[float, ...]:
        """d(w')/d theta, d(w')/dw and the quadratures' rows (d/d theta, d/dw) at (theta, w)."""
        sgn = math.tanh(omega / self.eps)
        dloss = self.T_r * (1.0 - sgn * sgn) / self.eps + self.damping
        loss = self.T_r * sgn + self.damping * omega
        return (self.k / self.inertia, -(self.c + dloss) / self.inertia,
                self.k * self.hub, -self.c * self.hub, loss + omega * dloss,
                -2.0 * self.c * (self.hub - omega), self.k, -self.c)


def _stage(rows: tuple[float, ...], r_th: float, r_w: float,
           r_q) -> tuple[float, float, list[float]]:
    """One ROS2 stage: solve (I - gh J) k = r for (theta, w), then the quadrature rows."""
    gh, det, a21, a22, g_wd_th, g_wd_w, g_wr_w, g_wc_w, g_j_th, g_j_w = rows
    k_th = ((1.0 - gh * a22) * r_th - gh * r_w) / det
    k_w = (gh * a21 * r_th + r_w) / det
    dq = (gh * k_w, gh * (g_wd_th * k_th + g_wd_w * k_w), gh * g_wr_w * k_w, gh * g_wc_w * k_w,
          gh * (g_j_th * k_th + g_j_w * k_w))
    return k_th, k_w, [r + d for r, d in zip(r_q, dq, strict=True)]


def ros2_advance(state: ShaftState, t_end: float, model: ShaftModel, rtol: float) -> ShaftState:
    """Integrate from ``state.t`` to ``t_end`` with the hub speed held; return the new state.

    ROS2: (1 - g h J) k1 = f(y), (1 - g h J) k2 = f(y + h k1) - 2 k1, y+ = y + h (3 k1 + k2)/2,
    error = h (k1 + k2) / 2 (difference to the embedded Euler solution y + h k1), on
    (theta, w) with the exact 2x2 Jacobian J = [[0, -1], [k/I, -(c + dloss/dw)/I]]; the
    quadratures use their Jacobian rows (block lower-triangular system).  Raises
    ArithmeticError on a non-finite result or when the substep budget is exhausted.
    """
    t, th, w = state.t, state.twist, state.omega
    q = [state.angle, state.W_drive, state.W_res, state.W_damp, state.impulse]
    span = t_end - t
    h = state.h if state.h > 0.0 else span
    atol_w = rtol * model.eps
    atol_th = rtol * max(model.T_r, 1.0) / model.k
    atol_phi = rtol * max(model.eps * span, 1e-12)
    g = ROS2_GAMMA
    rejected_before = False
    for _ in range(MAX_SUBSTEPS):
        remaining = t_end - t
        if remaining <= 1e-14 * max(1.0, abs(t_end)):
            return ShaftState(t_end, th, w, *q, state.torque_mean, h)
        step = min(h, remaining)
        f = model.rhs(th, w)
        a21, a22, g_wd_th, g_wd_w, g_wr_w, g_wc_w, g_j_th, g_j_w = model.jacobian(th, w)
        gh = g * step
        # M = I - gh J = [[1, gh], [-gh a21, 1 - gh a22]]; quadrature rows: k_q = r_q + gh G k
        det = 1.0 - gh * a22 + gh * gh * a21
        rows = (gh, det, a21, a22, g_wd_th, g_wd_w, g_wr_w, g_wc_w, g_j_th, g_j_w)
        k1_th, k1_w, k1_q = _stage(rows, f[0], f[1], f[2:])
        f2 = model.rhs(th + step * k1_th, w + step * k1_w)
        k2_th, k2_w, k2_q = _stage(rows, f2[0] - 2.0 * k1_th, f2[1] - 2.0 * k1_w,
                                   [fq - 2.0 * k1 for fq, k1 in zip(f2[2:], k1_q, strict=True)])
        err_th = 0.5 * step * (k1_th + k2_th) / (atol_th + rtol * abs(th))
        err_w = 0.5 * step * (k1_w + k2_w) / (atol_w + rtol * abs(w))
        err_phi = 0.5 * step * (k1_q[0] + k2_q[0]) / (atol_phi + rtol * abs(q[0]))
        err = math.sqrt((err_th * err_th + err_w * err_w + err_phi * err_phi) / 3.0)
        if not math.isfinite(err):
            raise ArithmeticError(f"non-finite shaft state at t = {t!r} s")
        if err <= 1.0:
            t += step
            th += 0.5 * step * (3.0 * k1_th + k2_th)
            w += 0.5 * step * (3.0 * k1_w + k2_w)
            q = [v + 0.5 * step * (3.0 * a + b) for v, a, b in zip(q, k1_q, k2_q, strict=True)]
        accepted = err <= 1.0
        factor = next_step_factor(err, accepted, rejected_before, ERROR_EXPONENT)
        rejected_before = not accepted
        # an accepted step clipped to t_end says nothing against the unclipped size h
        h = max(h, step * factor) if (accepted and step < h) else step * factor
    raise ArithmeticError(f"more than {MAX_SUBSTEPS} substeps between {state.t!r} and "
                          f"{t_end!r} s")


# ---------------------------------------------------------------------------------------------
# The step in closed form where the shaft is linear to within the tolerance
# ---------------------------------------------------------------------------------------------
#: max |tanh''(x)| = 4 / (3 sqrt 3), at x = atanh(1/sqrt 3).
TANH_CURVATURE_MAX = 4.0 / (3.0 * math.sqrt(3.0))
TANH_CURVATURE_ARGMAX = math.atanh(1.0 / math.sqrt(3.0))
#: Budget of closed-form substeps (three linearised steps each) in one communication
#: step before ROS2 takes it instead.
MAX_EXP_SUBSTEPS = 64


def _phi1(z: complex) -> complex:
    """phi1(z) = (e^z - 1) / z (series near 0)."""
    if abs(z) < 1e-2:
        return 1.0 + z * (0.5 + z * (1.0 / 6 + z * (1.0 / 24 + z / 120)))
    return (cmath.exp(z) - 1.0) / z


def _tanh_curvature(x: float) -> float:
    """|tanh''(x)| = 2 |tanh x| sech^2 x."""
    t = math.tanh(abs(x))
    return 2.0 * t * (1.0 - t * t)


def _tanh_curvature_bound(lo: float, hi: float) -> float:
    """max |tanh''| over [lo, hi] (|tanh''| rises on [0, 0.658] and falls beyond)."""
    if lo <= 0.0 <= hi:
        return _tanh_curvature(min(max(-lo, hi), TANH_CURVATURE_ARGMAX))
    a, b = sorted((abs(lo), abs(hi)))
    if a <= TANH_CURVATURE_ARGMAX <= b:
        return TANH_CURVATURE_MAX
    return _tanh_curvature(b if b <= TANH_CURVATURE_ARGMAX else a)


def _linear_step(state: ShaftState, t_end: float, model: ShaftModel, rtol: float,
                 checked: bool = True) -> ShaftState | None:
    """The step from ``state.t`` to ``t_end`` in closed form for the shaft with its loss
    linearised at the step's start, when the linearisation is good to the tolerance; None
    where it is not (the caller integrates with :func:`ros2_advance`).

    loss(w) = T_r tanh(w/eps) + c_v w ~ L_c + R w, R = loss'(w0), L_c = loss(w0) - R w0.
    With the hub speed u held the shaft is then x' = A x + g, x = (theta, w),
    A = [[0, -1], [k/I, -(c + R)/I]], whose fixed point is x* = ((L_c + R u)/k, u).  With
    A's eigenvalues mu_i and spectral projectors P_1 = (A - mu_2)/(mu_1 - mu_2), P_2 = 1 - P_1:
    x(t) = x* + sum_i e^(mu_i t) v_i, v_i = P_i (x0 - x*), so every quadrature is closed
    form (beta_i = the w-row of v_i):

        int w dt = u h + sum_i beta_i h phi1(mu_i h),
        int (w - u)^2 dt = sum_ij beta_i beta_j h phi1((mu_i + mu_j) h),

    likewise int theta dt; impulse = k int theta + c (u h - int w), W_drive = u impulse,
    W_res = L_c int w + R int w^2, W_damp = c int (w - u)^2 (the energy balance of the
    linearised shaft holds exactly).  Accepted when the linearisation's error bound over the
    step, dL = max|loss''| B^2 / 2 with B = sum_i |beta_i| min(2, |mu_i| h) >= |w(t) - w0|
    (Re mu_i <= 0), moves the speed by at most rtol eps / 10 and the twist by at most a tenth
    of ROS2's twist tolerance (the responses to a force dL held over the step: speed
    <= dL min(h, 1/|mu_1 - mu_2| for real mu) / I, twist <= dL min(h^2/2I, 2/k)): the load spinning
    (tanh saturated, loss'' ~ 0) and the load held at standstill (w barely moving); without
    ``checked`` the step is taken regardless.  Nearly equal eigenvalues are nudged apart as
    in :func:`_matrix_phis`.  The ROS2 substep size ``state.h`` is carried over unchanged."""
    u = model.hub
    h = t_end - state.t
    k, c, inertia, eps, T_r = model.k, model.c, model.inertia, model.eps, model.T_r
    w0 = state.omega
    sgn = math.tanh(w0 / eps)
    R_tanh = T_r * (1.0 - sgn * sgn) / eps
    R = R_tanh + model.damping
    L_c = T_r * sgn - R_tanh * w0  # loss(w0) - R w0
    a21, a22 = k / inertia, -(c + R) / inertia
    disc = 0.25 * a22 * a22 - a21
    if disc >= 0.0:  # real: the smaller root from the product a21 (no cancellation)
        mu2 = complex(0.5 * a22 + math.copysign(math.sqrt(disc), a22))
        mu1 = a21 / mu2
    else:
        root = 1j * math.sqrt(-disc)
        mu1, mu2 = 0.5 * a22 + root, 0.5 * a22 - root
    if mu1.real > 0.0 or mu2.real > 0.0:
        return None
    gap = mu1 - mu2
    nudge = 1e-5 * max(1.0, abs(mu1))
    if abs(gap) < nudge:
        mu1, mu2, gap = mu1 + nudge, mu2 - nudge, 2.0 * nudge
    th_star = (L_c + R * u) / k
    y_th, y_w = state.twist - th_star, w0 - u
    v1_th = (-mu2 * y_th - y_w) / gap
    v1_w = (a21 * y_th + (a22 - mu2) * y_w) / gap
    v2_th, v2_w = y_th - v1_th, y_w - v1_w
    reach = abs(v1_w) * min(2.0, abs(mu1) * h) + abs(v2_w) * min(2.0, abs(mu2) * h)
    curvature = T_r / (eps * eps) * _tanh_curvature_bound((w0 - reach) / eps,
                                                          (w0 + reach) / eps)
    if checked:
        # speed response to a force held over t <= h: <= t / I, and for real eigenvalues
        # <= 1 / (I |mu_1 - mu_2|); twist response <= min(h^2 / 2I, 2 / k) (static 1/k)
        loss_error = 0.5 * curvature * reach * reach
        gain_w = (min(h, 1.0 / abs(gap)) if disc >= 0.0 else h) / inertia
        gain_th = min(0.5 * h * h / inertia, 2.0 / k)
        if not (loss_error * gain_w <= 0.1 * rtol * eps
                and loss_error * gain_th <= 0.1 * rtol * max(T_r, 1.0) / k):
            return None
    e1, e2 = cmath.exp(mu1 * h), cmath.exp(mu2 * h)
    p1, p2 = h * _phi1(mu1 * h), h * _phi1(mu2 * h)
    twist = th_star + (e1 * v1_th + e2 * v2_th).real
    omega = u + (e1 * v1_w + e2 * v2_w).real
    int_dw = (v1_w * p1 + v2_w * p2).real  # int (w - u) dt
    int_th = th_star * h + (v1_th * p1 + v2_th * p2).real
    int_dw2 = (v1_w * v1_w * h * _phi1(2.0 * mu1 * h) + v2_w * v2_w * h * _phi1(2.0 * mu2 * h)
               + 2.0 * v1_w * v2_w * h * _phi1((mu1 + mu2) * h)).real
    int_w = u * h + int_dw
    impulse = k * int_th - c * int_dw
    int_w2 = u * u * h + 2.0 * u * int_dw + int_dw2
    out = ShaftState(t_end, twist, omega, state.angle + int_w, state.W_drive + u * impulse,
                     state.W_res + L_c * int_w + R * int_w2, state.W_damp + c * int_dw2,
                     state.impulse + impulse, state.torque_mean, state.h)
    if not all(math.isfinite(x) for x in (twist, omega, int_w, impulse, int_w2, int_dw2)):
        return None
    return out


def linear_exact_advance(state: ShaftState, t_end: float, model: ShaftModel,
                         rtol: float) -> ShaftState | None:
    """The step from ``state.t`` to ``t_end`` in closed-form pieces; None where that does not
    reach the tolerance within MAX_EXP_SUBSTEPS substeps (the caller integrates with
    :func:`ros2_advance`).

    One :func:`_linear_step` where its a-priori bound holds (the load spinning, the load held
    at standstill).  Elsewhere (the break-away) substeps linearised at their start (the
    exponential Rosenbrock-Euler method: exact for the linear part, local error O(H^3) from
    the curvature of tanh), their size H controlled by step doubling: the difference between
    one substep of H and two of H/2 in ROS2's error norm (:func:`ros2_advance`) must be
    <= 1; the two halves are kept, H scales by 0.9 err^(-1/3) within [0.2, 4]."""
    if not t_end > state.t:
        return None
    out = _linear_step(state, t_end, model, rtol)
    if out is not None:
        return out
    t, cur = state.t, state
    span = t_end - t
    atol_w = rtol * model.eps
    atol_th = rtol * max(model.T_r, 1.0) / model.k
    atol_phi = rtol * max(model.eps * span, 1e-12)
    H = span
    for _ in range(MAX_EXP_SUBSTEPS):
        remaining = t_end - t
        if remaining <= 1e-14 * max(1.0, abs(t_end)):
            out = ShaftState.from_tuple(cur.as_tuple())
            out.t = t_end
            return out
        end = t + H if H < remaining else t_end
        full = _linear_step(cur, end, model, rtol, False)
        half = _linear_step(cur, t + 0.5 * (end - t), model, rtol, False)
        two = _linear_step(half, end, model, rtol, False) if half is not None else None
        if full is None or two is None:
            return None
        e_th = (full.twist - two.twist) / (atol_th + rtol * abs(two.twist))
        e_w = (full.omega - two.omega) / (atol_w + rtol * abs(two.omega))
        e_phi = (full.angle - two.angle) / (atol_phi + rtol * abs(two.angle))
        err = math.sqrt((e_th * e_th + e_w * e_w + e_phi * e_phi) / 3.0)
        if not math.isfinite(err):
            return None
        factor = min(4.0, 0.9 * err ** (-1.0 / 3.0)) if err > 0.0 else 4.0
        H = (end - t) * (factor if err <= 1.0 else max(0.2, min(0.5, factor)))
        if err <= 1.0:
            t, cur = end, two
    return None


# ---------------------------------------------------------------------------------------------
# The coupling (docs/COSIMULATION.md, "Coupling"): the hub model and the predicted load torque
# ---------------------------------------------------------------------------------------------
def _phi12(z: complex) -> tuple[complex, complex]:
    """phi1(z) = (e^z - 1)/z and phi2(z) = (e^z - 1 - z)/z^2 (series near 0)."""
    if abs(z) < 1e-2:
        z2 = z * z
        return (1.0 + z / 2 + z2 / 6 + z2 * z / 24 + z2 * z2 / 120,
                0.5 + z / 6 + z2 / 24 + z2 * z / 120 + z2 * z2 / 720)
    e = cmath.exp(z)
    return (e - 1.0) / z, (e - 1.0 - z) / (z * z)


def _matrix_phis(a: float, b: float, c: float, d: float,
                 h: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """phi1(A h) and phi2(A h) of the 2x2 A = [[a, b], [c, d]] (row-major tuples), by
    f(M) = alpha0 I + alpha1 M over the eigenvalues mu of M = A h (Sylvester; the eigenvalues
    are nudged apart when they nearly coincide, an O(nudge^2) error)."""
    tr, det = (a + d) * h, (a * d - b * c) * h * h
    root = cmath.sqrt(0.25 * tr * tr - det)
    mu1, mu2 = 0.5 * tr + root, 0.5 * tr - root
    gap = mu1 - mu2
    nudge = 1e-5 * max(1.0, abs(mu1))
    if abs(gap) < nudge:
        mu1, mu2, gap = mu1 + nudge, mu2 - nudge, 2.0 * nudge
    out = []
    for f1, f2 in zip(_phi12(mu1), _phi12(mu2), strict=True):
        alpha1 = (f1 - f2) / gap
        alpha0 = (mu1 * f2 - mu2 * f1) / gap
        out.append(((alpha0 + alpha1 * a * h).real, (alpha1 * b * h).real,
                    (alpha1 * c * h).real, (alpha0 + alpha1 * d * h).real))
    return out[0], out[1]


def mean_torque_response(model: ShaftModel, twist: float, omega: float,
                         h: float) -> tuple[float, float]:
    """(T_free, Z): the mean shaft torque over a step of length h from (theta, w) with the hub
    speed u held is T_free + Z u, for the shaft linearised at w (loss ~ loss(w) + R (w' - w)):
    x' = A x + b u + f0, mean x = phi1(A h) x0 + h phi2(A h) (b u + f0), T = k theta + c (u - w).
    """
    sgn = math.tanh(omega / model.eps)
    R = model.T_r * (1.0 - sgn * sgn) / model.eps + model.damping
    loss = model.T_r * sgn + model.damping * omega
    k, c, inertia = model.k, model.c, model.inertia
    P1, P2 = _matrix_phis(0.0, -1.0, k / inertia, -(c + R) / inertia, h)
    f0 = -(loss - R * omega) / inertia  # the w-row of f0 (its theta-row is 0)
    free_th = P1[0] * twist + P1[1] * omega + h * P2[1] * f0
    free_w = P1[2] * twist + P1[3] * omega + h * P2[3] * f0
    b_w = c / inertia
    gain_th = h * (P2[0] + P2[1] * b_w)
    gain_w = h * (P2[2] + P2[3] * b_w)
    return k * free_th - c * free_w, k * gain_th - c * gain_w + c


#: The slip damping of a hub the model predicts locked at the end of a step, relative to I/h:
#: pins the hub at the input speed over the next step (the clutch holds it there).
LOCKED_DAMPING = 1e3


def _phi3(z: float) -> float:
    """phi3(z) = (e^z - 1 - z - z^2/2) / z^3 (series near 0), z real."""
    if abs(z) < 1e-2:
        return 1.0 / 6 + z / 24 + z * z / 120 + z * z * z / 720
    return (math.expm1(z) - z - 0.5 * z * z) / (z * z * z)


def hub_mean_and_end(w0: float, torque: float, damping: float, inertia: float,
                     load: float, h: float, slip: float = 0.0,
                     rate: float = 0.0) -> tuple[float, float, bool]:
    """The hub I w' = torque + rate s - D (w - w0) - load from w0 over h (s: time in the
    step): (mean speed, end speed, locked).  D < 0 (a friction law falling with slip) is
    taken as 0: its exponential growth is a local slope, not a prediction over a step.  A hub
    that would pass the input speed w0 + slip within the step locks there (the clutch engages;
    constant acceleration to the lock-up, the input speed after it)."""
    damping = max(damping, 0.0)
    beta = (torque - load) / inertia
    z = -damping * h / inertia
    p1, p2 = _phi12(z)
    ramp = rate / inertia * h * h
    mean = w0 + beta * h * p2.real + ramp * _phi3(z)
    end = w0 + beta * h * p1.real + ramp * p2.real
    if slip != 0.0 and (end - w0 - slip) * slip > 0.0 and beta * slip > 0.0:
        t_lock = min(h, slip / beta)
        w_in = w0 + slip
        mean = (w0 * t_lock + 0.5 * beta * t_lock * t_lock + w_in * (h - t_lock)) / h
        return mean, w_in, True
    return mean, end, False


def coupling_torque(model: ShaftModel, twist: float, omega: float, h: float,
                    hub: tuple[float, float, float, float], rate: float = 0.0) -> float:
    """The load torque T for the hub to hold over the next step such that the shaft's mean
    torque over that step, driven by the hub's mean speed under T, is T itself:
    T = T_free + Z u, u = w_hub + G (T_hub - T) / I, G = h phi2(-D h / I) (the linearly
    implicit interface equation, solved in closed form).  ``hub`` = (w_hub, T_hub, D, I) at the
    step's start; ``rate``: dT_hub/dt over the step (adds rate h^2 phi3(-D h / I) / I to u).
    """
    w_hub, torque, damping, inertia = hub
    T_free, Z = mean_torque_response(model, twist, omega, h)
    z = -max(damping, 0.0) * h / inertia
    G = h * _phi12(z)[1].real
    w_eff = w_hub + G * torque / inertia + rate * h * h * _phi3(z) / inertia
    return (T_free + Z * w_eff) / (1.0 + Z * G / inertia)


class DrivetrainInertiaSlave(RealVariablesOnly, ProjectSlave):
    """FMI 2.0 CS slave of the driveline: compliant shaft (k, c) driving the load inertia."""

    author = "wetclutch project"
    description = ("Driveline beyond the wet clutch (Li et al., Appl. Sci. 2024, 14, 7751, "
                   "Eq. 17 split at a compliant shaft): torsional shaft stiffness and damping "
                   "driving the load inertia with a resistance torque vanishing at standstill; "
                   "input hub speed, output shaft torque")
    license = "MIT"
    log_categories = standard_log_categories(
        "Mode changes, integrator statistics at termination")
    STATE_FORMAT = STATE_FORMAT
    WRONG_REFERENCE = "{action}: value reference {vr} is not a {kind} variable"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._open_instance(MODEL_IDENTIFIER, "1.0", build_catalogue(shaft_parameters()),
                            start_value=float)
        self._state = self._initial_state()
        self._substeps = 0
        self._limits = coupling_limits()
        by_name = {var.name: var for var in self._catalogue}
        self._output_vrs = [by_name[name].value_reference for name in self.OUTPUT_ORDER]
        if sorted(self.OUTPUT_ORDER) != sorted(v.name for v in self._catalogue
                                               if v.causality == "output"):
            raise RuntimeError("OUTPUT_ORDER does not list every output")

    # -- values -------------------------------------------------------------------------------
    def _initial_state(self) -> ShaftState:
        v = self._values
        return ShaftState(self._start_time, v["twist_start"], v["omega_start"], v["angle_start"])

    def _model(self) -> ShaftModel:
        v = self._values
        return ShaftModel(v["omega_hub"], v["I_load"], v["T_r"], v["shaft_speed_eps"],
                          v["k_shaft"], v["c_shaft"], v["viscous_damping"])

    def _value_of(self, var: Variable) -> float:
        if var.causality != "output":
            return self._values[var.name]
        s, v = self._state, self._values
        if var.name in ("omega", "angle", "twist", "W_drive", "W_res", "W_damp"):
            return getattr(s, var.name)
        if var.name == "torque":
            return self._model().shaft_torque(s.twist, s.omega)
        if var.name == "torque_mean":
            return s.torque_mean if math.isfinite(s.torque_mean) \
                else self._model().shaft_torque(s.twist, s.omega)
        if var.name == "torque_coupling":  # before a step: the spring torque (no input in it)
            return s.torque_coupling if math.isfinite(s.torque_coupling) \
                else v["k_shaft"] * s.twist
        if var.name == "resistance_torque":
            return v["T_r"] * math.tanh(s.omega / v["shaft_speed_eps"]) \
                + v["viscous_damping"] * s.omega
        if var.name == "kinetic_energy":
            return 0.5 * v["I_load"] * s.omega * s.omega
        return 0.5 * v["k_shaft"] * s.twist * s.twist

    #: the outputs in the order :meth:`_output_values` computes them
    OUTPUT_ORDER = ("torque", "omega", "angle", "twist", "resistance_torque", "kinetic_energy",
                    "spring_energy", "W_drive", "W_res", "W_damp", "torque_mean",
                    "torque_coupling")

    def _output_values(self):
        """Every output in one pass (the values :meth:`_value_of` gives one by one)."""
        s, v = self._state, self._values
        k, w, th = v["k_shaft"], s.omega, s.twist
        torque = k * th + v["c_shaft"] * (v["omega_hub"] - w)
        mean = s.torque_mean if math.isfinite(s.torque_mean) else torque
        coupling = s.torque_coupling if math.isfinite(s.torque_coupling) else k * th
        values = (torque, w, s.angle, th,
                  v["T_r"] * math.tanh(w / v["shaft_speed_eps"]) + v["viscous_damping"] * w,
                  0.5 * v["I_load"] * w * w, 0.5 * k * th * th, s.W_drive, s.W_res, s.W_damp,
                  mean, coupling)
        return zip(self._output_vrs, values, strict=True)

    def _take_input(self, var: Variable, value: float) -> None:
        """An input the C binary set (finite, within its min/max, in a mode that allows it):
        held as a set_real of it would hold it."""
        self._values[var.name] = value

    def _set_one(self, var: Variable, value: Any) -> None:
        """Apply one set; log and ignore it when the FMI rules or the physics forbid it."""
        if self._set_refused(var):
            return None
        value = float(value)
        if var.causality == "input":
            return self._store_input(var, value)
        lower = var.min if var.min is not None else -math.inf
        upper = var.max if var.max is not None else math.inf
        if not (math.isfinite(value) and lower <= value <= upper):
            allowed = f">= {lower:g}" if upper == math.inf else f"in [{lower:g}, {upper:g}]"
            return self._error(f"{var.name} = {value!r} {var.unit} rejected: must be a finite "
                               f"number {allowed}")
        self._values[var.name] = value
        if self._mode != MODE_STEP:
            self._state = self._initial_state()
        return None

    # -- the state machine (checks in ProjectSlave) -------------------------------------------
    def _experiment_set_up(self, tolerance: float | None) -> None:
        self._state = self._initial_state()

    def _initialization_exited(self) -> None:
        self._state = self._initial_state()

    def _fmu_time(self) -> float:
        return self._state.t

    def _hub_now(self) -> tuple[float, ...]:
        """The hub inputs (hub_time, omega_hub, hub_torque, hub_damping, hub_inertia)."""
        v = self._values
        return (v["hub_time"], v["omega_hub"], v["hub_torque"], v["hub_damping"],
                v["hub_inertia"], v["hub_slip"])

    @staticmethod
    def _hub_usable(hub: tuple[float, ...]) -> bool:
        return all(math.isfinite(x) for x in hub) and hub[4] > 0.0

    def _hub_at_start(self, current_time: float, step_size: float):
        """(order, hub state (w, T, D, I) at the step's start, load torque the hub holds):
        'jacobi' when the hub inputs are of the step's start (every FMU steps from t_n),
        'gauss-seidel' when of its end (the clutch stepped first: its start is the inputs of
        the step before), None when there is no usable hub model."""
        now, before = self._hub_now(), self._state.hub
        if not self._hub_usable(now):
            return None, None, None
        tol = TIME_MATCH_RTOL * max(1.0, abs(current_time) + step_size)
        if abs(now[0] - current_time) <= tol:
            held = self._state.torque_coupling
            if not math.isfinite(held):
                held = self._values["k_shaft"] * self._state.twist
            return "jacobi", now[1:], held
        if (abs(now[0] - current_time - step_size) <= tol and self._hub_usable(before)
                and abs(before[0] - current_time) <= tol):
            return "gauss-seidel", before[1:], self._values["hub_load_torque"]
        return None, None, None

    def _torque_rate(self, order: str, current_time: float, step_size: float) -> float:
        """dT_hub/dt over this step, from the hub torques of two communication points: the
        step's own start and end under Gauss-Seidel, the last two starts under Jacobi (the
        clutch torque rises with the pressure; held constant, the hub model would lag it by a
        step or two); 0 without two consecutive points."""
        now, before = self._hub_now(), self._state.hub
        tol = TIME_MATCH_RTOL * max(1.0, abs(current_time) + step_size)
        expected = current_time if order == "gauss-seidel" else current_time - step_size
        if not (self._hub_usable(before) and abs(before[0] - expected) <= tol):
            return 0.0
        if now[5] * before[5] <= 0.0:  # the slip changed sign: a lock-up, not a trend
            return 0.0
        return (now[2] - before[2]) / (now[0] - before[0])

    def _advance(self, current_time: float, step_size: float) -> bool:
        """ROS2 from current_time to current_time + step_size with the hub speed held: the
        hub's predicted mean speed over the step where the hub model is connected
        (docs/COSIMULATION.md, "Coupling"), else omega_hub; then the load torque for the
        hub's next step (output torque_coupling)."""
        t = self._state.t
        v = self._values
        if not math.isfinite(v["omega_hub"]):
            return self._discard(f"step at t = {t!r} s not taken: omega_hub = "
                                 f"{v['omega_hub']!r} rad/s is not finite")
        order, hub, held = self._hub_at_start(current_time, step_size)
        limit = self._limits["max_step_hub_model" if order else "max_step_speed_only"]
        first = not math.isfinite(self._state.torque_mean)
        if step_size > limit * (1.0 + 1e-9) and not (first and order is None
                                                     and step_size <= self._limits[
                                                         "max_step_hub_model"]):
            how = ("" if order else
                   f"; with the hub model connected (clutch.hub_damping, hub_inertia, "
                   f"hub_time, torque, load_torque_held -> drivetrain.hub_*, "
                   f"drivetrain.torque_coupling -> clutch.T_load) up to "
                   f"{self._limits['max_step_hub_model']:g} s")
            self._error(f"communicationStepSize = {step_size!r} s is larger than the largest "
                        f"step this coupling is stable at, {limit:g} s{how}: use a step of at "
                        f"most {limit:g} s")
            return False
        u = v["omega_hub"]
        if order:
            w0, torque, damping, inertia, slip = hub
            rate = self._torque_rate(order, current_time, step_size)
            u, w_end, locked = hub_mean_and_end(w0, torque, damping, inertia, held, step_size,
                                                slip, rate)
        start = ShaftState(*self._state.as_tuple()[:10])
        start.t = current_time  # absorb the master's round-off
        start.impulse = 0.0  # int T_shaft dt over this communication step
        model = self._model()
        model.hub = u
        try:
            state = linear_exact_advance(start, current_time + step_size, model,
                                         v["solver_rtol"])
            if state is None:
                state = ros2_advance(start, current_time + step_size, model, v["solver_rtol"])
        except ArithmeticError as exc:
            return self._discard(f"integration failed ({exc}); state kept at {t!r} s")
        state.torque_mean = state.impulse / step_size
        if order == "jacobi":  # the hub at the step's end, from its model
            if locked:
                damping, rate = max(damping, LOCKED_DAMPING * inertia / step_size), 0.0
            hub_end = (w_end, torque + rate * step_size - max(damping, 0.0) * (w_end - w0),
                       damping, inertia)
        elif order == "gauss-seidel":  # the hub inputs are of the step's end
            hub_end = self._hub_now()[1:5]
        state.torque_coupling = (coupling_torque(model, state.twist, state.omega, step_size,
                                                 hub_end, 0.0 if order and locked else rate)
                                 if order else state.torque_mean)
        state.hub = self._hub_now()
        self._state = state
        return True

    # -- FMU state ----------------------------------------------------------------------------
    def _get_fmu_state(self) -> dict[str, Any]:
        return {"format": STATE_FORMAT, "version": STATE_VERSION, "mode": self._mode,
                "start_time": self._start_time, "values": dict(self._values),
                "shaft": self._state.as_tuple()}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        try:
            if not isinstance(state, dict) or state.get("format") != STATE_FORMAT \
                    or state.get("version") != STATE_VERSION:
                return self._error("fmi2SetFMUstate: not a state of this FMU; state not changed")
            if set(state["values"]) != set(self._values):
                return self._error("fmi2SetFMUstate: state has a different variable set")
            self._values = dict(state["values"])
            self._mode = state["mode"]
            self._start_time = state["start_time"]
            self._state = ShaftState.from_tuple(state["shaft"])
        except Exception as exc:
            self._error(f"fmi2SetFMUstate: {exc!r}")
        return None

    @classmethod
    def _state_document(cls, state: dict[str, Any]) -> dict[str, Any]:
        """JSON form with every float as float.hex (exact round trip, also for NaN and inf)."""
        return {"format": state["format"], "version": state["version"],
                "mode": state["mode"], "start_time": float(state["start_time"]).hex(),
                "values": {k: float(v).hex() for k, v in state["values"].items()},
                "shaft": hex_floats(state["shaft"])}

    @classmethod
    def _state_from_document(cls, doc: dict[str, Any]) -> dict[str, Any]:
        """Inverse of :meth:`_state_document`."""
        doc["start_time"] = float.fromhex(doc["start_time"])
        doc["values"] = {k: float.fromhex(v) for k, v in doc["values"].items()}
        doc["shaft"] = tuple(float.fromhex(v) for v in doc["shaft"])
        return doc
