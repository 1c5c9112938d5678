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

Integration: the L-stable two-stage Rosenbrock method ROS2 (Verwer et al., SIAM J. Sci.
Comput. 20, 1999; gamma = 1 + 1/sqrt 2) with its embedded first-order solution for step-size
control (the step factor and its SAFETY / MIN_FACTOR / MAX_FACTOR are the core solver's,
``wetclutch_core/step_control.py``, shipped in the FMU as ``wetclutch_step_control.py``), on
(theta, w) with the exact 2x2 Jacobian; the angle and the work integrals are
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

import json
import math
from pathlib import Path
from typing import Any

from wetclutch_fmu_common import (
    MODE_STEP,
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
STATE_VERSION = 3
#: ROS2 coefficient gamma = 1 + 1/sqrt(2) (L-stable choice).
ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
#: Step-size exponent: the embedded (Euler) error estimate of ROS2 is O(h^2).
ERROR_EXPONENT = -0.5
#: Largest number of substeps in one communication step before the step is discarded.
MAX_SUBSTEPS = 100_000
#: Strictly positive lower bounds are written as this tiny FMI min (FMI has no open bound).
POSITIVE_MIN = 1e-12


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
    ]


class ShaftState:
    """Integrator state: time, twist, load speed, angle, the work integrals, next substep."""

    __slots__ = ("t", "twist", "omega", "angle", "W_drive", "W_res", "W_damp", "impulse",
                 "torque_mean", "h")

    def __init__(self, t: float, twist: float, omega: float, angle: float,
                 W_drive: float = 0.0, W_res: float = 0.0, W_damp: float = 0.0,
                 impulse: float = 0.0, torque_mean: float = math.nan,
                 h: float = 0.0) -> None:
        self.t, self.twist, self.omega, self.angle = t, twist, omega, angle
        self.W_drive, self.W_res, self.W_damp, self.h = W_drive, W_res, W_damp, h
        # impulse = int T_shaft dt over the last communication step, torque_mean = impulse /
        # step (NaN before the first step: the output torque_mean is then the shaft torque)
        self.impulse, self.torque_mean = impulse, torque_mean

    def as_tuple(self) -> tuple[float, ...]:
        return (self.t, self.twist, self.omega, self.angle, self.W_drive, self.W_res,
                self.W_damp, self.impulse, self.torque_mean, self.h)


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
        if var.name == "resistance_torque":
            return v["T_r"] * math.tanh(s.omega / v["shaft_speed_eps"]) \
                + v["viscous_damping"] * s.omega
        if var.name == "kinetic_energy":
            return 0.5 * v["I_load"] * s.omega * s.omega
        return 0.5 * v["k_shaft"] * s.twist * s.twist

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

    def _advance(self, current_time: float, step_size: float) -> bool:
        """ROS2 from current_time to current_time + step_size with the hub speed held."""
        t = self._state.t
        v = self._values
        if not math.isfinite(v["omega_hub"]):
            return self._discard(f"step at t = {t!r} s not taken: omega_hub = "
                                 f"{v['omega_hub']!r} rad/s is not finite")
        start = ShaftState(*self._state.as_tuple())
        start.t = current_time  # absorb the master's round-off
        start.impulse = 0.0  # int T_shaft dt over this communication step
        try:
            state = ros2_advance(start, current_time + step_size, self._model(),
                                 v["solver_rtol"])
        except ArithmeticError as exc:
            return self._discard(f"integration failed ({exc}); state kept at {t!r} s")
        state.torque_mean = state.impulse / step_size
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
            self._state = ShaftState(*state["shaft"])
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
