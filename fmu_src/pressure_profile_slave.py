"""The control-pressure profile as an FMI 2.0 Co-Simulation slave (pythonfmu), in Python with
its step also built into the FMU binary (fmu_src/c/fmi2_native.c, builtin 1): a source
component so that every SSP master (libcosim, ecos, fmpy.ssp) drives the clutch with the same
profile without system-level inputs (MODEL.md 8, paper Sec. 3.1).

``profile_n = 0`` (the default): the paper's trapezoid of the five parameters

    p(t) = 0 before t_onset, linear to p_max at t_full, held to t_release, linear to 0 at t_off

``profile_n = n`` (1..:data:`MAX_TABLE_KNOTS`): the piecewise-linear table of the knots
(``profile_t_k`` [s], ``profile_p_k`` [Pa]), k = 1..n, as ``wetclutch_core.profiles.Profile``
reads it (``np.interp``): p_1 before t_1, linear between knots, a repeated time a jump (its
later value from that time on), p_n held after t_n.  ``wetclutch optimize`` writes the knots of
its optimum as an SSP parameter set (``best_profile.ssv``).  A knot is refused when set if it is
not finite, a time is negative or a pressure outside 0..20 MPa (the clutch's p_control
envelope); the table as a whole (times non-decreasing) at fmi2ExitInitializationMode, which
answers fmi2Error naming the knots.  Knots k > n are not used.

Output ``p_control`` [Pa] at the current time.  No inputs, no state but the time.  Contract
like the other project FMUs (docs/FMU.md; ``wetclutch_fmu_common.ProjectSlave``): no exception
escapes, refused sets are logged with status fmi2Error, a doStep that cannot be taken is
answered with fmi2Discard; FMU state (get/set/serialize) is the time and the parameters.
"""

from __future__ import annotations

import json
import math
from array import array
from pathlib import Path
from typing import Any

import wetclutch_fmu_common as fmi

MODEL_IDENTIFIER = "pressure_profile"
HERE = Path(__file__).resolve().parent
#: Written by build_fmu.py into the FMU's resources: the paper scenario's profile.
DEFAULTS_FILE = "pressure_profile_defaults.json"
PROFILE_FIELDS = ("p_max", "t_onset", "t_full", "t_release", "t_off")
#: knots of the table at most (wetclutch_core.profiles: a parametric profile has at most 9
#: rows, a knots profile at most 16)
MAX_TABLE_KNOTS = 24
#: p_control's envelope [Pa] (wetclutch_core.interface.INPUTS, profiles.PRESSURE_ENVELOPE)
PRESSURE_ENVELOPE = (0.0, 20e6)
COUNT = "profile_n"
TABLE_TIMES = tuple(f"profile_t_{k}" for k in range(1, MAX_TABLE_KNOTS + 1))
TABLE_PRESSURES = tuple(f"profile_p_{k}" for k in range(1, MAX_TABLE_KNOTS + 1))
STATE_FORMAT = "pressure-profile-fmu-state"
STATE_VERSION = 2


def default_profile() -> dict[str, float]:
    """The build-time profile, else the paper scenario of ``wetclutch_core``."""
    path = HERE / DEFAULTS_FILE
    if path.is_file():
        data = json.loads(path.read_text(encoding="utf-8"))
        return {name: float(data[name]) for name in PROFILE_FIELDS}
    from wetclutch_core.cosim.driveline import paper_profile

    return paper_profile()


def pressure_at(t: float, v: dict[str, float]) -> float:
    """p(t) [Pa]: the table of the first ``profile_n`` knots, or (``profile_n = 0``) the
    trapezoid of MODEL.md 8 (0 outside [t_onset, t_off]).  The C step (fmi2_native.c) takes
    the same operations in the same order: the same doubles."""
    n = int(v.get(COUNT, 0))
    if n > 0:
        return table_pressure_at(t, [v[TABLE_TIMES[k]] for k in range(n)],
                                 [v[TABLE_PRESSURES[k]] for k in range(n)])
    if t <= v["t_onset"] or t >= v["t_off"]:
        return 0.0
    if t < v["t_full"]:
        return v["p_max"] * (t - v["t_onset"]) / (v["t_full"] - v["t_onset"])
    if t <= v["t_release"]:
        return v["p_max"]
    return v["p_max"] * (v["t_off"] - t) / (v["t_off"] - v["t_release"])


def table_pressure_at(t: float, times: list[float], pressures: list[float]) -> float:
    """The piecewise-linear table at ``t`` (``np.interp``'s value, a jump's later value at its
    time): the last knot k with t_k <= t, linear to knot k + 1."""
    n = len(times)
    k = n - 1
    while k >= 0 and times[k] > t:
        k -= 1
    if k < 0:
        return pressures[0]
    if k == n - 1:
        return pressures[n - 1]
    return pressures[k] + (pressures[k + 1] - pressures[k]) * (t - times[k]) \
        / (times[k + 1] - times[k])


def table_problems(values: dict[str, Any]) -> list[str]:
    """Why the table of the first ``profile_n`` knots is not a profile (empty if it is):
    times that decrease (every such pair named)."""
    n = int(values.get(COUNT, 0))
    times = [values[TABLE_TIMES[k]] for k in range(n)]
    return [f"{TABLE_TIMES[k]} = {times[k]!r} s is before {TABLE_TIMES[k - 1]} = "
            f"{times[k - 1]!r} s: the table's times must not decrease (a repeated time is a "
            "jump)" for k in range(1, n) if times[k] < times[k - 1]]


def build_catalogue(defaults: dict[str, float]) -> list[fmi.CatalogueVariable]:
    """Parameters and the output in value-reference order (the one declaration)."""
    def real(name, causality, variability, description, unit, start=None, lower=None,
             upper=None):
        return fmi.CatalogueVariable(name, "Real", causality, variability, description, unit,
                                 start, lower, upper)

    low, high = PRESSURE_ENVELOPE
    table = [fmi.CatalogueVariable(
        COUNT, "Integer", "parameter", "fixed",
        "number of table knots used: 0 = the trapezoid p_max, t_onset .. t_off; "
        f"1..{MAX_TABLE_KNOTS} = the piecewise-linear table profile_t_k, profile_p_k, "
        "k = 1..profile_n (wetclutch optimize writes it as an .ssv)", None, 0, 0, MAX_TABLE_KNOTS)]
    for k in range(1, MAX_TABLE_KNOTS + 1):
        table.append(real(TABLE_TIMES[k - 1], "parameter", "fixed",
                          f"time of table knot {k} (non-decreasing; a repeated time is a jump; "
                          "used when profile_n >= " f"{k})", "s", 0.0, 0.0))
        table.append(real(TABLE_PRESSURES[k - 1], "parameter", "fixed",
                          f"control pressure at table knot {k} (held after the last knot; used "
                          f"when profile_n >= {k})", "Pa", 0.0, low, high))
    return [
        real("p_max", "parameter", "fixed", "held control pressure (paper: 1.6 MPa)", "Pa",
             defaults["p_max"], 0.0),
        real("t_onset", "parameter", "fixed", "start of the pressure rise", "s",
             defaults["t_onset"], 0.0),
        real("t_full", "parameter", "fixed", "end of the rise (p = p_max)", "s",
             defaults["t_full"], 0.0),
        real("t_release", "parameter", "fixed", "start of the release ramp", "s",
             defaults["t_release"], 0.0),
        real("t_off", "parameter", "fixed", "end of the release (p = 0)", "s",
             defaults["t_off"], 0.0),
        real("p_control", "output", "continuous", "control pressure p(t) of the profile", "Pa"),
        *table,
    ]


class PressureProfileSlave(fmi.ProjectSlave):
    """FMI 2.0 CS slave of the control-pressure profile: the paper's trapezoid or a table."""

    author = "wetclutch project"
    description = ("Control-pressure profile of the wet clutch scenario (Li et al., Appl. Sci. "
                   "2024, 14, 7751, Sec. 3.1): rise, hold, release, or a piecewise-linear "
                   "table (profile_n knots)")
    license = "MIT"
    log_categories = fmi.standard_log_categories("Mode changes")
    STATE_FORMAT = STATE_FORMAT
    STATE_VERSION = STATE_VERSION

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._open_instance(MODEL_IDENTIFIER, "1.0", build_catalogue(default_profile()),
                            start_value=lambda start: start if isinstance(start, int)
                            and not isinstance(start, bool) else float(start))
        self._t = 0.0
        # the compiled step (built into the FMU binary, fmu_src/c/fmi2_native.c: builtin 1)
        self._native_state = array("d", [0.0, fmi.TIME_MATCH_RTOL])  # t, time rtol
        by_name = {v.name: v.value_reference for v in self._catalogue}
        # {state, vr of p_max .. t_off, p_control, profile_n, N, vr of the N times, N pressures}
        self._native_context = array("q", [self._native_state.buffer_info()[0]]
                                     + [by_name[n] for n in PROFILE_FIELDS + ("p_control",)]
                                     + [by_name[COUNT], MAX_TABLE_KNOTS]
                                     + [by_name[n] for n in TABLE_TIMES + TABLE_PRESSURES])

    #: the number of this FMU's step in the binary's builtin steps
    NATIVE_STEP_NUMBER = 1

    def native_step(self) -> tuple[int, ...]:
        if self._python_steps_asked():
            return ()
        return (fmi.NATIVE_BUILTIN, self.NATIVE_STEP_NUMBER,
                self._native_context.buffer_info()[0])

    def _native_take_over(self) -> bool:
        if self._mode != fmi.MODE_STEP:
            return False
        self._native_state[0] = self._t
        return True

    def _native_give_back(self) -> None:
        self._t = self._native_state[0]

    def _value_of(self, var: fmi.CatalogueVariable) -> float:
        if var.causality != "output":
            return self._values[var.name]
        return pressure_at(self._t, self._values)

    def _set_problem(self, var: fmi.CatalogueVariable, value: Any) -> str:
        """Why setting ``var`` to ``value`` is refused ('' = it is not), nothing changed."""
        refusal = self._set_refusal(var)
        if refusal:
            return refusal
        if var.name == COUNT:
            if isinstance(value, bool) or not isinstance(value, int) \
                    or not 0 <= value <= MAX_TABLE_KNOTS:
                return (f"{COUNT} = {value!r} rejected: must be a whole number "
                        f"0..{MAX_TABLE_KNOTS} (0: the trapezoid; n: the first n knots "
                        "profile_t_k, profile_p_k)")
            return ""
        try:
            value = float(value)
        except (TypeError, ValueError):
            return f"{var.name} = {value!r}: not a Real value"
        if not (math.isfinite(value) and value >= 0.0):
            return f"{var.name} = {value!r} {var.unit} rejected: must be a finite number >= 0"
        if var.name in TABLE_PRESSURES and value > PRESSURE_ENVELOPE[1]:
            return (f"{var.name} = {value!r} Pa rejected: above the p_control envelope "
                    f"{PRESSURE_ENVELOPE[0]:g} .. {PRESSURE_ENVELOPE[1]:g} Pa")
        if var.name not in PROFILE_FIELDS:
            return ""
        trial = dict(self._values, **{var.name: value})
        times = [trial[n] for n in PROFILE_FIELDS[1:]]
        if any(b <= a for a, b in zip(times, times[1:], strict=False)):
            return (f"{var.name} = {value!r} s rejected: the profile needs "
                    "t_onset < t_full < t_release < t_off")
        return ""

    def _set_one(self, var: fmi.CatalogueVariable, value: Any) -> None:
        problem = self._set_problem(var, value)
        if problem:
            return self._error(problem)
        self._values[var.name] = value if var.kind == "Integer" else float(value)
        return None

    def exit_initialization_mode(self) -> None:
        """Refused (fmi2Error, still in initializationMode, every problem logged) when the
        table of the first ``profile_n`` knots is not a profile: a master learns of a bad
        .ssv before the first step."""
        if self._mode == fmi.MODE_INITIALIZATION:
            problems = table_problems(self._values)
            if problems:
                for problem in problems:
                    self._error(problem)
                return self._error(f"fmi2ExitInitializationMode: the table of {COUNT} = "
                                   f"{self._values[COUNT]} knots is not a profile; set the "
                                   "knots in order of time (nothing changed)")
        return super().exit_initialization_mode()

    def _experiment_set_up(self, tolerance: float | None) -> None:
        self._t = self._start_time

    def _fmu_time(self) -> float:
        return self._t

    def _advance(self, current_time: float, step_size: float) -> bool:
        self._t = current_time + step_size
        return True

    def _get_fmu_state(self) -> dict[str, Any]:
        return {"format": STATE_FORMAT, "version": STATE_VERSION, "mode": self._mode,
                "start_time": self._start_time, "t": self._t, "values": dict(self._values)}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
            return self._error("fmi2SetFMUstate: not a state of this FMU; state not changed")
        self._values = dict(state["values"])
        self._mode, self._start_time, self._t = state["mode"], state["start_time"], state["t"]
        return None

    @classmethod
    def _state_problem_of(cls, state: dict[str, Any]) -> str:
        """The profile's part of a valid state: every value and the time finite."""
        problem = super()._state_problem_of(state) or cls._finite_problem(
            state["values"], state["values"])
        if problem:
            return problem
        t = state.get("t")
        return "" if type(t) is float and math.isfinite(t) else f"t = {t!r} is not finite"

    @classmethod
    def _state_document(cls, state: dict[str, Any]) -> dict[str, Any]:
        """JSON form with every float as float.hex (exact round trip)."""
        return {"format": state["format"], "version": state["version"], "mode": state["mode"],
                "start_time": float(state["start_time"]).hex(), "t": float(state["t"]).hex(),
                "values": {k: v if isinstance(v, int) else float(v).hex()
                           for k, v in state["values"].items()}}

    @classmethod
    def _state_from_document(cls, doc: dict[str, Any]) -> dict[str, Any]:
        """Inverse of :meth:`_state_document`."""
        doc["start_time"] = float.fromhex(doc["start_time"])
        doc["t"] = float.fromhex(doc["t"])
        doc["values"] = {k: v if isinstance(v, int) else float.fromhex(v)
                         for k, v in doc["values"].items()}
        return doc

