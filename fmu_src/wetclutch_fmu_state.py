"""The clutch FMU's state: get, set, serialize and validate an FMU state (the full stepper
state, the metric outputs' trackers, every variable value and the mode; JSON with
``float.hex`` numbers).  A part of
``wetclutch_fmu_slave``, which imports it after ``wetclutch_core_locator.load_core()``.
"""

from __future__ import annotations

import math
import traceback
from typing import Any

import numpy as np
from wetclutch_fmu_common import (
    MODE_STEP,
    ProjectSlave,
)
from wetclutch_fmu_values import rtol_problem

from wetclutch_core.fmu_metrics import tracker_problem
from wetclutch_core.interface import (
    INPUT_NAMES,
    SHAFT_MODES,
    ShaftMode,
    input_variable,
)
from wetclutch_core.parameters import FRICTION_LAWS
from wetclutch_core.solver import (
    Stepper,
    StepperState,
)

STATE_FORMAT = "wetclutch-fmu-state"
#: 3: with the metric trackers (``metrics``; wetclutch_core.fmu_metrics)
STATE_VERSION = 3


class ClutchFmuState(ProjectSlave):
    """FMU state (a base of ``WetClutchSlave``: a ProjectSlave, so that its state methods
    are wrapped with the value buffer's hand-over)."""

    STATE_FORMAT = STATE_FORMAT
    STATE_VERSION = STATE_VERSION

    # -- FMU state ----------------------------------------------------------------------------
    def _get_fmu_state(self) -> dict[str, Any]:
        try:
            stepper = self._stepper
            return {"format": STATE_FORMAT, "version": STATE_VERSION,
                    "n_pairs": self._params.n_pairs, "mode": self._mode,
                    "start_time": self._start_time, "master_rtol": self._master_rtol,
                    "values": dict(self._values),
                    "metrics": [float(v) for v in self._tracker],
                    "stepper": None if stepper is None else stepper.get_state()}
        except Exception as exc:
            self._error(f"fmi2GetFMUstate: {exc!r}")
            return {"format": "invalid", "reason": repr(exc)}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        try:
            problem = self._state_problem(state)
            if problem:
                return self._error(f"fmi2SetFMUstate: {problem}; state not changed")
            params = self._params
            for var in self._catalogue:
                if var.field is not None:
                    value = state["values"][var.name]
                    if var.declared_type is not None:
                        value = {c: n for n, c in var.declared_type.items.items()}[value]
                    params = params.replace(**{var.field: value}) \
                        if getattr(params, var.field) != value else params
            self._params = params
            self._values = dict(state["values"])
            self._inputs_changed = True
            self._mode = state["mode"]
            self._start_time = state["start_time"]
            self._master_rtol = state["master_rtol"]
            self._tracker = np.array(state["metrics"], dtype=float)
            saved = state["stepper"]
            if saved is None:
                self._stepper = None
            else:
                stepper = Stepper(params, self._solver_options(), t0=saved.t)
                try:  # the saved inputs first: the lag's memory belongs to their control
                    self._apply_inputs(stepper)
                except ValueError:
                    pass  # an invalid saved input: doStep reports it, as before the save
                stepper.set_state(saved)
                self._stepper = stepper
            self._outputs = None
        except Exception as exc:
            self._error(f"fmi2SetFMUstate: {exc!r}\n{traceback.format_exc()}")
        return None

    def _state_problem(self, state: Any) -> str:
        if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
            reason = state.get("reason", "") if isinstance(state, dict) else ""
            return f"not a state of this FMU {reason}".strip()
        if state.get("version") != STATE_VERSION or state.get("n_pairs") != self._params.n_pairs:
            return "state of another version or number of friction pairs"
        if set(state["values"]) != set(self._values):
            return "state has a different variable set"
        return tracker_problem(state.get("metrics"))

    #: the Integer values of a state (every other value is a Real)
    _STATE_INTEGERS = {"shaft_mode": dict(SHAFT_MODES), "friction_law": dict(FRICTION_LAWS),
                       "n_pairs": None}

    @classmethod
    def _state_problem_of(cls, state: dict[str, Any]) -> str:
        """The clutch's part of a valid state: the Integer codes, the tolerances, every used
        input and every parameter finite, the solver state finite (and present in stepMode)."""
        problem = super()._state_problem_of(state)
        if problem:
            return problem
        values = state["values"]
        if type(state.get("n_pairs")) is not int or values.get("n_pairs") != state["n_pairs"]:
            return f"n_pairs {state.get('n_pairs')!r} does not match its value"
        for name, codes in cls._STATE_INTEGERS.items():
            value = values.get(name)
            if type(value) is not int:
                return f"{name} = {value!r} is not an Integer"
            if codes is not None and value not in codes.values():
                return (f"{name} = {value} is none of the codes "
                        + ", ".join(f"{c} ({n})" for n, c in codes.items()))
        problem = rtol_problem("solver_rtol", values.get("solver_rtol"))
        if not problem and state.get("master_rtol") is not None:
            problem = rtol_problem("master tolerance", state["master_rtol"])
        if problem:
            return problem
        mode = ShaftMode(values["shaft_mode"])
        ignored = {name for name in INPUT_NAMES if mode not in input_variable(name).used_in}
        problem = cls._finite_problem(
            values, [n for n in values if n not in ignored and n not in cls._STATE_INTEGERS])
        if problem:
            return problem
        problem = tracker_problem(state.get("metrics"))
        if problem:
            return problem
        stepper = state.get("stepper")
        if stepper is None:
            return "stepMode without a solver state" if state["mode"] == MODE_STEP else ""
        if not isinstance(stepper, StepperState):
            return "the solver state is not one"
        if not (math.isfinite(stepper.t) and math.isfinite(stepper.h) and stepper.h > 0.0
                and np.all(np.isfinite(stepper.y))):
            return "the solver state has a time, step size or state vector that is not finite"
        return ""

    @classmethod
    def _state_document(cls, state: dict[str, Any]) -> dict[str, Any]:
        """JSON form, floats as float.hex so that the round trip is exact (also for NaN, inf)."""
        stepper: StepperState | None = state["stepper"]
        values = {k: ({"hex": float(v).hex()} if isinstance(v, float) else v)
                  for k, v in state["values"].items()}
        doc = {k: state[k] for k in ("format", "version", "n_pairs", "mode")}
        doc["start_time"] = float(state["start_time"]).hex()
        doc["master_rtol"] = None if state["master_rtol"] is None \
            else float(state["master_rtol"]).hex()
        doc["values"] = values
        doc["metrics"] = [float(v).hex() for v in state["metrics"]]
        doc["stepper"] = None if stepper is None else stepper.to_document()
        return doc

    @classmethod
    def _state_from_document(cls, doc: dict[str, Any]) -> dict[str, Any]:
        """Inverse of :meth:`_state_document`."""
        doc["values"] = {k: (float.fromhex(v["hex"]) if isinstance(v, dict) else v)
                         for k, v in doc["values"].items()}
        doc["start_time"] = float.fromhex(doc["start_time"])
        doc["metrics"] = [float.fromhex(v) for v in doc["metrics"]]
        if doc["master_rtol"] is not None:
            doc["master_rtol"] = float.fromhex(doc["master_rtol"])
        if doc["stepper"] is not None:
            doc["stepper"] = StepperState.from_document(doc["stepper"])
        return doc
