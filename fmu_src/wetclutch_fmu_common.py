"""The FMI layer shared by the project's pythonfmu slaves (clutch, drivetrain, pressure profile).

Every FMU ships this file in its resources (``build_fmu.py`` puts it into ``project_files``,
like ``pythonfmu_exit_guard.py``) and imports it as a top-level module; nothing here needs
``wetclutch_core`` (the pressure profile FMU does without it; the clutch and the drivetrain
load it for their compiled steps, docs/FMU.md "Compiled steps").

What lives here is the part of the contract of docs/FMU.md that does not depend on the model:

- the variable catalogue entry (:class:`CatalogueVariable`) and its registration with
  pythonfmu, value references in catalogue order;
- the FMI 2.0 state machine (instantiated -> initializationMode -> stepMode -> terminated,
  FMI 2.0 sec. 4.2.4): every call made in a mode that does not allow it is logged with status
  fmi2Error and has no effect (a get in instantiated included: values are readable from
  fmi2EnterInitializationMode on);
- a set call is all or nothing: when one of its values is refused (fmi2Error) none is applied;
- the communication-point checks of ``fmi2DoStep`` (step size > 0, currentCommunicationPoint
  equal to the FMU's time within :data:`TIME_MATCH_RTOL`);
- get/set dispatch by value reference and type, with wrong references logged and answered
  with a fallback value;
- the JSON framing of a serialized FMU state (floats as ``float.hex``: exact, never pickle).

No method lets an exception escape: pythonfmu 0.7's C wrapper would turn it into fmi2Fatal.
The status a call returns is carried by what it logs: the project's C binary (fmu_src/c/)
answers a call during which the slave logged a message with status fmi2Error (fmi2Discard)
with fmi2Error (fmi2Discard); pythonfmu's prebuilt binary, the fallback, cannot.
A model plugs in through the hooks documented on :class:`ProjectSlave`.
"""

from __future__ import annotations

import json
import math
import os
import traceback
from array import array
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status
from pythonfmu_exit_guard import guard_library_exit

MODE_INSTANTIATED = "instantiated"
MODE_INITIALIZATION = "initializationMode"
MODE_STEP = "stepMode"
MODE_TERMINATED = "terminated"
MODES = (MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_STEP, MODE_TERMINATED)

#: |currentCommunicationPoint - t| allowed, relative to max(1, |t|) (float round-off of masters).
TIME_MATCH_RTOL = 1e-9

#: The value buffer shared with the project's C binary (fmu_src/c/fmi2_values.c; docs/FMU.md,
#: "Value access"): its layout version, the access bits of each value reference and the slots
#: of the control array.  The C binary serves fmi2Get{Real,Integer,Boolean} of a readable
#: variable from memory and writes fmi2SetReal of a fast input into it; the slave reads the
#: inputs the C binary wrote (:meth:`ProjectSlave._pull_inputs`) when it is next entered and
#: writes every value after each call that changes one.
BUFFER_LAYOUT_VERSION = 3
ACCESS_READ = 1       # the buffer holds the variable's value
ACCESS_FAST_SET = 2   # a Real input the C binary may set into the buffer (finite, in [lo, hi])
ACCESS_OUTPUT = 4     # an output: served only while CONTROL_VALID is set
#: kind codes of the buffer's kind array (an Enumeration is read as an Integer)
KIND_CODE = {"Real": 0, "Integer": 1, "Enumeration": 1, "Boolean": 2}
#: control slots: outputs current / fast sets allowed (mode) / inputs written by C since the
#: slave last read them / number of refreshes the C binary asked for (statistics) / the
#: compiled step holds the model (armed) / number of steps it took (statistics) / a compiled
#: call is changing the model (left set: it ended in an exception; the slave restores) / gets
#: allowed (mode: not in instantiated).  The first seven are wetclutch_core.native_abi's too
#: (the compiled steps use them); the last only the C binary reads.
(CONTROL_VALID, CONTROL_SET_OK, CONTROL_PENDING, CONTROL_REFRESHES, CONTROL_NATIVE,
 CONTROL_NATIVE_STEPS, CONTROL_NATIVE_BUSY, CONTROL_GET_OK) = range(8)
N_CONTROL = 8
#: kinds of :meth:`ProjectSlave.native_step`'s answer: a C function's address, or the number
#: of a step built into the FMU binary (fmu_src/c/fmi2_native.c)
NATIVE_ADDRESS, NATIVE_BUILTIN = 1, 2
#: an environment variable that, set to 1 at instantiation, keeps every step in Python (a
#: diagnostic: the compiled step and the Python step give the same numbers)
PYTHON_STEP_VARIABLE = "WETCLUTCH_FMU_PYTHON_STEP"

#: pythonfmu variable class of each catalogue kind (pythonfmu 0.7 writes an enumeration as an
#: Integer; build_fmu.py retags it in modelDescription.xml).
PYTHONFMU_TYPE = {"Real": Real, "Integer": Integer, "Enumeration": Integer, "Boolean": Boolean}


def standard_log_categories(events: str) -> dict[str, str]:
    """The log categories every project FMU declares; ``events`` says what logEvents carries."""
    return {
        "logStatusWarning": "Messages with status fmi2Warning",
        "logStatusDiscard": "Messages with status fmi2Discard (a doStep that was not taken)",
        "logStatusError": "Messages with status fmi2Error (rejected calls and values)",
        "logStatusFatal": "Messages with status fmi2Fatal (never sent by this FMU)",
        "logEvents": events,
        "logAll": "All messages",
    }


def hex_floats(values: Iterable[float]) -> list[str]:
    """Every value as ``float.hex`` text (exact round trip, also for NaN and inf)."""
    return [float(v).hex() for v in values]


@dataclass(frozen=True)
class EnumerationType:
    """An FMI 2.0 enumeration type (a SimpleType of TypeDefinitions): item name -> code."""

    name: str
    description: str
    items: dict[str, int]


class CatalogueVariable:
    """One FMU variable: the FMI attributes that build_fmu.complete_model_description reads.

    ``kind`` is Real | Integer | Boolean | Enumeration; ``declared_type`` is the
    :class:`EnumerationType` of an Enumeration (declared in TypeDefinitions) or of an Integer
    that carries its codes (``friction_law``: no TypeDefinition); ``value_reference`` is set
    when the variable is registered (-1 before).
    """

    def __init__(self, name: str, kind: str, causality: str, variability: str,
                 description: str, unit: str | None = None, start: Any = None,
                 min_value: float | None = None, max_value: float | None = None,
                 declared_type: EnumerationType | None = None,
                 display_unit: str | None = None) -> None:
        self.name = name
        self.kind = kind
        self.causality = causality
        self.variability = variability
        self.description = description
        self.unit = unit
        self.display_unit = display_unit
        self.start = start
        self.min = min_value
        self.max = max_value
        self.declared_type = declared_type
        self.value_reference = -1


class ProjectSlave(Fmi2Slave):
    """Base of the project's FMI 2.0 CS slaves: catalogue, state machine, get/set, FMU state.

    A subclass calls :meth:`_open_instance` from ``__init__`` and provides:

    - ``_value_of(var)`` (current value) and ``_set_one(var, value)`` (apply one set; it starts
      with :meth:`_set_refused` and uses :meth:`_store_input` for inputs);
    - ``_fmu_time()`` (the model's current time) and ``_advance(current_time, step_size)``
      (take a step whose communication point :meth:`do_step` has checked; False = discard);
    - optionally the mode hooks ``_experiment_set_up(tolerance)``, ``_initialization_entered()``,
      ``_initialization_exited()``, ``_terminating()`` (a hook that raises leaves the mode
      unchanged; the exception is logged with status fmi2Error);
    - :data:`STATE_FORMAT` and ``_state_document(state)`` / ``_state_from_document(doc)``,
      the JSON form of its ``_get_fmu_state()`` dictionary and back.
    """

    #: ``format`` tag of this FMU's states, serialized or not.
    STATE_FORMAT = "project-fmu-state"
    #: Message for a value reference that is not a variable of the requested type (``action``
    #: is get or set).
    WRONG_REFERENCE = "{action}: value reference {vr} is not a variable of type {kind}"

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Around a subclass's FMU-state methods (called by the C binary directly): a saved
        state includes the inputs set into the value buffer, a restored one rewrites it."""
        super().__init_subclass__(**kwargs)
        get_state = cls.__dict__.get("_get_fmu_state")
        set_state = cls.__dict__.get("_set_fmu_state")
        if get_state is not None:
            def _get_fmu_state(self, _get=get_state):
                self._pull_inputs()
                return _get(self)
            cls._get_fmu_state = _get_fmu_state
        if set_state is not None:
            def _set_fmu_state(self, state, _set=set_state):
                self._native_pull()
                self._buf_control[CONTROL_PENDING] = 0  # the state replaces pending inputs
                errors = self._errors_logged
                try:
                    return _set(self, state)
                finally:
                    if self._errors_logged == errors:  # restored: out of the error state
                        self._step_error = ""
                    self._push_values()
            cls._set_fmu_state = _set_fmu_state

    # -- construction -------------------------------------------------------------------------
    def _open_instance(self, model_identifier: str, version: str,
                       catalogue: list[CatalogueVariable],
                       start_value: Callable[[Any], Any] = lambda start: start,
                       stop_time: float = 4.0, step_size: float = 1e-3) -> None:
        """Exit guard, model name and version, default experiment [0, stop_time] with
        ``step_size``, mode instantiated at start time 0, and every catalogue variable
        registered; inputs and parameters start at ``start_value(var.start)``."""
        guard_library_exit(self.resources, model_identifier)  # pythonfmu 0.7 exit crash
        from pythonfmu.default_experiment import DefaultExperiment

        self.modelName = model_identifier
        self.version = version
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=stop_time,
                                                    step_size=step_size)
        self._buf_control = array("q", [0] * N_CONTROL)
        self._python_steps = 0  # steps taken by do_step (the compiled ones: CONTROL_NATIVE_STEPS)
        # FMI 2.0's error state: the message of the doStep that answered fmi2Error ('' = none);
        # every later doStep is refused until fmi2SetFMUstate restores a state (fmi2Reset
        # makes a new slave)
        self._step_error = ""
        self._in_step = False
        self._errors_logged = 0  # fmi2Error messages logged (the error state; _set's undo)
        self._mode = MODE_INSTANTIATED
        self._start_time = 0.0
        self._catalogue = catalogue
        self._by_vr: dict[int, Any] = {}
        self._values: dict[str, Any] = {}  # inputs and parameters, FMI representation
        for var in catalogue:
            if var.causality != "output":
                self._values[var.name] = start_value(var.start)
            self._register(var)
        self._open_buffer()

    # -- the value buffer shared with the C binary ------------------------------------------
    def _open_buffer(self) -> None:
        """Allocate the value buffer (one slot per value reference, never reallocated: the
        C binary keeps its address for the life of this object)."""
        n = len(self._catalogue)
        if sorted(self._by_vr) != list(range(n)):
            raise RuntimeError("value references are not 0..n-1: no value buffer")
        self._buf_values = array("d", [math.nan] * n)
        self._buf_kind = array("b", [KIND_CODE[v.kind] for v in self._catalogue])
        self._buf_lo = array("d", [-math.inf] * n)
        self._buf_hi = array("d", [math.inf] * n)
        access = []
        for v in self._catalogue:
            bits = ACCESS_READ
            if v.causality == "output":
                bits |= ACCESS_OUTPUT
            elif v.causality == "input" and v.kind == "Real":
                bits |= ACCESS_FAST_SET
                vr = v.value_reference
                self._buf_lo[vr] = -math.inf if v.min is None else float(v.min)
                self._buf_hi[vr] = math.inf if v.max is None else float(v.max)
            access.append(bits)
        self._buf_access = array("b", access)
        self._fast_inputs = [v for v in self._catalogue if v.causality == "input"
                             and v.kind == "Real"]
        self._push_values()

    def value_buffers(self) -> tuple[int, ...]:
        """What the C binary reads once per instance: (layout version, n, the addresses of the
        values, kind, access, lo, hi and control arrays)."""
        return (BUFFER_LAYOUT_VERSION, len(self._buf_values),
                *(a.buffer_info()[0] for a in (self._buf_values, self._buf_kind,
                                               self._buf_access, self._buf_lo, self._buf_hi,
                                               self._buf_control)))

    # -- the compiled step (docs/FMU.md, "Compiled steps") -----------------------------------
    def native_step(self) -> tuple[int, ...]:
        """What the C binary reads once per instance: (kind, function, context) of a step it
        may take without Python (``NATIVE_ADDRESS``: the function's address, called as
        ``int32 f(double t, double h, const int64* context, double* values, int64* control)``;
        ``NATIVE_BUILTIN``: the number of a step built into the binary), or () for none.
        The binary calls it only while the control slot CONTROL_NATIVE is set
        (:meth:`_native_arm`); it answers 1 when it took the step (outputs written, outputs
        valid) and anything else, with the model untouched (or restorable:
        CONTROL_NATIVE_BUSY), to send the step to :meth:`do_step`."""
        return ()

    def _python_steps_asked(self) -> bool:
        """True (and logged) when WETCLUTCH_FMU_PYTHON_STEP=1 keeps this instance's steps in
        Python; read once, at instantiation."""
        if os.environ.get(PYTHON_STEP_VARIABLE, "").strip() != "1":
            return False
        self._event(f"{PYTHON_STEP_VARIABLE}=1: every step in Python")
        return True

    def _native_take_over(self) -> bool:
        """Give the compiled step the model's state now (a subclass with one); False: not
        possible now (the steps stay in Python)."""
        return False

    def _native_give_back(self) -> None:
        """Take the model's state back from the compiled step (a subclass with one)."""

    def _native_arm(self) -> None:
        """After a step taken in Python: let the compiled step take the next ones."""
        control = self._buf_control
        if (control[CONTROL_NATIVE] or self._mode != MODE_STEP or not control[CONTROL_VALID]
                or control[CONTROL_PENDING] or self._step_error):
            return
        try:
            if self._native_take_over():
                control[CONTROL_NATIVE] = 1
        except Exception as exc:
            self._event(f"compiled step not armed: {exc!r}")

    def _native_pull(self) -> None:
        """Before any Python code of the slave runs: the model's state back from the compiled
        step, if it holds it."""
        control = self._buf_control
        if control[CONTROL_NATIVE]:
            control[CONTROL_NATIVE] = 0
            self._native_give_back()

    @property
    def _mode(self) -> str:
        return self._mode_name

    @_mode.setter
    def _mode(self, mode: str) -> None:
        # the C binary sets inputs into the buffer only where FMI allows setting them
        self._mode_name = mode
        self._buf_control[CONTROL_SET_OK] = int(mode != MODE_TERMINATED)
        # FMI 2.0 sec. 4.2.4: fmi2Get* from initializationMode on (not in instantiated)
        self._buf_control[CONTROL_GET_OK] = int(mode != MODE_INSTANTIATED)

    def _pull_inputs(self) -> None:
        """Take over the inputs the C binary set into the buffer since the last call (each
        finite and within the variable's min/max: the C binary sends any other value through
        set_real).  Called first by every entry point of the slave."""
        self._native_pull()
        control = self._buf_control
        if not control[CONTROL_PENDING]:
            return
        control[CONTROL_PENDING] = 0
        values = self._buf_values
        held = self._values
        for var in self._fast_inputs:
            value = values[var.value_reference]
            if value != held[var.name]:
                self._take_input(var, value)

    def _take_input(self, var: CatalogueVariable, value: float) -> None:
        """Hold one input the C binary set (default: as a set_real of it)."""
        self._set_one(var, value)

    def _push_values(self) -> None:
        """Write every input and parameter into the buffer and mark the outputs stale (after a
        call that may have changed any value: the next get refreshes them once)."""
        values = self._buf_values
        for var in self._catalogue:
            if var.causality != "output":
                values[var.value_reference] = float(self._values[var.name])
        self._buf_control[CONTROL_VALID] = 0

    def _output_values(self) -> Iterable[tuple[int, float]]:
        """(value reference, value) of every output now; a subclass may write the buffer
        faster by overriding :meth:`_push_outputs`."""
        for var in self._catalogue:
            if var.causality == "output":
                yield var.value_reference, float(self._value_of(var))

    def _push_outputs(self) -> None:
        """Write every output into the buffer and mark it current (CONTROL_VALID); on any
        failure the outputs stay stale and gets go through get_real."""
        control = self._buf_control
        control[CONTROL_VALID] = 0
        try:
            values = self._buf_values
            for vr, value in self._output_values():
                values[vr] = value
        except Exception:
            return
        control[CONTROL_VALID] = 1

    def refresh_values(self) -> None:
        """Called by the C binary when a get finds the outputs stale (an input or parameter
        changed since they were computed): inputs in, every value out."""
        try:
            self._pull_inputs()
            self._buf_control[CONTROL_REFRESHES] += 1
            self._push_values()
            self._push_outputs()
        except Exception as exc:
            self._error(f"value refresh: {exc!r}\n{traceback.format_exc()}")

    def _register(self, var: CatalogueVariable) -> None:
        """Register ``var`` with pythonfmu (getter/setter go through _value_of/_set_one)."""
        fmi_var = PYTHONFMU_TYPE[var.kind](
            var.name, causality=getattr(Fmi2Causality, var.causality),
            variability=getattr(Fmi2Variability, var.variability),
            description=var.description, getter=lambda v=var: self._value_of(v),
            setter=lambda value, v=var: self._set_one(v, value))
        self.register_variable(fmi_var, nested=False)
        var.value_reference = fmi_var.value_reference
        self._by_vr[fmi_var.value_reference] = var

    @property
    def catalogue(self) -> list[CatalogueVariable]:
        """The FMU's variables in value-reference order (read by build_fmu.py)."""
        return self._catalogue

    # -- logging ------------------------------------------------------------------------------
    def _error(self, message: str) -> None:
        """Log with status fmi2Error (the call it answers returns fmi2Error, nothing changed).
        Within fmi2DoStep it also puts the FMU into the error state (:meth:`do_step`)."""
        self._errors_logged = getattr(self, "_errors_logged", 0) + 1
        if getattr(self, "_in_step", False) and not self._step_error:
            self._step_error = message
        self.log(message, Fmi2Status.error)

    def _warning(self, message: str) -> None:
        """Log with status fmi2Warning (the call it answers did what it could)."""
        self.log(message, Fmi2Status.warning)

    def _discard(self, message: str) -> bool:
        """Log with status fmi2Discard; returns False, do_step's answer for fmi2Discard."""
        self.log(message, Fmi2Status.discard)
        return False

    def _event(self, message: str) -> None:
        """Log an fmi2OK message in the category logEvents."""
        self.log(message, Fmi2Status.ok, category="logEvents")

    # -- the model's part ---------------------------------------------------------------------
    def _value_of(self, var: Any) -> Any:
        raise NotImplementedError

    def _set_one(self, var: Any, value: Any) -> None:
        raise NotImplementedError

    def _fmu_time(self) -> float:
        raise NotImplementedError

    def _advance(self, current_time: float, step_size: float) -> bool:
        raise NotImplementedError

    def _tolerance_problem(self, tolerance: float | None) -> str:
        """Why fmi2SetupExperiment's ``tolerance`` (None: not defined) is refused ('' = it is
        not); checked before anything changes.  Default: any tolerance is ignored."""
        return ""

    def _experiment_set_up(self, tolerance: float | None) -> None:
        """After fmi2SetupExperiment has set ``_start_time`` (``tolerance`` has passed
        :meth:`_tolerance_problem`)."""

    def _initialization_entered(self) -> None:
        """After the mode became initializationMode."""

    def _initialization_exited(self) -> None:
        """Before the mode becomes stepMode."""

    def _terminating(self) -> None:
        """Before the mode becomes terminated."""

    # -- values -------------------------------------------------------------------------------
    def _set_refusal(self, var: CatalogueVariable) -> str:
        """Why FMI forbids setting ``var`` now ('' = it does not): an output, a terminated
        instance, a fixed parameter after initialization (FMI 2.0 sec. 4.2.4)."""
        if var.causality == "output":
            return f"{var.name} is an output: it cannot be set"
        if self._mode == MODE_TERMINATED:
            return f"set {var.name}: the instance is terminated (call fmi2Reset)"
        if var.variability == "fixed" and self._mode == MODE_STEP:
            return (f"{var.name} is a fixed parameter: it can only be set before "
                    f"fmi2ExitInitializationMode (value kept: {self._values[var.name]!r})")
        return ""

    def _set_refused(self, var: CatalogueVariable) -> bool:
        """True (and logged with status fmi2Error) when :meth:`_set_refusal` refuses ``var``."""
        refusal = self._set_refusal(var)
        if refusal:
            self._error(refusal)
        return bool(refusal)

    def _set_problem(self, var: CatalogueVariable, value: Any) -> str:
        """Why setting ``var`` to ``value`` is refused ('' = it is not), checked for every value
        of a set call before any is applied; nothing may change here.  A subclass adds its
        value checks (a parameter the model rejects) to :meth:`_set_refusal`'s."""
        return self._set_refusal(var)

    def _set_snapshot(self) -> Any:
        """What a set call may change, to be restored when one of its values is refused after
        others were applied (:meth:`_set`); a subclass adds its model's state."""
        return dict(self._values)

    def _set_restore(self, snapshot: Any) -> None:
        """Undo a set call: back to :meth:`_set_snapshot`'s ``snapshot``."""
        self._values = snapshot

    def _store_input(self, var: CatalogueVariable, value: float) -> None:
        """Hold an input value; a non-finite one is held too, with a warning (the next doStep
        discards).  Inputs come from other models and may be out of range for a while (a
        diverging coupling partner): the instance stays usable and refuses the step, so that a
        master can roll back and retry; a wrong parameter is an error instead."""
        self._values[var.name] = value
        if not math.isfinite(value):
            self._warning(f"{var.name} = {value!r} {var.unit}: not a finite number; every "
                          "fmi2DoStep is discarded until a valid value is set")

    @staticmethod
    def _is_of_type(var: CatalogueVariable | None, kind: str) -> bool:
        """An enumeration is read and written as an Integer (FMI 2.0 sec. 2.2.7)."""
        return var is not None and (var.kind == kind
                                    or (kind == "Integer" and var.kind == "Enumeration"))

    def _get_refusal(self, kind: str) -> str:
        """Why a get of ``kind`` is not allowed now ('' = it is): FMI 2.0 sec. 4.2.4 allows
        fmi2Get* from initializationMode on, not in instantiated."""
        if self._mode == MODE_INSTANTIATED:
            return (f"fmi2Get{kind} is not allowed in instantiated (FMI 2.0 sec. 4.2.4): "
                    "values can be read from fmi2EnterInitializationMode on")
        return ""

    def _get(self, vrs, kind: str, fallback: Any) -> list:
        """Values of ``vrs``; a wrong reference is logged and answered with ``fallback``, a
        get the mode forbids too (every value)."""
        try:
            self._pull_inputs()
            refusal = self._get_refusal(kind)
            if refusal:
                self._error(refusal)
                return [fallback] * len(vrs)
            result = []
            for vr in vrs:
                var = self._by_vr.get(vr)
                if not self._is_of_type(var, kind):
                    self._error(self.WRONG_REFERENCE.format(action="get", vr=vr, kind=kind))
                    result.append(fallback)
                else:
                    result.append(self._value_of(var))
            return result
        except Exception as exc:  # never let pythonfmu turn this into fmi2Fatal
            self._error(f"get {kind}: {exc!r}\n{traceback.format_exc()}")
            return [fallback] * len(vrs)

    def _set(self, vrs, values, kind: str) -> None:
        """Apply a set call, all or nothing (docs/FMU.md: a call answered with fmi2Error has
        no effect).  Every value is checked first (:meth:`_set_problem`: a wrong reference, a
        mode that forbids it, a value the model rejects): one problem and every problem is
        logged, nothing applied.  Then the values are applied in order; should one still be
        refused (an error logged), or raise, the call is undone (:meth:`_set_snapshot`)."""
        snapshot = None
        try:
            self._pull_inputs()
            pairs = list(zip(vrs, values, strict=True))
            problems = []
            for vr, value in pairs:
                var = self._by_vr.get(vr)
                if not self._is_of_type(var, kind):
                    problems.append(self.WRONG_REFERENCE.format(action="set", vr=vr, kind=kind))
                else:
                    problem = self._set_problem(var, value)
                    if problem:
                        problems.append(problem)
            if problems:
                for problem in problems:
                    self._error(problem)
                return self._set_undone(kind, len(pairs))
            snapshot = self._set_snapshot()
            errors = getattr(self, "_errors_logged", 0)
            for vr, value in pairs:
                self._set_one(self._by_vr[vr], value)
            if getattr(self, "_errors_logged", 0) != errors:
                self._set_restore(snapshot)
                return self._set_undone(kind, len(pairs))
        except Exception as exc:
            if snapshot is not None:
                try:
                    self._set_restore(snapshot)
                except Exception:  # pragma: no cover - the restore only assigns
                    pass
            self._error(f"set {kind}: {exc!r}; nothing applied\n{traceback.format_exc()}")
        finally:
            self._push_values()
        return None

    def _set_undone(self, kind: str, n: int) -> None:
        """Log that a refused set call of ``n`` values applied none of them (n > 1)."""
        if n > 1:
            self._error(f"fmi2Set{kind}: none of the {n} values applied (the call is refused "
                        "as a whole; set the valid ones again without the refused one)")

    def get_real(self, vrs):
        return self._get(vrs, "Real", math.nan)

    def get_integer(self, vrs):
        return self._get(vrs, "Integer", 0)

    def get_boolean(self, vrs):
        return self._get(vrs, "Boolean", False)

    def get_string(self, vrs):
        self._error(f"get String: this FMU has no String variables (value references {vrs})")
        return [""] * len(vrs)

    def set_real(self, vrs, values):
        self._set(vrs, values, "Real")

    def set_integer(self, vrs, values):
        self._set(vrs, values, "Integer")

    def set_boolean(self, vrs, values):
        self._set(vrs, values, "Boolean")

    def set_string(self, vrs, values):
        self._error(f"set String: this FMU has no String variables (value references {vrs})")

    # -- the state machine --------------------------------------------------------------------
    def _mode_call(self, function: str, allowed: tuple[str, ...],
                   change: Callable[[], None]) -> None:
        """One call of the state machine: refused (fmi2Error, no effect) outside ``allowed``;
        else ``change()``, whose exception is logged with status fmi2Error (a hook that raises
        leaves the mode unchanged: ``change`` sets it last, or before a hook that cannot)."""
        try:
            self._pull_inputs()
            if self._mode not in allowed:
                return self._error(f"{function} is not allowed in {self._mode}")
            change()
        except Exception as exc:
            self._error(f"{function}: {exc!r}")
        finally:
            self._push_values()
        return None

    def setup_experiment(self, start_time: float = 0.0, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        def change() -> None:
            if start_time is None or not math.isfinite(start_time):
                return self._error(f"startTime = {start_time!r}: must be finite")
            problem = self._tolerance_problem(tolerance)
            if problem:  # refused as a whole: start time and tolerance as they were
                return self._error(f"fmi2SetupExperiment: {problem}; nothing changed")
            self._start_time = float(start_time)
            self._experiment_set_up(tolerance)
            return None
        return self._mode_call("fmi2SetupExperiment", (MODE_INSTANTIATED,), change)

    def enter_initialization_mode(self) -> None:
        def change() -> None:
            self._mode = MODE_INITIALIZATION
            self._initialization_entered()
        return self._mode_call("fmi2EnterInitializationMode", (MODE_INSTANTIATED,), change)

    def exit_initialization_mode(self) -> None:
        def change() -> None:
            self._initialization_exited()
            self._mode = MODE_STEP
        return self._mode_call("fmi2ExitInitializationMode", (MODE_INITIALIZATION,), change)

    def _step_problem(self, current_time: float, step_size: float) -> str:
        """Why fmi2DoStep(current_time, step_size) cannot be taken now ('' = it can)."""
        if self._mode != MODE_STEP:
            hint = ("call fmi2Reset first" if self._mode == MODE_TERMINATED
                    else "call fmi2ExitInitializationMode first")
            return f"fmi2DoStep is not allowed in {self._mode} ({hint})"
        if not (math.isfinite(step_size) and step_size > 0.0):
            return f"communicationStepSize = {step_size!r} s: must be > 0"
        if not math.isfinite(current_time) or not current_time + step_size > current_time:
            return (f"communicationStepSize = {step_size!r} s at currentCommunicationPoint = "
                    f"{current_time!r} s does not advance the time (below its resolution "
                    f"there, {math.ulp(current_time) if math.isfinite(current_time) else 0:g} "
                    "s): use a larger step, or a start time nearer 0")
        t = self._fmu_time()
        if not (math.isfinite(current_time)
                and abs(current_time - t) <= TIME_MATCH_RTOL * max(1.0, abs(t))):
            return (f"currentCommunicationPoint = {current_time!r} s does not match the FMU's "
                    f"time {t!r} s (restore a state with fmi2SetFMUstate to go back)")
        return ""

    def do_step(self, current_time: float, step_size: float) -> bool:
        """Advance to current_time + step_size with the inputs held; False = not taken.

        A call the FMI 2.0 state machine forbids (wrong mode, step size <= 0, a communication
        point that is not the FMU's time) is logged with status fmi2Error, a step the model
        cannot take (invalid input, solver failure) with fmi2Discard; the project's C binary
        returns that status, pythonfmu 0.7's returns fmi2Discard for both.

        A doStep that answers fmi2Error puts the FMU into FMI 2.0's error state: every later
        doStep answers fmi2Error naming the first error, until fmi2SetFMUstate restores a
        state saved before (fmi2Reset starts a new instance); a master that steps on past a
        refused step cannot produce a run that looks complete.
        """
        try:
            self._in_step = True
            self._pull_inputs()
            if self._step_error:
                first = self._step_error
                self.log(f"fmi2DoStep({current_time!r}, {step_size!r}) refused: the FMU is in "
                         f"the error state since an earlier doStep answered fmi2Error "
                         f"({first}); restore a state saved before with fmi2SetFMUstate or "
                         "call fmi2Reset", Fmi2Status.error)
                return False
            problem = self._step_problem(current_time, step_size)
            if problem:
                self._error(problem)
                return False
            taken = self._advance(current_time, step_size)
            self._python_steps += bool(taken)
            return taken
        except Exception as exc:
            self._error(f"fmi2DoStep failed: {exc!r}\n{traceback.format_exc()}")
            return False
        finally:
            self._in_step = False
            self._push_outputs()  # the one write of the step: the C binary serves the gets
            self._native_arm()

    def get_last_successful_time(self) -> float:
        """fmi2GetRealStatus(fmi2LastSuccessfulTime) (called by the project's C binary): the
        time the model's state is at; after a discarded or refused doStep that is the start
        of that step.  Before initialization: the start time."""
        try:
            self._native_pull()
            return float(self._fmu_time())
        except Exception:  # no model state yet
            return float(self._start_time)

    def terminate(self) -> None:
        def change() -> None:
            self._terminating()
            self._event(f"steps taken: {self._buf_control[CONTROL_NATIVE_STEPS]} by the "
                        f"compiled step, {self._python_steps} in Python")
            self._mode = MODE_TERMINATED
        return self._mode_call("fmi2Terminate", (MODE_STEP, MODE_INITIALIZATION), change)

    # -- FMU state serialization --------------------------------------------------------------
    @classmethod
    def _state_document(cls, state: dict[str, Any]) -> dict[str, Any]:
        raise NotImplementedError

    @classmethod
    def _state_from_document(cls, doc: dict[str, Any]) -> dict[str, Any]:
        raise NotImplementedError

    @classmethod
    def _fmu_state_to_bytes(cls, state: dict[str, Any]) -> bytes:
        """Compact JSON of ``_state_document(state)``; a state that cannot be written becomes
        an invalid one (``format`` invalid, with the reason), refused when restored."""
        try:
            doc = cls._state_document(state)
            return json.dumps(doc, separators=(",", ":")).encode("utf-8")
        except Exception as exc:
            return json.dumps({"format": "invalid", "reason": repr(exc)}).encode("utf-8")

    @classmethod
    def _fmu_state_from_bytes(cls, data: bytes) -> dict[str, Any]:
        """The state ``_fmu_state_to_bytes`` wrote; anything else becomes an invalid state
        (format ``invalid``, with the reason), which the C binary refuses at
        fmi2DeSerializeFMUstate: bytes that are not JSON of this FMU's format, and a
        document of it that is not a valid state (:meth:`_state_problem_of`: another version,
        an unknown mode, a time or a used input that is not finite, a value of the wrong
        type)."""
        try:
            doc = json.loads(bytes(data).decode("utf-8"))
            if not isinstance(doc, dict) or doc.get("format") != cls.STATE_FORMAT:
                return {"format": "invalid", "reason": "(unknown serialization format)"}
            if doc.get("version") != cls.STATE_VERSION or type(doc.get("version")) is not int:
                return {"format": "invalid", "reason": f"(version {doc.get('version')!r}; "
                                                       f"this FMU reads {cls.STATE_VERSION})"}
            state = cls._state_from_document(doc)
            problem = cls._state_problem_of(state)
            if problem:
                return {"format": "invalid", "reason": f"(not a valid state: {problem})"}
            return state
        except Exception as exc:
            return {"format": "invalid", "reason": f"(cannot deserialize: {exc!r})"}

    #: ``version`` of this FMU's states (a subclass sets its own).
    STATE_VERSION = 1

    @classmethod
    def _state_problem_of(cls, state: dict[str, Any]) -> str:
        """Why a deserialized ``state`` is not one this FMU can be in ('' = it is): the
        generic part (mode, start time, the values' types); a subclass adds its model's."""
        if state.get("mode") not in MODES:
            return f"mode {state.get('mode')!r} is none of {', '.join(MODES)}"
        start = state.get("start_time")
        if type(start) is not float or not math.isfinite(start):
            return f"start_time {start!r} is not a finite number"
        values = state.get("values")
        if not isinstance(values, dict) or not all(isinstance(k, str) for k in values):
            return "values is not a table of variable names"
        for name, value in values.items():
            if type(value) not in (int, float):
                return f"{name} = {value!r} is not a number"
        return ""

    @staticmethod
    def _finite_problem(values: dict[str, Any], names: Iterable[str]) -> str:
        """The first of ``names`` whose value is not a finite number, as a problem text."""
        for name in names:
            value = values.get(name)
            if type(value) not in (int, float) or not math.isfinite(value):
                return f"{name} = {value!r} is not a finite number"
        return ""


class RealVariablesOnly:
    """Mixin for a :class:`ProjectSlave` whose variables are all Real: every Integer, Boolean
    or String access is refused with an fmi2Error naming the value references."""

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
