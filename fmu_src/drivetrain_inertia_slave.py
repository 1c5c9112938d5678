"""The driveline beyond the clutch as an FMI 2.0 Co-Simulation slave (pythonfmu): a torsionally
compliant shaft from the clutch hub to the load inertia.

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

Integration (the kernels of ``wetclutch_core/shaft_kernel.py``, wrapped here by
:func:`linear_exact_advance` and :func:`ros2_advance`): in closed form: the shaft with its
loss linearised at the step's start is linear with constant coefficients, so the step and every
quadrature are sums of exponentials of the 2x2 system's eigenvalues, taken in one piece where
an a-priori bound puts the linearisation error below a tenth of the tolerance (the load spinning
or held at standstill: nearly every step), else in step-doubled exponential Rosenbrock-Euler
substeps (the break-away).  Where that does not reach the tolerance within its substep budget,
the L-stable two-stage Rosenbrock method ROS2 (Verwer et al., SIAM J. Sci. Comput. 20, 1999;
gamma = 1 + 1/sqrt 2) with its embedded first-order solution for step-size control (the step
factor and its SAFETY / MIN_FACTOR / MAX_FACTOR are the core solver's,
``wetclutch_core/step_control.py``, also shipped in the FMU as ``wetclutch_step_control.py``),
on (theta, w) with the exact 2x2 Jacobian, takes the step; the angle and the work integrals are
quadratures (the lower-triangular rows of the Jacobian).  L-stability matters at standstill,
where d(T_r sgn)/dw = T_r / shaft_speed_eps makes the load equation stiff (lambda ~ -2e5 1/s).

Compiled step (docs/FMU.md, "Compiled steps", "Drivetrain"): the kernels are numba functions on
floats and tuples; :meth:`DrivetrainInertiaSlave._advance` calls ``shaft_step`` and the
project's FMU binary calls ``drivetrain_step``, a numba ``cfunc`` around the same compiled
``shaft_step``, for every ordinary doStep without entering Python (so both give bit-identical
numbers, and a restored FMU state replays bit-identically whichever path takes a step).  What
it does not take (a step the FMI rules or the coupling limit refuse, a non-finite input, a
failed integration) comes here and is logged.  The FMU finds the kernels in the installed
``wetclutch_core`` or in the copy bundled in the FMU (``wetclutch_core_locator``, as the clutch
FMU does, with numba's cache shipped); where numba or the package cannot be loaded the same
source runs as plain Python (:func:`load_kernel`; the same numbers, every step in Python).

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
from array import array
from pathlib import Path
from typing import Any

import wetclutch_fmu_common as fmi

MODEL_IDENTIFIER = "drivetrain_inertia"
HERE = Path(__file__).resolve().parent
#: Written by build_fmu.py into the FMU's resources: the declaration and start value of every
#: shaft parameter (wetclutch_core.cosim.driveline.drivetrain_declarations of the project's
#: default clutch set; name -> start, unit, description, tunable, positive).
DEFAULTS_FILE = "drivetrain_inertia_defaults.json"
STATE_FORMAT = "drivetrain-shaft-fmu-state"
STATE_VERSION = 4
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


class Variable(fmi.CatalogueVariable):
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
    """The parameters of one step: the hub speed held, the load and the shaft."""

    __slots__ = ("hub", "inertia", "T_r", "eps", "k", "c", "damping")

    def __init__(self, hub: float, inertia: float, T_r: float, eps: float, k: float, c: float,
                 damping: float) -> None:
        self.hub, self.inertia, self.T_r, self.eps = hub, inertia, T_r, eps
        self.k, self.c, self.damping = k, c, damping

    def as_tuple(self) -> tuple[float, ...]:
        """The kernels' model tuple (u, I_load, T_r, eps, k, c, c_v)."""
        return tuple(map(float, (self.hub, self.inertia, self.T_r, self.eps, self.k, self.c,
                                 self.damping)))


# ---------------------------------------------------------------------------------------------
# The kernels (wetclutch_core/shaft_kernel.py): compiled with numba where it works
# ---------------------------------------------------------------------------------------------
#: where the kernels' source lies in the FMU: the bundled core (wetclutch_core_locator)
KERNEL_SOURCE = Path("wetclutch_core") / "shaft_kernel.py"


def _plain_python_kernel():
    """The kernels' source run as plain Python (no numba): the bundled core's copy, else the
    installed package's."""
    import importlib.util

    import wetclutch_core_locator as locator

    candidates = [HERE / locator.CORE_BUNDLE / KERNEL_SOURCE]
    installed = locator._installed_core_dir()
    if installed is not None:
        candidates.append(installed.parent / KERNEL_SOURCE)
    path = next((p for p in candidates if p.is_file()), None)
    if path is None:
        raise ImportError(f"the drivetrain kernels ({KERNEL_SOURCE}) are not in the FMU")
    spec = importlib.util.spec_from_file_location("wetclutch_shaft_kernel_python", path)
    module = importlib.util.module_from_spec(spec)
    module.PURE_PYTHON = True  # read by the module: the decorators leave the functions alone
    spec.loader.exec_module(module)
    return module


def load_kernel():
    """(kernel module, how it runs): ``wetclutch_core.shaft_kernel`` compiled by numba
    (the installed core, else the one bundled in the FMU: wetclutch_core_locator), or, when
    that fails, the same source as plain Python (the same numbers; no compiled step)."""
    try:
        from wetclutch_core_locator import load_core

        core = load_core()
        from wetclutch_core import shaft_kernel

        if not shaft_kernel.HAVE_NUMBA:
            return shaft_kernel, "plain Python (numba is not available)"
        shaft_kernel.warm()  # compiles (or loads the cache) now, not at the first step
        return shaft_kernel, (f"compiled (numba; wetclutch_core {core['source']}: "
                              f"{core['path']}{core['note']})")
    except Exception as exc:  # the steps in plain Python: correct, slower
        return _plain_python_kernel(), f"plain Python ({exc!r})"


_K, KERNEL_NOTE = load_kernel()
#: constants of the integrators (the kernels')
ROS2_GAMMA, ERROR_EXPONENT, MAX_SUBSTEPS = _K.ROS2_GAMMA, _K.ERROR_EXPONENT, _K.MAX_SUBSTEPS
MAX_EXP_SUBSTEPS, LOCKED_DAMPING = _K.MAX_EXP_SUBSTEPS, _K.LOCKED_DAMPING


def _integration_state(state: ShaftState) -> tuple[float, ...]:
    return tuple(map(float, state.as_tuple()[:10]))


def ros2_advance(state: ShaftState, t_end: float, model: ShaftModel, rtol: float) -> ShaftState:
    """Integrate from ``state.t`` to ``t_end`` with the hub speed held by ROS2
    (``shaft_kernel.ros2``); return the new state.  Raises ArithmeticError on a non-finite
    result or when the substep budget is exhausted."""
    code, s, t = _K.ros2(_integration_state(state), float(t_end), model.as_tuple(), float(rtol))
    if code == _K.STATE_NOT_FINITE:
        raise ArithmeticError(f"non-finite shaft state at t = {t!r} s")
    if code != _K.OK:
        raise ArithmeticError(f"more than {MAX_SUBSTEPS} substeps between {state.t!r} and "
                              f"{t_end!r} s")
    return ShaftState(*s)


def linear_exact_advance(state: ShaftState, t_end: float, model: ShaftModel,
                         rtol: float) -> ShaftState | None:
    """The step from ``state.t`` to ``t_end`` in closed-form pieces
    (``shaft_kernel.linear_exact``); None where that does not reach the tolerance (the caller
    integrates with :func:`ros2_advance`)."""
    done, s = _K.linear_exact(_integration_state(state), float(t_end), model.as_tuple(),
                              float(rtol))
    return ShaftState(*s) if done else None


def mean_torque_response(model: ShaftModel, twist: float, omega: float,
                         h: float) -> tuple[float, float]:
    """(T_free, Z): the mean shaft torque over a step of length h from (theta, w) with the hub
    speed u held is T_free + Z u (``shaft_kernel.mean_torque_response``)."""
    return _K.mean_torque_response(model.as_tuple(), float(twist), float(omega), float(h))


def hub_mean_and_end(w0: float, torque: float, damping: float, inertia: float,
                     load: float, h: float, slip: float = 0.0,
                     rate: float = 0.0) -> tuple[float, float, bool]:
    """The hub's (mean speed, end speed, locked) over a step (``shaft_kernel.
    hub_mean_and_end``)."""
    return _K.hub_mean_and_end(*map(float, (w0, torque, damping, inertia, load, h, slip, rate)))


def coupling_torque(model: ShaftModel, twist: float, omega: float, h: float,
                    hub: tuple[float, float, float, float], rate: float = 0.0) -> float:
    """The load torque for the hub to hold over the next step (``shaft_kernel.
    coupling_torque``); ``hub`` = (w_hub, T_hub, D, I) at the step's start."""
    return _K.coupling_torque(model.as_tuple(), float(twist), float(omega), float(h),
                              *map(float, hub), float(rate))


class DrivetrainInertiaSlave(fmi.RealVariablesOnly, fmi.ProjectSlave):
    """FMI 2.0 CS slave of the driveline: compliant shaft (k, c) driving the load inertia."""

    author = "wetclutch project"
    description = ("Driveline beyond the wet clutch (Li et al., Appl. Sci. 2024, 14, 7751, "
                   "Eq. 17 split at a compliant shaft): torsional shaft stiffness and damping "
                   "driving the load inertia with a resistance torque vanishing at standstill; "
                   "input hub speed, output shaft torque")
    license = "MIT"
    log_categories = fmi.standard_log_categories(
        "Mode changes, integrator statistics at termination")
    STATE_FORMAT = STATE_FORMAT
    STATE_VERSION = STATE_VERSION
    WRONG_REFERENCE = "{action}: value reference {vr} is not a {kind} variable"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._open_instance(MODEL_IDENTIFIER, "1.0", build_catalogue(shaft_parameters()),
                            start_value=float)
        self._state = self._initial_state()
        self._limits = coupling_limits()
        self._step_limits = (float(self._limits["max_step_hub_model"]),
                             float(self._limits["max_step_speed_only"]), fmi.TIME_MATCH_RTOL)
        by_name = {var.name: var for var in self._catalogue}
        if sorted(self.OUTPUT_ORDER) != sorted(v.name for v in self._catalogue
                                               if v.causality == "output"):
            raise RuntimeError("OUTPUT_ORDER does not list every output")
        self._output_vrs = [by_name[name].value_reference for name in self.OUTPUT_ORDER]
        self._input_vrs = [by_name[name].value_reference for name in _K.INPUT_ORDER]
        self._event(f"drivetrain kernels: {KERNEL_NOTE}")
        self._native_floats, self._native_context = self._compiled_step(by_name)

    # -- the compiled step (shaft_kernel.drivetrain_step; docs/FMU.md, "Compiled steps") -----
    def _compiled_step(self, by_name: dict[str, Variable]):
        """The arrays of the compiled doStep for this instance (the shaft state and limits;
        the context), or (None, None): every step in Python (WETCLUTCH_FMU_PYTHON_STEP=1, or
        the kernels run as plain Python)."""
        if self._python_steps_asked():
            return None, None
        if getattr(_K, "drivetrain_step", None) is None:
            return None, None
        floats = array("d", [math.nan] * _K.N_FLOATS)
        vrs = [by_name[n].value_reference for n in (*_K.INPUT_ORDER, *_K.PARAMETER_ORDER,
                                                     *_K.OUTPUT_ORDER)]
        context = array("q", [floats.buffer_info()[0], len(self._buf_values), *vrs])
        if len(context) != _K.N_CONTEXT:
            raise RuntimeError("the compiled step's context does not fit its kernel")
        return floats, context

    def native_step(self) -> tuple[int, ...]:
        if self._native_context is None:
            return ()
        return (fmi.NATIVE_ADDRESS, _K.drivetrain_step.address,
                self._native_context.buffer_info()[0])

    def _native_take_over(self) -> bool:
        floats = self._native_floats
        if floats is None or self._mode != fmi.MODE_STEP:
            return False
        floats[:_K.N_STATE] = array("d", self._state.as_tuple())
        floats[_K.F_LIMIT_HUB], floats[_K.F_LIMIT_SPEED], floats[_K.F_TIME_RTOL] = \
            self._step_limits
        return True

    def _native_give_back(self) -> None:
        # the state the compiled steps reached, and the inputs they took from the buffer
        self._state = ShaftState.from_tuple(self._native_floats[:_K.N_STATE])
        values, held = self._buf_values, self._values
        for name, vr in zip(_K.INPUT_ORDER, self._input_vrs, strict=True):
            held[name] = values[vr]

    # -- values -------------------------------------------------------------------------------
    def _initial_state(self) -> ShaftState:
        v = self._values
        return ShaftState(self._start_time, v["twist_start"], v["omega_start"], v["angle_start"])

    def _parameters(self) -> tuple[float, ...]:
        v = self._values
        return tuple(float(v[name]) for name in _K.PARAMETER_ORDER)

    #: the outputs in the order :meth:`_output_values` computes them (the kernel's)
    OUTPUT_ORDER = _K.OUTPUT_ORDER

    def _outputs_now(self) -> tuple[float, ...]:
        """Every output now (``shaft_kernel.shaft_outputs``, as the compiled step writes them)."""
        return _K.shaft_outputs(tuple(map(float, self._state.as_tuple())),
                                float(self._values["omega_hub"]), self._parameters())

    def _value_of(self, var: Variable) -> float:
        if var.causality != "output":
            return self._values[var.name]
        return self._outputs_now()[self.OUTPUT_ORDER.index(var.name)]

    def _output_values(self):
        """Every output in one pass (the values :meth:`_value_of` gives one by one)."""
        return zip(self._output_vrs, self._outputs_now(), strict=True)

    def _take_input(self, var: Variable, value: float) -> None:
        """An input the C binary set (finite, within its min/max, in a mode that allows it):
        held as a set_real of it would hold it."""
        self._values[var.name] = value

    @staticmethod
    def _parameter_problem(var: Variable, value: float) -> str:
        """Why ``value`` is refused for the parameter ``var`` ('' = it is not): its bounds."""
        lower = var.min if var.min is not None else -math.inf
        upper = var.max if var.max is not None else math.inf
        if not (math.isfinite(value) and lower <= value <= upper):
            allowed = f">= {lower:g}" if upper == math.inf else f"in [{lower:g}, {upper:g}]"
            return (f"{var.name} = {value!r} {var.unit} rejected: must be a finite number "
                    f"{allowed}")
        return ""

    def _set_problem(self, var: Variable, value: Any) -> str:
        refusal = self._set_refusal(var)
        if refusal or var.causality == "input":
            return refusal  # an invalid input is held with a warning, not refused
        try:
            value = float(value)
        except (TypeError, ValueError):
            return f"{var.name} = {value!r}: not a Real value"
        return self._parameter_problem(var, value)

    def _set_snapshot(self) -> Any:
        return dict(self._values), self._state

    def _set_restore(self, snapshot: Any) -> None:
        self._values, self._state = snapshot

    def _store_input(self, var: Variable, value: float) -> None:
        """Hold an input; one that is not finite, or a negative hub_inertia, with a warning:
        every doStep is discarded until a valid value is set (``shaft_kernel.inputs_valid``;
        hub_inertia = 0 means no hub model)."""
        if var.name == "hub_inertia" and value < 0.0:
            self._values[var.name] = value
            return self._warning(f"hub_inertia = {value!r} kg*m2 is negative (0: no hub "
                                 "model; else the clutch's hub_inertia, > 0): every "
                                 "fmi2DoStep is discarded until a valid value is set")
        return super()._store_input(var, value)

    def _set_one(self, var: Variable, value: Any) -> None:
        """Apply one set; log and ignore it when the FMI rules or the physics forbid it."""
        if self._set_refused(var):
            return None
        value = float(value)
        if var.causality == "input":
            return self._store_input(var, value)
        problem = self._parameter_problem(var, value)
        if problem:
            return self._error(problem)
        self._values[var.name] = value
        if self._mode != fmi.MODE_STEP:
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
        """One step by ``shaft_kernel.shaft_step`` (the compiled step's own function): the
        shaft driven by the hub's predicted mean speed over the step where the hub model is
        connected (docs/COSIMULATION.md, "Coupling"), else by omega_hub; then the load torque
        for the hub's next step (output torque_coupling).  What the kernel does not take is
        logged here: a non-finite hub speed or a failed integration (fmi2Discard), a step
        larger than the coupling supports (fmi2Error)."""
        t = self._state.t
        v = self._values
        inputs = tuple(float(v[name]) for name in _K.INPUT_ORDER)
        try:
            code, shaft, detail = _K.shaft_step(
                tuple(map(float, self._state.as_tuple())), inputs, self._parameters(),
                self._step_limits, float(current_time), float(step_size))
        except ArithmeticError as exc:  # plain Python only: the compiled kernels do not raise
            return self._discard(f"integration failed ({exc}); state kept at {t!r} s")
        if code == _K.OK:
            self._state = ShaftState.from_tuple(shaft)
            return True
        if code == _K.HUB_NOT_FINITE:
            return self._discard(f"step at t = {t!r} s not taken: omega_hub = "
                                 f"{v['omega_hub']!r} rad/s is not finite")
        if code == _K.INPUT_INVALID:
            bad = ", ".join(f"{name} = {v[name]!r}" for name in _K.INPUT_ORDER
                            if not math.isfinite(v[name])
                            or (name == "hub_inertia" and v[name] < 0.0))
            return self._discard(f"step at t = {t!r} s not taken, invalid input: {bad} (every "
                                 "input finite, hub_inertia >= 0): set a valid value")
        if code in (_K.STEP_TOO_LARGE, _K.STEP_TOO_LARGE_HUB_MODEL):
            limit = detail
            how = ("" if code == _K.STEP_TOO_LARGE_HUB_MODEL else
                   f"; with the hub model connected (clutch.hub_damping, hub_inertia, "
                   f"hub_time, torque, load_torque_held -> drivetrain.hub_*, "
                   f"drivetrain.torque_coupling -> clutch.T_load) up to "
                   f"{self._limits['max_step_hub_model']:g} s")
            self._error(f"communicationStepSize = {step_size!r} s is larger than the largest "
                        f"step this coupling is stable at, {limit:g} s{how}: use a step of at "
                        f"most {limit:g} s")
            return False
        if code == _K.STATE_NOT_FINITE:
            why = f"non-finite shaft state at t = {detail!r} s"
        else:
            why = (f"more than {MAX_SUBSTEPS} substeps between {current_time!r} and "
                   f"{current_time + step_size!r} s")
        return self._discard(f"integration failed ({why}); state kept at {t!r} s")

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
    def _state_problem_of(cls, state: dict[str, Any]) -> str:
        """The drivetrain's part of a valid state: every value finite, hub_inertia >= 0, the
        shaft state of its size with a finite time."""
        problem = super()._state_problem_of(state)
        if problem:
            return problem
        values = state["values"]
        problem = cls._finite_problem(values, values)
        if problem:
            return problem
        if values.get("hub_inertia", 0.0) < 0.0:
            return f"hub_inertia = {values['hub_inertia']!r} is negative"
        shaft = state.get("shaft")
        if not isinstance(shaft, tuple) or len(shaft) != _K.N_STATE or not math.isfinite(
                shaft[0]):
            return "the shaft state is not one of this FMU (size or time)"
        return ""

    @classmethod
    def _state_document(cls, state: dict[str, Any]) -> dict[str, Any]:
        """JSON form with every float as float.hex (exact round trip, also for NaN and inf)."""
        return {"format": state["format"], "version": state["version"],
                "mode": state["mode"], "start_time": float(state["start_time"]).hex(),
                "values": {k: float(v).hex() for k, v in state["values"].items()},
                "shaft": fmi.hex_floats(state["shaft"])}

    @classmethod
    def _state_from_document(cls, doc: dict[str, Any]) -> dict[str, Any]:
        """Inverse of :meth:`_state_document`."""
        doc["start_time"] = float.fromhex(doc["start_time"])
        doc["values"] = {k: float.fromhex(v) for k, v in doc["values"].items()}
        doc["shaft"] = tuple(float.fromhex(v) for v in doc["shaft"])
        return doc
