"""The drivetrain's output shaft as an FMI 2.0 Co-Simulation slave (pythonfmu), pure Python.

Physics (MODEL.md 5, the output-shaft equation of paper Eq. 17, cut free from the clutch):

    I_f w' = T - T_r sgn(w) - c_v w,      sgn(w) = tanh(w / shaft_speed_eps),      phi' = w

``T`` is the input ``torque`` (the clutch's transmitted torque), held over each communication
step (canInterpolateInputs = false).  The resistance torque opposes rotation and vanishes at
standstill, exactly like the clutch's internal shaft, so a clutch FMU with
``external_output_shaft = true`` coupled to this FMU is the clutch's monolithic model when
``viscous_damping = 0`` (the default) and I_f, T_r, shaft_speed_eps are the clutch set's.
Energy bookkeeping: ``W_drive`` = int T w dt (work received), ``W_res`` = int (T_r sgn(w) +
c_v w) w dt (work lost); ``kinetic_energy`` = I_f w^2 / 2 = W_drive - W_res + E_kin(0).

Integration: the L-stable two-stage Rosenbrock method ROS2 (Verwer et al., SIAM J. Sci.
Comput. 20, 1999; gamma = 1 + 1/sqrt 2) with its embedded first-order solution for step-size
control.  L-stability matters at standstill, where d(T_r sgn)/dw = T_r / shaft_speed_eps makes
the equation stiff (T_r = 460 N m, eps = 0.01 rad/s, I_f = 0.3 kg m^2: lambda ~ -1.5e5 1/s).
While the shaft spins (|w| >> eps, c_v = 0) the equation has constant slope and ROS2 is exact.

Contract like the clutch FMU (docs/FMU.md): no Python exception escapes (pythonfmu would turn
it into fmi2Fatal); a doStep the FMI state machine forbids (bad step size, wrong communication
point, wrong mode) is logged with status fmi2Error, one that cannot be taken (non-finite torque,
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
    hex_floats,
    standard_log_categories,
)

MODEL_IDENTIFIER = "drivetrain_inertia"
HERE = Path(__file__).resolve().parent
#: Written by build_fmu.py into the FMU's resources: the start values of the shaft parameters
#: (I_f, T_r, shaft_speed_eps of the project's default clutch parameter set).
DEFAULTS_FILE = "drivetrain_inertia_defaults.json"
#: ClutchParameters fields that this FMU takes over (same name, same meaning, same unit).
SHAFT_FIELDS = ("I_f", "T_r", "shaft_speed_eps")
STATE_FORMAT = "drivetrain-inertia-fmu-state"
STATE_VERSION = 1
#: ROS2 coefficient gamma = 1 + 1/sqrt(2) (L-stable choice).
ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
#: Largest number of substeps in one communication step before the step is discarded.
MAX_SUBSTEPS = 100_000


def default_shaft_values() -> dict[str, float]:
    """Start values of I_f, T_r, shaft_speed_eps: the build-time file, else the core's default set.

    The FMU carries the file, so at run time it needs nothing from ``wetclutch_core``.
    """
    path = HERE / DEFAULTS_FILE
    if path.is_file():
        data = json.loads(path.read_text(encoding="utf-8"))
        return {name: float(data[name]) for name in SHAFT_FIELDS}
    from wetclutch_core.parameters import load_parameters

    params = load_parameters()
    return {name: float(getattr(params, name)) for name in SHAFT_FIELDS}


class Variable(CatalogueVariable):
    """One Real FMU variable (the attributes build_fmu.complete_model_description reads)."""

    def __init__(self, name: str, causality: str, variability: str, description: str,
                 unit: str | None, start: float | None = None, min_value: float | None = None,
                 max_value: float | None = None, display_unit: str | None = None) -> None:
        super().__init__(name, "Real", causality, variability, description, unit, start,
                         min_value, max_value, display_unit=display_unit)


def build_catalogue(defaults: dict[str, float]) -> list[Variable]:
    """Input, parameters and outputs in value-reference order (the one declaration)."""
    eps = 1e-12  # strictly positive lower bounds are written as a tiny min (FMI has no open bound)
    return [
        Variable("torque", "input", "continuous",
                 "drive torque on the shaft (the clutch's transmitted torque T_c + T_v)", "N*m",
                 0.0),
        Variable("I_f", "parameter", "fixed",
                 "output shaft inertia (paper Table 1; MODEL.md 5)", "kg*m2", defaults["I_f"],
                 eps),
        Variable("T_r", "parameter", "tunable",
                 "resistance torque of the output shaft, opposing rotation, vanishing at "
                 "standstill (paper Table 1; MODEL.md 5)", "N*m", defaults["T_r"], 0.0),
        Variable("shaft_speed_eps", "parameter", "fixed",
                 "speed scale of tanh(w/eps) replacing sgn(w) in the resistance torque "
                 "(MODEL.md 5 [assumed])", "rad/s", defaults["shaft_speed_eps"], eps),
        Variable("viscous_damping", "parameter", "tunable",
                 "viscous bearing damping c_v of the shaft (0 = the paper's shaft)",
                 "N*m*s/rad", 0.0, 0.0),
        Variable("omega_start", "parameter", "fixed", "shaft speed at the start time",
                 "rad/s", 0.0, display_unit="rpm"),
        Variable("angle_start", "parameter", "fixed", "shaft angle at the start time", "rad",
                 0.0),
        Variable("solver_rtol", "parameter", "fixed",
                 "relative tolerance of the ROS2 integrator (absolute: solver_rtol * "
                 "shaft_speed_eps for the speed)", "1", 1e-6, eps, 0.1),
        Variable("omega", "output", "continuous", "shaft speed w", "rad/s",
                 display_unit="rpm"),
        Variable("angle", "output", "continuous", "shaft angle phi = int w dt", "rad"),
        Variable("resistance_torque", "output", "continuous",
                 "T_r tanh(w/eps) + c_v w, the torque the shaft loses", "N*m"),
        Variable("kinetic_energy", "output", "continuous", "I_f w^2 / 2", "J"),
        Variable("W_drive", "output", "continuous", "work received, int torque * w dt", "J"),
        Variable("W_res", "output", "continuous", "work lost to resistance and damping", "J"),
    ]


class ShaftState:
    """Integrator state: time, speed, angle, the two work integrals, the next substep size."""

    __slots__ = ("t", "omega", "angle", "W_drive", "W_res", "h")

    def __init__(self, t: float, omega: float, angle: float, W_drive: float = 0.0,
                 W_res: float = 0.0, h: float = 0.0) -> None:
        self.t, self.omega, self.angle = t, omega, angle
        self.W_drive, self.W_res, self.h = W_drive, W_res, h

    def as_tuple(self) -> tuple[float, ...]:
        return (self.t, self.omega, self.angle, self.W_drive, self.W_res, self.h)


def shaft_rhs(omega: float, torque: float, inertia: float, T_r: float, eps: float,
              damping: float) -> tuple[float, float, float, float, float]:
    """Right-hand side and its speed derivatives (MODEL.md 5).

    Returns (w', phi', W_drive', W_res', dw'/dw) with w' = (T - T_r tanh(w/eps) - c_v w)/I_f,
    phi' = w, W_drive' = T w, W_res' = (T_r tanh(w/eps) + c_v w) w.
    """
    sgn = math.tanh(omega / eps)
    loss = T_r * sgn + damping * omega
    dloss = T_r * (1.0 - sgn * sgn) / eps + damping
    return ((torque - loss) / inertia, omega, torque * omega, loss * omega, -dloss / inertia)


def ros2_advance(state: ShaftState, t_end: float, torque: float, inertia: float, T_r: float,
                 eps: float, damping: float, rtol: float) -> ShaftState:
    """Integrate from ``state.t`` to ``t_end`` with the torque held; return the new state.

    ROS2: (1 - g h J) k1 = f(y), (1 - g h J) k2 = f(y + h k1) - 2 k1, y+ = y + h (3 k1 + k2)/2,
    error = h (k1 + k2) / 2 (difference to the embedded Euler solution y + h k1).  J is the
    exact Jacobian; the angle and work rows are quadratures of w (lower-triangular J), so each
    stage needs one scalar division.  Raises ArithmeticError on a non-finite result or when
    the substep budget is exhausted.
    """
    t, w, phi, wd, wr = state.t, state.omega, state.angle, state.W_drive, state.W_res
    span = t_end - t
    h = state.h if state.h > 0.0 else span
    atol_w = rtol * eps
    atol_phi = rtol * max(eps * span, 1e-12)
    g = ROS2_GAMMA
    for _ in range(MAX_SUBSTEPS):
        remaining = t_end - t
        if remaining <= 1e-14 * max(1.0, abs(t_end)):
            return ShaftState(t_end, w, phi, wd, wr, h)
        step = min(h, remaining)
        f_w, f_phi, f_wd, f_wr, j_ww = shaft_rhs(w, torque, inertia, T_r, eps, damping)
        # derivatives of the quadrature rows with respect to w (lower-triangular Jacobian)
        sgn = math.tanh(w / eps)
        j_wr = (T_r * sgn + damping * w) + w * (T_r * (1.0 - sgn * sgn) / eps + damping)
        den = 1.0 - g * step * j_ww
        k1_w = f_w / den
        k1_phi = f_phi + g * step * k1_w
        k1_wd = f_wd + g * step * torque * k1_w
        k1_wr = f_wr + g * step * j_wr * k1_w
        f2_w, f2_phi, f2_wd, f2_wr, _ = shaft_rhs(w + step * k1_w, torque, inertia, T_r, eps,
                                                  damping)
        k2_w = (f2_w - 2.0 * k1_w) / den
        k2_phi = f2_phi - 2.0 * k1_phi + g * step * k2_w
        k2_wd = f2_wd - 2.0 * k1_wd + g * step * torque * k2_w
        k2_wr = f2_wr - 2.0 * k1_wr + g * step * j_wr * k2_w
        err_w = 0.5 * step * (k1_w + k2_w) / (atol_w + rtol * abs(w))
        err_phi = 0.5 * step * (k1_phi + k2_phi) / (atol_phi + rtol * abs(phi))
        err = math.sqrt(0.5 * (err_w * err_w + err_phi * err_phi))
        if not math.isfinite(err):
            raise ArithmeticError(f"non-finite shaft state at t = {t!r} s")
        if err <= 1.0:
            t += step
            w += 0.5 * step * (3.0 * k1_w + k2_w)
            phi += 0.5 * step * (3.0 * k1_phi + k2_phi)
            wd += 0.5 * step * (3.0 * k1_wd + k2_wd)
            wr += 0.5 * step * (3.0 * k1_wr + k2_wr)
        factor = 5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 / math.sqrt(err)))
        # an accepted step clipped to t_end says nothing against the unclipped size h
        h = max(h, step * factor) if (err <= 1.0 and step < h) else step * factor
    raise ArithmeticError(f"more than {MAX_SUBSTEPS} substeps between {state.t!r} and "
                          f"{t_end!r} s")


class DrivetrainInertiaSlave(ProjectSlave):
    """FMI 2.0 CS slave of the output shaft: inertia, resistance torque, viscous damping."""

    author = "wetclutch project"
    description = ("Drivetrain output shaft of the wet clutch (Li et al., Appl. Sci. 2024, 14, "
                   "7751, Eq. 17): inertia with a resistance torque vanishing at standstill and "
                   "optional viscous damping; input torque, outputs speed and angle")
    license = "MIT"
    log_categories = standard_log_categories(
        "Mode changes, integrator statistics at termination")
    STATE_FORMAT = STATE_FORMAT
    WRONG_REFERENCE = "{action}: value reference {vr} is not a {kind} variable"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._open_instance(MODEL_IDENTIFIER, "1.0", build_catalogue(default_shaft_values()),
                            start_value=float)
        self._state = self._initial_state()
        self._substeps = 0

    # -- values -------------------------------------------------------------------------------
    def _initial_state(self) -> ShaftState:
        return ShaftState(self._start_time, self._values["omega_start"],
                          self._values["angle_start"])

    def _value_of(self, var: Variable) -> float:
        if var.causality != "output":
            return self._values[var.name]
        s, v = self._state, self._values
        if var.name == "omega":
            return s.omega
        if var.name == "angle":
            return s.angle
        if var.name == "resistance_torque":
            return v["T_r"] * math.tanh(s.omega / v["shaft_speed_eps"]) \
                + v["viscous_damping"] * s.omega
        if var.name == "kinetic_energy":
            return 0.5 * v["I_f"] * s.omega * s.omega
        if var.name == "W_drive":
            return s.W_drive
        return s.W_res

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

    def _no_such_type(self, kind: str, vrs) -> None:
        self._error(f"{kind}: this FMU has only Real variables (value references {list(vrs)})")

    def get_integer(self, vrs):
        self._no_such_type("get Integer", vrs)
        return [0] * len(vrs)

    def get_boolean(self, vrs):
        self._no_such_type("get Boolean", vrs)
        return [False] * len(vrs)

    def get_string(self, vrs):
        self._no_such_type("get String", vrs)
        return [""] * len(vrs)

    def set_integer(self, vrs, values):
        self._no_such_type("set Integer", vrs)

    def set_boolean(self, vrs, values):
        self._no_such_type("set Boolean", vrs)

    def set_string(self, vrs, values):
        self._no_such_type("set String", vrs)

    # -- the state machine (checks in ProjectSlave) -------------------------------------------
    def _experiment_set_up(self, tolerance: float | None) -> None:
        self._state = self._initial_state()

    def _initialization_exited(self) -> None:
        self._state = self._initial_state()

    def _fmu_time(self) -> float:
        return self._state.t

    def _advance(self, current_time: float, step_size: float) -> bool:
        """ROS2 from current_time to current_time + step_size with the torque held."""
        t = self._state.t
        v = self._values
        if not math.isfinite(v["torque"]):
            return self._discard(f"step at t = {t!r} s not taken: torque = "
                                 f"{v['torque']!r} N*m is not finite")
        start = ShaftState(*self._state.as_tuple())
        start.t = current_time  # absorb the master's round-off
        try:
            self._state = ros2_advance(start, current_time + step_size, v["torque"],
                                       v["I_f"], v["T_r"], v["shaft_speed_eps"],
                                       v["viscous_damping"], v["solver_rtol"])
        except ArithmeticError as exc:
            return self._discard(f"integration failed ({exc}); state kept at {t!r} s")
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
