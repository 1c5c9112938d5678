"""The wet clutch as an FMI 2.0 Co-Simulation slave (pythonfmu), thin over ``wetclutch_core``.

Contract (docs/FMU.md has the user-facing version):

- Every FMI call translates to :class:`wetclutch_core.solver.Stepper` calls.  ``fmi2DoStep``
  holds the inputs over the step (canInterpolateInputs = false) and integrates with the core's
  adaptive Rosenbrock solver to ``t + h``; the outputs are those of ``model.output_row``.
- The variable list (:func:`build_catalogue`) is generated: the inputs and outputs (names,
  units, display units, envelopes as min/max, descriptions, output indices) from
  ``wetclutch_core.interface`` (:func:`~wetclutch_core.interface.fmu_input_variables`,
  :func:`~wetclutch_core.interface.fmu_output_variables`), one parameter per field of
  ``ClutchParameters`` (from ``parameters.fields_info()``); declared here are only what the FMU
  adds: its own parameters (:data:`FMU_PARAMETERS`) and two derived outputs.  ``build_fmu.py``
  reads the same catalogue to complete modelDescription.xml and the variable table of
  docs/FMU.md.
- Robustness: no method lets an exception escape (pythonfmu 0.7's prebuilt binary, the
  fallback, would turn it into fmi2Fatal).  A refused ``set`` (a parameter the core rejects, a
  call the mode forbids) is logged with status fmi2Error, which the project's binary
  (fmu_src/c) returns; an input that is not finite or outside the core's envelope is held with
  a warning (fmi2Warning) and every ``doStep`` is answered with fmi2Discard until it is valid
  (an input the shaft mode does not use is ignored, whatever its value); a solver failure is a
  discard after rolling the solver back to the step's start, the time reported as
  ``fmi2LastSuccessfulTime``.
- The metric outputs (``lockup_time``, ``lockup_energy``, ``peak_torque``,
  ``lockup_overshoot``) are read at the
  solver's accepted steps inside each doStep (``wetclutch_core.fmu_metrics``), not at the
  communication points, so they do not move with the master's step.
- FMU state (get/set/serialize) is the full stepper state (t, y, next step size, counters, the
  actuator lag's memory), the metric trackers, every variable value and the mode, so a
  restored instance replays bit-identically.  The
  serialized form is JSON with floats written as ``float.hex`` (exact, and never pickle).

The model-independent FMI layer (variable registration, the mode checks, get/set dispatch, the
doStep communication-point checks, the JSON framing of FMU states) is
``wetclutch_fmu_common.ProjectSlave``, shared with the drivetrain FMU; how ``wetclutch_core`` is
found is ``wetclutch_core_locator.load_core``.  Both are bundled beside this file in the FMU's
resources, with this module's parts: ``wetclutch_fmu_values`` (the variable catalogue and the
value access), ``wetclutch_fmu_native`` (the hand-over to the compiled step) and
``wetclutch_fmu_state`` (FMU state); this module holds the slave class, its core objects, the
state machine's hooks and the step.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from wetclutch_core_locator import load_core
from wetclutch_fmu_common import standard_log_categories

MODEL_IDENTIFIER = "wetclutch"
#: The work budget of one fmi2DoStep: solver steps (0.3-1 s of a 2-core machine).  A step
#: that needs more (a doStep of 1e5 s, a tolerance of 1e-12 over a long step) is discarded
#: with a message saying so, the state at the step's start, instead of blocking the master.
STEP_BUDGET = 50_000

CORE_ORIGIN = load_core()

from wetclutch_fmu_native import ClutchCompiledStep, fmu_step  # noqa: E402
from wetclutch_fmu_state import STATE_FORMAT, STATE_VERSION, ClutchFmuState  # noqa: E402
from wetclutch_fmu_values import (  # noqa: E402
    COUPLING_FILE,
    DEFAULT_PARAMETERS_FILE,
    FMU_PARAMETERS_FILE,
    MIN_RTOL,
    PARAMETER_SOURCES_FILE,
    ClutchValues,
    Variable,
    build_catalogue,
    coupled_step_limit,
    default_parameters,
    fmu_parameter_starts,
    parameter_source_texts,
    rtol_problem,
)

from wetclutch_core.fmu_metrics import (  # noqa: E402
    METRIC_OUTPUTS,
    advance_stepper,
    metric_columns,
    new_tracker,
)
from wetclutch_core.interface import (  # noqa: E402
    ShaftMode,
    output_names,
)
from wetclutch_core.model import output_row_damping  # noqa: E402
from wetclutch_core.solver import (  # noqa: E402
    STATUS_MESSAGES,
    STATUS_TOO_MANY_STEPS,
    SolverError,
    SolverOptions,
    Stepper,
    StepperState,
)

#: what the FMU's build and the tests import from this module (defined in its parts)
__all__ = ["COUPLING_FILE", "DEFAULT_PARAMETERS_FILE", "FMU_PARAMETERS_FILE", "MIN_RTOL",
           "PARAMETER_SOURCES_FILE", "STATE_FORMAT", "STATE_VERSION", "STEP_BUDGET",
           "Variable", "WetClutchSlave", "build_catalogue", "coupled_step_limit",
           "default_parameters", "fmu_parameter_starts", "fmu_step", "parameter_source_texts",
           "rtol_problem"]


# ---------------------------------------------------------------------------------------------
# The slave
# ---------------------------------------------------------------------------------------------
class WetClutchSlave(ClutchValues, ClutchCompiledStep, ClutchFmuState):
    """FMI 2.0 CS slave of the wet multi-disc clutch (Li et al. 2024); see the module docstring."""

    author = "wetclutch project"
    description = ("Wet multi-disc clutch (Li et al., Appl. Sci. 2024, 14, 7751): squeeze films, "
                   "asperity contact, friction/viscous torque, stiff Rosenbrock solver")
    license = "MIT"
    log_categories = standard_log_categories(
        "Mode changes, the core's origin, solver statistics at termination")

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._params = default_parameters(self.resources)
        self._master_rtol: float | None = None
        self._open_instance(MODEL_IDENTIFIER, _core_version(),
                            build_catalogue(self._params, resources=self.resources))
        self._stepper: Stepper | None = None
        self._rollback: StepperState | None = None  # buffers of _snapshot
        self._applied_to: Stepper | None = None  # the stepper that holds the held inputs
        self._inputs_changed = True
        self._outputs: np.ndarray | None = None  # cache of the core output vector
        self._real_out_index = {vr: v.output_index for vr, v in self._by_vr.items()
                                if v.output_index is not None}
        self._input_names = [v.name for v in self._catalogue if v.causality == "input"]
        names = output_names(self._params.n_pairs)
        self._i_slip = names.index("slip")
        self._i_omega_in = names.index("omega_in")
        self._i_fpow = names.index("friction_power")
        self._i_vpow = names.index("viscous_power")
        by_name = {v.name: v.value_reference for v in self._catalogue}
        indexed = [(vr, i) for vr, i in self._real_out_index.items()]
        self._out_vrs = np.array([vr for vr, _ in indexed], dtype=np.intp)
        self._out_idx = np.array([i for _, i in indexed], dtype=np.intp)
        self._vr_power_loss = by_name["power_loss"]
        self._vr_engaged = by_name["engaged"]
        self._buf_view = np.frombuffer(self._buf_values, dtype=np.float64)  # shares memory
        self._hub_vrs = np.array([by_name[n] for n in self._HUB_OUTPUTS], dtype=np.intp)
        #: the metric outputs' trackers (wetclutch_core.fmu_metrics: model state, folded at
        #: every accepted solver step; saved with the FMU state) and their slots
        self._tracker = new_tracker()
        self._metric_vrs = np.array([by_name[n] for n in METRIC_OUTPUTS], dtype=np.intp)
        self._metric_columns = metric_columns(names)
        self._hub_work: np.ndarray | None = None  # output_row_damping's scratch row
        self._coupled_step = coupled_step_limit(self.resources)
        self._native = self._compiled_step(by_name)
        self._load_kernels()

    def _load_kernels(self) -> None:
        """Call each kernel the Python path uses once, on a throwaway stepper: numba loads a
        function's cached machine code at its first call (~70 ms for all of them), and that
        belongs in fmi2Instantiate, not in the host's first get or step (a real-time master's
        first deadline; libcosim's first step).  Nothing of this instance's state is touched;
        a failure here only leaves the loading to the first call."""
        try:
            stepper = Stepper(self._params, self._solver_options(), t0=self._start_time)
            stepper.set_inputs(**self._held_inputs())
            advance_stepper(stepper, self._start_time + 1e-6, new_tracker(),
                            float(self._values["engaged_slip_fraction"]),
                            self._metric_columns)
            out = stepper.output_vector()
            output_row_damping(stepper.state.t, stepper.state.y, stepper.inputs, stepper._P,
                               out.copy(), True)
            stepper.get_state()
        except Exception as exc:  # the first get or step loads them instead
            self._event(f"kernels not loaded at instantiation ({exc!r}); the first call "
                        "loads them")

    # -- the core objects ---------------------------------------------------------------------
    def _solver_options(self) -> SolverOptions:
        """The core's options at the FMU's tolerance, with the work budget of one doStep
        (:data:`STEP_BUDGET`: ``max_steps`` counts the steps of one ``advance``)."""
        base = SolverOptions()
        rtol = self._master_rtol or float(self._values["solver_rtol"])
        return dataclasses.replace(base.tightened(base.rtol / rtol), max_steps=STEP_BUDGET)

    def _ensure_stepper(self) -> Stepper:
        if self._stepper is None:
            self._stepper = Stepper(self._params, self._solver_options(), t0=self._start_time)
            self._outputs = None
        return self._stepper

    def _shaft_mode(self) -> ShaftMode:
        """The shaft mode of the FMU parameter ``shaft_mode`` (checked when set)."""
        return ShaftMode(int(self._values["shaft_mode"]))

    def _held_inputs(self) -> dict[str, Any]:
        """Keyword arguments of Stepper.set_inputs: every interface input and the shaft mode."""
        held = {name: self._values[name] for name in self._input_names}
        held["shaft_mode"] = self._shaft_mode()
        return held

    def _apply_inputs(self, stepper: Stepper) -> None:
        """Give ``stepper`` the held inputs unless it has them already (the core validates
        them: ValueError).  Once per change instead of at every setReal, doStep and getReal:
        that is most of what the FMU layer costs per step.  ``_inputs_changed`` is set by every
        set of an input or an FMU parameter and by a restored state."""
        if self._applied_to is stepper and not self._inputs_changed:
            return
        stepper.set_inputs(**self._held_inputs())
        self._applied_to = stepper
        self._inputs_changed = False

    def _current_outputs(self) -> np.ndarray:
        """The core's output vector at the current time with the current inputs (cached)."""
        if self._outputs is None:
            stepper = self._ensure_stepper()
            try:
                self._apply_inputs(stepper)
            except ValueError:
                pass  # invalid input: outputs keep the last valid inputs; doStep reports it
            self._outputs = stepper.output_vector()  # the stepper's buffer: valid until the
        return self._outputs                           # next step or set, which clear the cache

    # -- the state machine (checks in ProjectSlave) -------------------------------------------
    def _tolerance_problem(self, tolerance: float | None) -> str:
        return "" if tolerance is None else rtol_problem("tolerance", tolerance)

    def _experiment_set_up(self, tolerance: float | None) -> None:
        if tolerance is not None:
            self._master_rtol = float(tolerance)
            self._event(f"tolerance {tolerance:g} from the master replaces solver_rtol")
        self._stepper = None

    def _initialization_entered(self) -> None:
        self._event(f"wetclutch_core from {CORE_ORIGIN['source']} copy "
                    f"{CORE_ORIGIN['path']}{CORE_ORIGIN['note']}")

    def _initialization_exited(self) -> None:
        self._ensure_stepper()

    def _terminating(self) -> None:
        if self._stepper is not None:
            self._event(f"terminated at t = {self._stepper.t!r} s; solver statistics: "
                        f"{self._stepper.counters}")

    def _fmu_time(self) -> float:
        return self._stepper.t

    def _snapshot(self, stepper: Stepper) -> StepperState:
        """The stepper's state at the step's start, for the rollback of a failed step, in
        buffers kept between steps (a fresh copy per step costs more than the FMU layer
        should); the caller restores it with ``set_state``, which copies."""
        st = stepper.state
        snap = self._rollback
        if snap is None or snap.y.shape != st.y.shape or snap.counters.shape != st.counters.shape:
            snap = self._rollback = st.copy()
        else:
            snap.y[:] = st.y
            snap.counters[:] = st.counters
            snap.t, snap.h = st.t, st.h
        return snap

    def _advance(self, current_time: float, step_size: float) -> bool:
        """Integrate to current_time + step_size; a failure restores the step's start state."""
        stepper = self._stepper
        t = stepper.t
        limit = self._coupled_step
        if self._shaft_mode() == ShaftMode.LOAD_TORQUE and step_size > limit * (1.0 + 1e-9):
            self._error(f"communicationStepSize = {step_size!r} s is larger than the largest "
                        f"step the coupled system is stable and energy-true at, {limit:g} s "
                        f"(shaft_mode = {int(ShaftMode.LOAD_TORQUE)}, the .ssp's driveline): use "
                        f"a step of at most {limit:g} s")
            return False
        try:
            self._apply_inputs(stepper)
        except ValueError as exc:
            return self._discard(f"step at t = {t!r} s not taken, invalid input: {exc}")
        before = self._snapshot(stepper)
        tracker_before = self._tracker.copy()
        try:
            stepper.state.t = current_time  # absorb the master's round-off
            try:
                # stepper.advance, with the metric outputs folded in at every accepted step
                advance_stepper(stepper, current_time + step_size, self._tracker,
                                float(self._values["engaged_slip_fraction"]),
                                self._metric_columns)
            except SolverError as exc:
                reached = stepper.t
                stepper.set_state(before)
                self._tracker[:] = tracker_before
                if str(exc).startswith(STATUS_MESSAGES[STATUS_TOO_MANY_STEPS]):
                    rtol = stepper.options.rtol
                    return self._discard(
                        f"work budget of one fmi2DoStep reached: {STEP_BUDGET} solver steps "
                        f"took the step {current_time!r} -> {current_time + step_size!r} s only "
                        f"to {reached!r} s (tolerance {rtol:g}); state restored to the last "
                        f"successful time {before.t!r} s: use a smaller communication step "
                        f"(docs/FMU.md: 1e-5 to 0.5 s) or a looser tolerance (solver_rtol, "
                        f"default {SolverOptions().rtol:g})")
                return self._discard(f"solver failed ({exc}) within the step {current_time!r} "
                                     f"-> {current_time + step_size!r} s; state restored to the "
                                     f"last successful time {before.t!r} s: retry with a smaller "
                                     "communication step or change the inputs")
            finally:
                self._outputs = None
        except Exception:  # do_step logs it: roll back first
            try:
                stepper.set_state(before)
                self._tracker[:] = tracker_before
            except Exception:
                pass
            raise
        return True

def _core_version() -> str:
    try:
        import wetclutch_core

        return str(wetclutch_core.__version__)
    except Exception:
        return "unknown"
