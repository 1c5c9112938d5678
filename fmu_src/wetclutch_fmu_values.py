"""The clutch FMU's variables and their values (a part of ``wetclutch_fmu_slave``, the FMU's
slave module, which imports it after ``wetclutch_core_locator.load_core()``).

The catalogue (:func:`build_catalogue`: inputs and outputs from ``wetclutch_core.interface``,
one parameter per ``ClutchParameters`` field, the FMU's own parameters and derived outputs) and
:class:`ClutchValues`, the slave's value access: get and set, the checks of a set, the value
buffer the C binary serves gets and input sets from (docs/FMU.md, "Value access").
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from wetclutch_fmu_common import (
    CONTROL_VALID,
    MODE_INSTANTIATED,
    MODE_STEP,
    CatalogueVariable,
    EnumerationType,
)

from wetclutch_core.fmu_metrics import METRIC_OUTPUTS, METRIC_SLOTS
from wetclutch_core.interface import (
    SHAFT_MODES,
    ShaftMode,
    check_operating_point,
    fmu_input_variables,
    fmu_output_variables,
    input_variable,
)
from wetclutch_core.metrics import MetricDefinitions
from wetclutch_core.model import (
    SHAFT_LOAD_TORQUE,
    U_SHAFT_MODE,
    U_T_LOAD,
    output_row_damping,
)
from wetclutch_core.parameters import (
    FRICTION_LAWS,
    ClutchParameters,
    ParameterError,
    code_list,
    fields_info,
    load_parameters,
)
from wetclutch_core.solver import (
    MAX_RTOL,
    SolverOptions,
    Stepper,
)
from wetclutch_core.units import display_units_of

HERE = Path(__file__).resolve().parent
#: The parameter set whose values are the FMU's start values (written by build_fmu.py).
DEFAULT_PARAMETERS_FILE = "wetclutch_default_parameters.toml"
#: Start values of the FMU's own parameters when they differ from fmu_parameter_starts()'s
#: (JSON; written by build_fmu.py for the clutch of the coupled system).
FMU_PARAMETERS_FILE = "wetclutch_fmu_parameters.json"
#: The largest communication step of the coupled system (JSON ``{"max_step_load_torque": s}``,
#: written by build_fmu.py into the .ssp's clutch): a larger doStep in the load-torque shaft
#: mode is refused with fmi2Error (wetclutch_core.cosim.stability.default_step_limits).
COUPLING_FILE = "wetclutch_coupling.json"
#: The relative tolerances the FMU accepts (solver_rtol, fmi2SetupExperiment's tolerance):
#: at most the core's MAX_RTOL, the bound the command line has (looser ones give wrong
#: metrics), and at least MIN_RTOL (below it the error estimate is round-off).
MIN_RTOL = 1e-13

def _resources_folder(resources: str | Path | None) -> Path:
    """The FMU's resources: the instance's (pythonfmu passes it), else beside this module.
    Not the module's folder alone: in a Python host every FMU whose slave module has this
    name shares the module imported first (the clutch FMU and the .ssp's), and each must
    read its own start values."""
    return Path(resources) if resources else HERE


#: Where each start value comes from (JSON: field -> source text; written by build_fmu.py):
#: the descriptions say "fitted by ..." for a fitted value, not the field's default source.
PARAMETER_SOURCES_FILE = "wetclutch_parameter_sources.json"


def parameter_source_texts(resources: str | Path | None = None) -> dict[str, str]:
    """field -> the source of the FMU's start value: the file build_fmu.py wrote into the
    resources, else the default set's (``parameters.parameter_sources``), else {} (the
    fields' own sources are used)."""
    path = _resources_folder(resources) / PARAMETER_SOURCES_FILE
    try:
        if path.is_file():
            return dict(json.loads(path.read_text(encoding="utf-8")))
        from wetclutch_core.parameters import parameter_sources

        return parameter_sources(None)
    except Exception:  # the fields' own sources
        return {}


def default_parameters(resources: str | Path | None = None) -> ClutchParameters:
    """The FMU's start values: the set written into its resources at build time, else the
    default set."""
    path = _resources_folder(resources) / DEFAULT_PARAMETERS_FILE
    return load_parameters(path if path.is_file() else None)


# ---------------------------------------------------------------------------------------------
# The variable catalogue (generated from the interface table and the parameter fields)
# ---------------------------------------------------------------------------------------------
#: The codes of ``friction_law`` (parameters.FRICTION_LAWS).  The FMU declares it an Integer
#: with min/max and the codes in its description, not an FMI Enumeration: libcosim does not
#: expose Enumeration variables and ecos has no int property for them, so neither could set
#: the law from an SSP parameter set (ssv:Integer), which every set needs.
FRICTION_LAW_TYPE = EnumerationType("FrictionLaw", "friction coefficient law of MODEL.md 5",
                                    dict(FRICTION_LAWS))

#: The FMU's own parameters (not ClutchParameters fields): name -> (kind, variability, unit,
#: description); their start values come from :func:`fmu_parameter_starts`.
FMU_PARAMETERS: dict[str, tuple[str, str, str | None, str]] = {
    "shaft_mode": (
        "Integer", "fixed", None,
        "how the output shaft is modelled: own = the clutch's own shaft (inertia I_f, "
        "resistance torque T_r, MODEL.md 5); imposed_speed = the output speed is the input "
        "omega_out_ext (shaft modelled by another FMU); load_torque = the own shaft is the hub "
        "only, loaded by the input T_load of a compliant driveline (I_f w2' = T_c + T_v - "
        f"T_load, no T_r; docs/COSIMULATION.md) (code: {code_list(SHAFT_MODES)})"),
    "solver_rtol": (
        "Real", "fixed", "1",
        "relative tolerance of the Rosenbrock solver; every absolute tolerance scales with it "
        "(a tolerance given by the master in fmi2SetupExperiment overrides it)"),
    "engaged_slip_fraction": (
        "Real", "tunable", "1",
        "engaged = |slip| <= this fraction of omega_in (MODEL.md 8 engagement definition)"),
}


def coupled_step_limit(resources: str | Path | None = None) -> float:
    """The largest step [s] in the load-torque shaft mode: :data:`COUPLING_FILE` of the
    resources, inf without one (the stand-alone FMU: its load is not known)."""
    path = _resources_folder(resources) / COUPLING_FILE
    if not path.is_file():
        return math.inf
    return float(json.loads(path.read_text(encoding="utf-8"))["max_step_load_torque"])


def fmu_parameter_starts(resources: str | Path | None = None) -> dict[str, Any]:
    """Start values of :data:`FMU_PARAMETERS`: the own shaft, the core's tolerances; the
    values build_fmu.py wrote into the FMU's resources (:data:`FMU_PARAMETERS_FILE`: the
    coupled system's clutch in the .ssp) replace them."""
    starts = {"shaft_mode": int(ShaftMode.OWN), "solver_rtol": SolverOptions().rtol,
              "engaged_slip_fraction": MetricDefinitions().slip_fraction}
    path = _resources_folder(resources) / FMU_PARAMETERS_FILE
    if path.is_file():
        starts.update(json.loads(path.read_text(encoding="utf-8")))
    return starts


#: Outputs the FMU derives from the core's outputs: name -> (kind, variability, unit, text).
DERIVED_OUTPUTS: dict[str, tuple[str, str, str | None, str]] = {
    "power_loss": ("Real", "continuous", "W",
                   "total dissipated power friction_power + viscous_power"),
    "engaged": ("Boolean", "discrete", None,
                "true while |slip| <= engaged_slip_fraction * omega_in and omega_in > 0"),
    # the hub's interface model for the drivetrain FMU's coupling (docs/COSIMULATION.md,
    # "Coupling"): I_hub w' = torque - hub_damping (w - omega_out) - T_load over a step
    "hub_damping": ("Real", "continuous", "N*m*s/rad",
                    "D = -d(T_c + T_v)/d omega_out at the current state: the hub's slip "
                    "damping, exported so that the drivetrain FMU can predict the hub"),
    "hub_inertia": ("Real", "continuous", "kg*m2",
                    "the inertia the hub equation uses (I_f), exported with hub_damping"),
    "hub_time": ("Real", "continuous", "s",
                 "the time the outputs refer to (the FMU's time): tells the drivetrain FMU "
                 "whether the master stepped the clutch before it (Gauss-Seidel) or not"),
    "load_torque_held": ("Real", "continuous", "N*m",
                         "the load torque T_load the hub held over the last step (0 unless "
                         "the shaft mode is load torque)"),
    "hub_kinetic_energy": ("Real", "continuous", "J",
                           "I_f omega_out^2 / 2: the kinetic energy of the output shaft the "
                           "clutch integrates (the hub in the .ssp; the system's energy "
                           "account, docs/COSIMULATION.md)"),
    # the metrics read at the FMU's own accepted solver steps, not at the communication
    # points (wetclutch_core.fmu_metrics; MODEL.md 8): the same at every master step
    "lockup_time": ("Real", "discrete", "s",
                    "the time the slip last entered the engaged band |slip| <= "
                    "engaged_slip_fraction * omega_in from above (the engagement time t_e of "
                    "MODEL.md 8), read at the FMU's internal solver steps and interpolated "
                    "between them, not at the communication points; -1 until the clutch has "
                    "locked"),
    "lockup_energy": ("Real", "discrete", "J",
                      "energy_dissipated at lockup_time (interpolated between the internal "
                      "solver steps): the engagement's heat (MODEL.md 8, E); -1 until the "
                      "clutch has locked"),
    "peak_torque": ("Real", "continuous", "N*m",
                    "the largest |torque| (T_c + T_v) at the FMU's internal solver steps since "
                    "the start, not only at the communication points (the peak torque of "
                    "MODEL.md 8's metrics: a sampled torque misses the short lock-up spike)"),
    "lockup_overshoot": ("Real", "discrete", "N*m",
                         "the lock-up torque overshoot (MODEL.md 8): the largest torque T_c + "
                         "T_v at the FMU's internal solver steps up to the release minus the "
                         "torque at the release (the engaged plateau), set when the release of "
                         "the first lock-up is seen: the first doStep, while the clutch holds, "
                         "whose p_control is more than 1 ppm below the highest one held since "
                         "the lock-up; -1 until then"),
}


def rtol_problem(name: str, value: Any) -> str:
    """Why ``value`` is refused as a relative tolerance ('' = it is not): it must be a finite
    number in [MIN_RTOL, MAX_RTOL], MAX_RTOL being the command line's bound
    (``solver.MAX_RTOL``)."""
    if not (isinstance(value, (int, float)) and math.isfinite(value)
            and MIN_RTOL <= value <= MAX_RTOL):
        return (f"{name} = {value!r}: must be a number from {MIN_RTOL:g} to {MAX_RTOL:g} "
                f"(looser tolerances give wrong metrics; tighter ones are round-off)")
    return ""


def _display_unit(unit: str | None) -> str | None:
    """The display unit tools show for an SI unit (wetclutch_core.units), if any."""
    shown = display_units_of(unit) if unit else []
    return shown[0].name if shown else None


class Variable(CatalogueVariable):
    """One FMU variable: FMI attributes plus where its value lives."""

    def __init__(self, name: str, kind: str, causality: str, variability: str, description: str,
                 unit: str | None = None, start: Any = None, min_value: float | None = None,
                 max_value: float | None = None, declared_type: EnumerationType | None = None,
                 field: str | None = None, output_index: int | None = None,
                 display_unit: str | None = None) -> None:
        super().__init__(name, kind, causality, variability, description, unit, start,
                         min_value, max_value, declared_type, display_unit)
        self.field = field  # ClutchParameters field name, for parameters
        self.output_index = output_index  # index into Stepper.output_vector(), for outputs


def _model_parameter(f, params: ClutchParameters, source: str | None = None) -> Variable:
    """The FMU parameter of one ClutchParameters field (``tunable`` metadata -> variability);
    ``source``: where its start value comes from (default: the field's documented source)."""
    md = f.metadata
    variability = "tunable" if md.get("tunable", True) else "fixed"
    description = f"{md['description']} [{source or md['source']}]"
    value = getattr(params, f.name)
    if "choices" in md:
        codes = FRICTION_LAW_TYPE.items
        return Variable(f.name, "Integer", "parameter", variability,
                        f"{description} (code: {code_list(codes)})", start=codes[value],
                        min_value=min(codes.values()), max_value=max(codes.values()),
                        declared_type=FRICTION_LAW_TYPE, field=f.name)
    if md.get("integer"):
        # n_pairs is structural (state layout, output arrays): only the built value is valid
        return Variable(f.name, "Integer", "parameter", "fixed",
                        description + "; structural: fixed when the FMU was built",
                        start=int(value), min_value=int(value), max_value=int(value),
                        field=f.name)
    lower, upper = md["bounds"]
    return Variable(f.name, "Real", "parameter", variability, description, md["unit"],
                    float(value), min_value=float(lower),
                    max_value=float(upper) if math.isfinite(upper) else None, field=f.name,
                    display_unit=_display_unit(md["unit"]))


def build_catalogue(params: ClutchParameters, fmu_starts: dict[str, Any] | None = None,
                    resources: str | Path | None = None,
                    sources: dict[str, str] | None = None) -> list[Variable]:
    """Inputs, FMU parameters, model parameters, outputs: the value-reference order; the FMU
    parameters start at :func:`fmu_parameter_starts` (of ``resources``) updated by
    ``fmu_starts``; each model parameter's description names the source of its start value
    (``sources``, default :func:`parameter_source_texts` of ``resources``)."""
    sources = parameter_source_texts(resources) if sources is None else sources
    out = [Variable(v["name"], "Real", "input", "continuous", v["description"], v["unit"],
                    v["start"], v["min"], v["max"], display_unit=v["display_unit"])
           for v in fmu_input_variables(params)]
    starts = {**fmu_parameter_starts(resources), **(fmu_starts or {})}
    for name, (kind, variability, unit, text) in FMU_PARAMETERS.items():
        low, high = (0.0, None) if kind == "Real" else (None, None)
        if name == "shaft_mode":  # min/max as friction_law's: the codes
            low, high = min(SHAFT_MODES.values()), max(SHAFT_MODES.values())
        if name == "solver_rtol":
            low, high = MIN_RTOL, MAX_RTOL
        out.append(Variable(name, kind, "parameter", variability, text, unit, starts[name],
                            min_value=low, max_value=high))
    out += [_model_parameter(f, params, sources.get(f.name)) for f in fields_info()]
    out += [Variable(v["name"], "Real", "output", "continuous", v["description"], v["unit"],
                     output_index=v["output_index"], display_unit=v["display_unit"])
            for v in fmu_output_variables(params.n_pairs)]
    out += [Variable(name, kind, "output", variability, text, unit)
            for name, (kind, variability, unit, text) in DERIVED_OUTPUTS.items()]
    return out



class ClutchValues:
    """The slave's value access (a mixin of ``WetClutchSlave``)."""

    # -- values -------------------------------------------------------------------------------
    def _value_of(self, var: Variable) -> Any:
        if var.causality != "output":
            return self._values[var.name]
        out = self._current_outputs()
        if var.output_index is not None:
            return out[var.output_index]
        if var.name == "power_loss":
            return out[self._i_fpow] + out[self._i_vpow]
        if var.name in self._HUB_OUTPUTS:
            return self._hub_values()[self._HUB_OUTPUTS.index(var.name)]
        if var.name in METRIC_OUTPUTS:
            return float(self._tracker[METRIC_SLOTS[METRIC_OUTPUTS.index(var.name)]])
        w1 = out[self._i_omega_in]
        return bool(w1 > 0.0 and abs(out[self._i_slip])
                    <= float(self._values["engaged_slip_fraction"]) * w1)

    def _set_one(self, var: Variable, value: Any) -> None:
        """Apply one set; log and ignore it when the FMI rules or the physics forbid it."""
        if self._set_refused(var):
            return None
        if var.kind == "Real":
            value = float(value)
        elif var.kind == "Boolean":
            value = bool(value)
        else:
            value = int(value)
        if var.causality == "input":
            if value == self._values[var.name] and not self._inputs_changed:
                return None  # the same valid value again (most steps of a master)
            self._outputs = None
            self._inputs_changed = True
            return self._hold_input(var, value)
        if var.field is not None:
            return self._set_parameter(var, value)
        problem = self._own_parameter_problem(var.name, value)
        if problem:
            return self._error(problem)
        self._values[var.name] = value
        self._outputs = None
        self._inputs_changed = True  # shaft_mode: another shaft model
        if var.name == "solver_rtol":
            self._stepper = None
        return None

    @staticmethod
    def _own_parameter_problem(name: str, value: Any) -> str:
        """Why ``value`` is refused for one of :data:`FMU_PARAMETERS` ('' = it is not)."""
        if name == "solver_rtol":
            return rtol_problem("solver_rtol", value)
        if name == "engaged_slip_fraction" and not (math.isfinite(value) and value >= 0.0):
            return f"engaged_slip_fraction = {value!r}: must be a number >= 0"
        if name == "shaft_mode" and value not in SHAFT_MODES.values():
            return (f"shaft_mode = {value}: must be one of "
                    + ", ".join(f"{c} ({n})" for n, c in SHAFT_MODES.items()))
        return ""

    def _set_problem(self, var: Variable, value: Any) -> str:
        """Every check of :meth:`_set_one` that refuses a value, without applying it: the mode,
        the value's type, the FMU's own parameters, a model parameter the core rejects."""
        refusal = self._set_refusal(var)
        if refusal:
            return refusal
        try:
            value = {"Real": float, "Boolean": bool}.get(var.kind, int)(value)
        except (TypeError, ValueError, OverflowError):
            return f"{var.name} = {value!r}: not a {var.kind} value"
        if var.causality == "input":
            return ""  # an invalid input is held with a warning, not refused
        if var.field is None:
            return self._own_parameter_problem(var.name, value)
        if var.kind == "Integer" and var.declared_type is None:
            return "" if value == var.start else (
                f"{var.name} = {value}: the number of friction pairs is structural; this FMU "
                f"was built for {var.start} (rebuild it)")
        if var.declared_type is not None:
            by_code = {code: name for name, code in var.declared_type.items.items()}
            if value not in by_code:
                return (f"{var.name} = {value}: must be one of "
                        + ", ".join(f"{c} ({n})" for c, n in by_code.items()))
            value = by_code[value]
        try:
            self._params.replace(**{var.field: value})
        except ParameterError as exc:
            return f"{var.name} = {value!r} rejected: " + "; ".join(exc.problems)
        return ""

    def _set_snapshot(self) -> Any:
        """The values, the parameter set, the stepper and the inputs it holds (a set of an
        input hands it to the stepper at once)."""
        stepper = self._stepper
        held = None if stepper is None else (stepper.inputs.copy(), stepper._held)
        return (dict(self._values), self._params, stepper, held, self._applied_to,
                self._inputs_changed)

    def _set_restore(self, snapshot: Any) -> None:
        values, params, stepper, held, applied_to, changed = snapshot
        self._values, self._params, self._stepper = values, params, stepper
        if stepper is not None:
            stepper.inputs, stepper._held = held
        self._applied_to, self._inputs_changed = applied_to, changed
        self._outputs = None

    def _inputs_applied(self) -> bool:
        """In step mode: hand the held inputs to the stepper now (validated once per set);
        False when they are refused or there is no stepper yet."""
        if self._stepper is None or self._mode != MODE_STEP:
            return False
        try:
            self._apply_inputs(self._stepper)
        except ValueError:
            return False
        return True

    def _hold_input(self, var: Variable, value: float) -> None:
        """Hold an input value.  One the shaft mode does not use is ignored, whatever its value
        (NaN in omega_out_ext with the own shaft); a used one that is not finite or outside the
        envelope is logged at once (fmi2Warning), and every doStep is discarded until a valid
        value is set."""
        mode = self._shaft_mode()
        if mode not in input_variable(var.name).used_in:
            self._values[var.name] = value
            return None
        self._store_input(var, value)
        if math.isfinite(value) and not self._inputs_applied():
            self._check_input(var, value, mode)
        return None

    def _check_input(self, var: Variable, value: float, mode: ShaftMode) -> None:
        """Log (status fmi2Warning) an input outside the core's envelope, judged alone
        (``interface.check_operating_point``, in the shaft mode of the FMU)."""
        try:
            check_operating_point({var.name: value}, mode)
        except ValueError as exc:
            self._warning(f"{var.name} = {value!r} {var.unit} is outside the envelope: {exc}; "
                          "every fmi2DoStep is discarded until a valid value is set")

    def _set_parameter(self, var: Variable, value: Any) -> None:
        """Validate a ClutchParameters field through ``params.replace`` and apply it."""
        if var.kind == "Integer" and var.declared_type is None and value != var.start:
            return self._error(f"{var.name} = {value}: the number of friction pairs is "
                               f"structural; this FMU was built for {var.start} (rebuild it)")
        if var.declared_type is not None:
            by_code = {code: name for name, code in var.declared_type.items.items()}
            if value not in by_code:
                return self._error(f"{var.name} = {value}: must be one of "
                                   + ", ".join(f"{c} ({n})" for c, n in by_code.items()))
            field_value: Any = by_code[value]
        else:
            field_value = value
        try:
            new_params = self._params.replace(**{var.field: field_value})
        except ParameterError as exc:
            return self._error(f"{var.name} = {value!r} rejected: " + "; ".join(exc.problems))
        self._params = new_params
        self._values[var.name] = value
        self._outputs = None
        if self._stepper is not None:
            if self._mode == MODE_STEP:  # tunable: keep the trajectory, change the physics
                state = self._stepper.get_state()
                self._stepper = Stepper(new_params, self._stepper.options, t0=state.t)
                self._stepper.set_state(state)
            else:
                self._stepper = None
        return None

    # -- the value buffer (the C binary serves gets and input sets from it) ------------------
    def _take_input(self, var: Variable, value: float) -> None:
        """An input the C binary set (finite, within its min/max): held, validated with the
        others by the core once, when the next step or get applies them."""
        self._values[var.name] = value
        self._outputs = None
        self._inputs_changed = True

    def _push_outputs(self) -> None:
        """Every output into the buffer in one vector write (the core's output vector)."""
        control = self._buf_control
        control[CONTROL_VALID] = 0
        try:
            out = self._current_outputs()
            view = self._buf_view
            view[self._out_vrs] = out[self._out_idx]
            view[self._vr_power_loss] = out[self._i_fpow] + out[self._i_vpow]
            w1 = out[self._i_omega_in]
            view[self._vr_engaged] = float(
                w1 > 0.0 and abs(out[self._i_slip])
                <= float(self._values["engaged_slip_fraction"]) * w1)
            view[self._hub_vrs] = self._hub_values()
            view[self._metric_vrs] = self._tracker[list(METRIC_SLOTS)]
        except Exception:
            return
        control[CONTROL_VALID] = 1

    _HUB_OUTPUTS = ("hub_damping", "hub_inertia", "hub_time", "load_torque_held",
                    "hub_kinetic_energy")

    def _hub_values(self) -> list[float]:
        """hub_damping, hub_inertia, hub_time, load_torque_held, hub_kinetic_energy now.
        D = -I_f dw2'/dw2 in load-torque form (the load torque held, so only T_c + T_v
        vary): the core's ``output_row_damping``, which the compiled step calls too."""
        stepper = self._ensure_stepper()
        U = stepper.inputs
        held = float(U[U_T_LOAD]) if int(U[U_SHAFT_MODE]) == SHAFT_LOAD_TORQUE else 0.0
        scratch = self._hub_work
        if scratch is None or scratch.shape != stepper._out.shape:
            scratch = self._hub_work = np.empty_like(stepper._out)
        damping = output_row_damping(stepper.state.t, stepper.state.y, U, stepper._P, scratch,
                                     True)
        inertia = float(self._params.I_f)
        w = float(stepper.state.y[stepper.layout.omega_out])
        return [float(damping), inertia, float(stepper.state.t), held, 0.5 * inertia * w * w]

    def set_real(self, vrs, values):
        # fast path: one input set again to the valid value it holds (most steps of a master)
        self._pull_inputs()
        if len(vrs) == 1 and not self._inputs_changed and self._mode == MODE_STEP:
            var = self._by_vr.get(vrs[0])
            if (var is not None and var.causality == "input"
                    and values[0] == self._values[var.name]):
                return None
        return super().set_real(vrs, values)

    def get_real(self, vrs):
        # fast path for the common case (outputs after a doStep): one cached vector, no dispatch
        if self._mode == MODE_INSTANTIATED:
            return self._get(vrs, "Real", math.nan)  # refused (FMI 2.0 sec. 4.2.4)
        try:
            self._pull_inputs()
            out = self._current_outputs()
            if len(vrs) > 8:  # many values: one conversion of the vector beats item access
                out = out.tolist()
            index = self._real_out_index
            return [out[index[vr]] if vr in index else self._value_of_real(vr) for vr in vrs]
        except Exception:
            return self._get(vrs, "Real", math.nan)

    def _value_of_real(self, vr: int) -> float:
        var = self._by_vr[vr]
        if var.kind != "Real":
            raise TypeError(vr)
        return self._value_of(var)
