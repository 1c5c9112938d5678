"""The clutch's inputs and outputs, declared once (the role of a Reference-FMU's ``config.h``).

Every input has one name (the Python keyword of :meth:`Stepper.set_inputs`, the FMU variable,
the SSP connector, the CSV column), an SI unit, a display unit (:mod:`wetclutch_core.units`),
the :class:`~wetclutch_core.parameters.ClutchParameters` field holding its nominal value, an
envelope and a description.  The CLI's operating-point flags (``commands/args.py``), the
input check of the kernel (:func:`check_operating_point`), the FMU variable list
(:func:`fmu_input_variables`, :func:`fmu_output_variables`), the SSP ports and the docs'
variable table (:func:`variable_table_markdown`) are generated from :data:`INPUTS` and
:data:`OUTPUTS`; ``model.py`` takes its input slots and output offsets from them.

How a value travels: a CLI flag in its display unit (``--oil-temp-c 40``) is converted once,
here (:meth:`InputVariable.to_si`), to SI (313.15 K); the scenario and the kernel see only SI;
outputs leave in SI (CSV, FMU) and are converted back only for display.

Envelope (outside the laws' range the results are meaningless, not merely inaccurate: at
-73 degC the drag locked the shaft before any pressure): each input has hard limits, each
with the physical reason for it; inside them a warning band marks where a law is used beyond
its stated range.  Inputs the shaft mode does
not use are neither checked nor passed to the kernel.

Shaft modes (:class:`ShaftMode`) say how the output shaft is modelled:

- ``OWN`` (default): ``I_f w2' = sum (T_c + T_v) - T_r sgn(w2)`` (MODEL.md 5, paper Eq. 17);
- ``IMPOSED_SPEED``: ``w2 = omega_out_ext``, the shaft belongs to another model;
- ``LOAD_TORQUE``: ``I_f w2' = sum (T_c + T_v) - T_load``, the clutch owns the hub inertia and
  takes the load torque from a compliant driveline shaft (co-simulation).

Importing this module loads only the standard library.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

from wetclutch_core.parameters import load_parameters
from wetclutch_core.units import DISPLAY_UNITS, ZERO_CELSIUS_K, display_units_of


class ShaftMode(IntEnum):
    """How the output shaft speed w2 is obtained (the integer is the kernel's code, and the
    code of the FMU's Integer parameter ``shaft_mode``)."""

    OWN = 0
    IMPOSED_SPEED = 1
    LOAD_TORQUE = 2


#: The shaft modes' Integer codes by name (the FMU parameter ``shaft_mode``, the .ssv files),
#: described like the friction law's (``parameters.code_list``).
SHAFT_MODES = {mode.name.lower(): mode.value for mode in ShaftMode}


def shaft_mode_of(value: ShaftMode | int) -> ShaftMode:
    """The :class:`ShaftMode` of a member or an Integer code; a ValueError naming the codes
    otherwise (a bool is not a code: the Booleans this switch replaced could contradict)."""
    if type(value) is ShaftMode:
        return value
    if isinstance(value, bool) or not isinstance(value, int) or value not in SHAFT_MODES.values():
        codes = ", ".join(f"{name} = {code}" for name, code in SHAFT_MODES.items())
        raise ValueError(f"shaft_mode = {value!r}: must be one of {codes}")
    return ShaftMode(value)


#: ClutchParameters fields a drivetrain model takes over (same name, meaning and unit) when
#: the clutch's own shaft is replaced by another model (SSP system, drivetrain FMU).
SHAFT_FIELDS = ("I_f", "T_r", "shaft_speed_eps")


class OperatingPointError(ValueError):
    """Inputs outside the envelope; ``problems`` lists every one."""

    def __init__(self, problems: list[str]) -> None:
        self.problems = list(problems)
        super().__init__("; ".join(self.problems))


@dataclass(frozen=True)
class Limit:
    """One bound of an envelope and where it comes from."""

    value: float
    source: str
    inclusive: bool = True


@dataclass(frozen=True)
class Envelope:
    """Hard limits ``lower..upper``; inside them, warnings outside ``warn_below..warn_above``."""

    lower: Limit
    upper: Limit
    warn_below: Limit | None = None
    warn_above: Limit | None = None

    def contains(self, value: float) -> bool:
        low_ok = value >= self.lower.value if self.lower.inclusive else value > self.lower.value
        high_ok = value <= self.upper.value if self.upper.inclusive else value < self.upper.value
        return low_ok and high_ok


@dataclass(frozen=True)
class InputVariable:
    """One input of the clutch (SI inside; ``display_unit`` for people)."""

    name: str
    unit: str
    display_unit: str | None
    description: str
    envelope: Envelope
    nominal_field: str | None = None  # ClutchParameters field of its nominal value
    start: float = 0.0  # start value when there is no nominal field
    used_in: tuple[ShaftMode, ...] = tuple(ShaftMode)
    #: the quantity's name in its display unit: the CLI flag (``--rpm``), the keyword of
    #: ``scenarios.paper_scenario`` and the sweep axis; None = not an operating-point flag
    display_name: str | None = None
    display_help: str = ""
    label: str = ""  # a few words for messages ("control pressure")

    def to_si(self, display_value: float) -> float:
        """A value in the display unit -> SI (the one conversion at the edge)."""
        if self.display_unit is None:
            return display_value
        return DISPLAY_UNITS[self.display_unit].to_si(display_value)

    def to_display(self, si_value: float) -> float:
        """An SI value -> the display unit."""
        if self.display_unit is None:
            return si_value
        return DISPLAY_UNITS[self.display_unit].from_si(si_value)

    def nominal(self, params: Any) -> float:
        """The SI start value: the parameter set's nominal field, else :attr:`start`."""
        return float(getattr(params, self.nominal_field)) if self.nominal_field else self.start

    def _label(self, value: float, si_value: float | None = None) -> str:
        text = f"{self.label} {self.name} = {value!r} {self.unit}".lstrip()
        if self.display_unit is not None and si_value is None and math.isfinite(value):
            text += f" ({self.to_display(value):.6g} {self.display_unit})"
        return text

    def _range_text(self) -> str:
        e = self.envelope
        lo = "" if e.lower.inclusive else " (excluded)"
        hi = "" if e.upper.inclusive else " (excluded)"
        text = f"{e.lower.value:g}{lo}..{e.upper.value:g}{hi} {self.unit}"
        if self.display_unit is not None:
            low, high = self.to_display(e.lower.value), self.to_display(e.upper.value)
            text += f" = {low:.6g}..{high:.6g} {self.display_unit}"
        return text

    def problems(self, value: Any) -> list[str]:
        """Why ``value`` is not acceptable (empty if it is)."""
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not math.isfinite(value):
            return [f"{self.label} {self.name} = {value!r} {self.unit}: must be a finite "
                    "number".lstrip()]
        if not self.envelope.contains(value):
            e = self.envelope
            return [f"{self._label(value)}: must be within {self._range_text()} "
                    f"(lower: {e.lower.source}; upper: {e.upper.source})"]
        return []

    def warnings(self, value: float) -> list[str]:
        """Where an acceptable ``value`` lies outside the range a law was made for."""
        e = self.envelope
        out = []
        if e.warn_below is not None and value < e.warn_below.value:
            out.append(f"{self._label(value)} is below {e.warn_below.value:g} {self.unit}: "
                       f"{e.warn_below.source}")
        if e.warn_above is not None and value > e.warn_above.value:
            out.append(f"{self._label(value)} is above {e.warn_above.value:g} {self.unit}: "
                       f"{e.warn_above.source}")
        return out


def _celsius(t_c: float) -> float:
    return DISPLAY_UNITS["degC"].to_si(t_c)


#: the friction fit's stated range of sliding speed, v <= 30 m/s (MODEL.md 5) [m/s] ...
FRICTION_FIT_MAX_SLIDING_SPEED = 30.0
#: ... as an input speed [rad/s]: the slip at which the sliding speed at the mean radius r_m of
#: Table 1's annulus reaches it (r_m = 78.25 mm, ClutchParameters.mean_radius)
_FIT_SPEED_LIMIT = (FRICTION_FIT_MAX_SLIDING_SPEED
                    / load_parameters("paper_table1").mean_radius)

SPEED_LIMIT = Limit(3000.0, "a host's error is assumed above 3000 rad/s (28,600 rpm, beyond "
                            "any turbine shaft; the paper runs 888-2488 rpm)")

#: The inputs in the kernel's slot order (model.py derives its U_* indices from it).
INPUTS: tuple[InputVariable, ...] = (
    InputVariable(
        "p_control", "Pa", "MPa",
        "control pressure on the piston (MODEL.md 2, 8); start: the paper's maximum pressure, "
        "so the clutch engages",
        Envelope(Limit(0.0, "a gauge pressure in the piston chamber cannot pull (MODEL.md 2)"),
                 Limit(20e6, "a host's error is assumed above 20 MPa (10x the paper's 1.3-1.7 "
                             "MPa, beyond any clutch actuator)"),
                 warn_above=Limit(5e6, "beyond the friction fit's stated range p_e 0-5 MPa "
                                       "(MODEL.md 5)")),
        nominal_field="p_max_nominal", display_name="pressure_mpa", label="control pressure",
        display_help="maximum control pressure of the paper's profile [MPa]"),
    InputVariable(
        "omega_in", "rad/s", "rpm", "input (drum) speed w1; start: the paper's 2388 rpm",
        Envelope(Limit(0.0, "the drum does not reverse (MODEL.md 5: sgn regularised, w >= 0)"),
                 SPEED_LIMIT,
                 warn_above=Limit(_FIT_SPEED_LIMIT, "the sliding speed at the mean radius "
                                  "exceeds the friction fit's stated range v 0-30 m/s "
                                  "(MODEL.md 5)")),
        nominal_field="omega_in_nominal", display_name="rpm", label="input speed",
        display_help="input speed [rpm]"),
    InputVariable(
        "T_oil", "K", "degC", "oil temperature (viscosity, MODEL.md 6; friction fit, MODEL.md 5)",
        Envelope(Limit(ZERO_CELSIUS_K, "the friction fit uses ln(T in degC) (MODEL.md 5), "
                                       "undefined at and below 0 degC; at -40..-20 degC the "
                                       "clutch never engages in this model", inclusive=False),
                 Limit(_celsius(246.0), "the flash point of a MIL-PRF-23699 oil, >= 246 degC "
                                        "(the lubricant of MODEL.md 6)"),
                 warn_below=Limit(_celsius(20.0), "below the friction fit's stated range "
                                  "20-120 degC (MODEL.md 5); at 0-10 degC engagement takes "
                                  "0.8-1.1 s and the plates do not settle within 4 s"),
                 warn_above=Limit(_celsius(120.0), "above the friction fit's stated range "
                                  "20-120 degC (MODEL.md 5)")),
        nominal_field="T_oil_nominal", display_name="oil_temp_c", label="oil temperature",
        display_help="oil temperature [degC]"),
    InputVariable(
        "omega_out_ext", "rad/s", "rpm",
        "output shaft speed imposed by another model; used only when the shaft mode is "
        "imposed speed (FMU: shaft_mode = 1)",
        Envelope(Limit(0.0, "the output shaft coasts down to zero and never reverses "
                            "(MODEL.md 5)"), SPEED_LIMIT),
        used_in=(ShaftMode.IMPOSED_SPEED,), label="external output speed"),
    InputVariable(
        "T_load", "N*m", None,
        "load torque on the output shaft from a compliant driveline, replacing T_r sgn(w2): "
        "I_f w2' = sum T - T_load; used only when the shaft mode is load torque",
        Envelope(Limit(-1e5, "a host's error is assumed beyond 1e5 N m (twice the clutch's "
                             "capacity n f p A_p r_m = 8 * 0.3 * 20 MPa * 0.0136 m2 * 0.078 m "
                             "at the pressure limit)"),
                 Limit(1e5, "the same bound in the driving direction")),
        used_in=(ShaftMode.LOAD_TORQUE,), label="load torque"),
)

_BY_NAME = {v.name: v for v in INPUTS}
INPUT_NAMES = tuple(v.name for v in INPUTS)


def input_variable(name: str) -> InputVariable:
    """The input called ``name`` (KeyError naming the known inputs otherwise)."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"no input {name!r}; inputs: {', '.join(INPUT_NAMES)}") from None


def operating_point_inputs() -> list[InputVariable]:
    """The inputs a scenario sets by a CLI flag (those with a display name)."""
    return [v for v in INPUTS if v.display_name is not None]


def nominal_fields() -> dict[str, str]:
    """``{input name: ClutchParameters field}`` for inputs whose start is a nominal field."""
    return {v.name: v.nominal_field for v in INPUTS if v.nominal_field is not None}


def nominal_inputs(params: Any) -> dict[str, float]:
    """Every input's SI start value for a parameter set."""
    return {v.name: v.nominal(params) for v in INPUTS}


def nominal_display_values(params: Any) -> dict[str, float]:
    """``{display name: nominal value in display units}`` of the operating-point inputs
    (``{"pressure_mpa": 1.6, "rpm": 2388.0, "oil_temp_c": 40.0}`` for the paper's)."""
    return {v.display_name: v.to_display(v.nominal(params)) for v in operating_point_inputs()}


def _check_spec(var: InputVariable) -> tuple:
    e = var.envelope
    return (e.lower.value, e.lower.inclusive, e.upper.value, e.upper.inclusive,
            -math.inf if e.warn_below is None else e.warn_below.value,
            math.inf if e.warn_above is None else e.warn_above.value,
            frozenset(int(m) for m in var.used_in))


#: the envelope as plain numbers, for the per-step fast path of check_operating_point
_CHECK_SPECS = {v.name: _check_spec(v) for v in INPUTS}


def check_spec(name: str) -> tuple:
    """The envelope of input ``name`` as plain numbers: (lower, lower inclusive, upper, upper
    inclusive, warn below, warn above, the shaft-mode codes that use it).  A value passes
    :func:`check_operating_point` without a warning iff it is inside both bands."""
    return _CHECK_SPECS[name]


def check_operating_point(values: Mapping[str, Any],
                          shaft_mode: ShaftMode = ShaftMode.OWN) -> list[str]:
    """Check the inputs ``values`` (SI, by name) used in ``shaft_mode`` against the envelope.

    Raises :class:`OperatingPointError` naming every input that is not finite or outside its
    hard limits (each with the limit's source); returns the warnings of the acceptable ones.
    Inputs the mode does not use are ignored, whatever their value; unknown names are errors.
    (Called at every FMU step: the common case is decided on plain numbers.)
    """
    mode = int(shaft_mode)
    flagged = []
    for name, value in values.items():
        spec = _CHECK_SPECS.get(name)
        if spec is None:
            flagged.append(name)
            continue
        lo, lo_incl, hi, hi_incl, warn_lo, warn_hi, modes = spec
        if mode not in modes:
            continue
        if (type(value) is float or type(value) is int) \
                and (lo <= value if lo_incl else lo < value) \
                and (value <= hi if hi_incl else value < hi) \
                and warn_lo <= value <= warn_hi:
            continue  # finite (NaN fails every comparison), inside, no warning
        flagged.append(name)
    if not flagged:
        return []
    problems = [f"unknown input {k!r}; inputs: {', '.join(INPUT_NAMES)}"
                for k in flagged if k not in _BY_NAME]
    warnings: list[str] = []
    for name in flagged:
        var = _BY_NAME.get(name)
        if var is None:
            continue
        found = var.problems(values[name])
        problems += found
        if not found:
            warnings += var.warnings(float(values[name]))
    if problems:
        raise OperatingPointError(problems)
    return warnings


# ---------------------------------------------------------------------------------------
# Outputs
# ---------------------------------------------------------------------------------------
#: index ranges of the per-element output blocks for n pairs
BLOCK_RANGES = {"gap": lambda n: range(n + 1), "element": lambda n: range(n + 1),
                "pair": lambda n: range(1, n + 1)}


@dataclass(frozen=True)
class OutputVariable:
    """One output (a scalar, or a block ``name_i`` over gaps, elements or pairs)."""

    name: str
    unit: str
    description: str
    block: str | None = None  # None: scalar; "gap" 0..n, "element" 0..n, "pair" 1..n
    fmu_name: str | None = None  # FMU variable name (``{i}`` for blocks); default: name
    in_fmu: bool = True  # False: repeats an FMU input

    def columns(self, n_pairs: int) -> list[str]:
        """CSV / Python names: ``name`` or ``name_i`` for every index of the block."""
        if self.block is None:
            return [self.name]
        return [f"{self.name}_{i}" for i in BLOCK_RANGES[self.block](n_pairs)]

    def fmu_names(self, n_pairs: int) -> list[tuple[str, str]]:
        """(FMU name, description) for every column."""
        pattern = self.fmu_name or (self.name if self.block is None else self.name + "[{i}]")
        if self.block is None:
            return [(pattern, self.description)]
        out = []
        for i in BLOCK_RANGES[self.block](n_pairs):
            j = "the end plate" if i == n_pairs else i + 1
            out.append((pattern.format(i=i), self.description.format(i=i, j=j)))
        return out


#: Output columns of ``model.output_row`` in order: the scalars, then the blocks.
OUTPUTS: tuple[OutputVariable, ...] = (
    OutputVariable("p_control", "Pa", "control pressure p(t)", in_fmu=False),
    OutputVariable("omega_in", "rad/s", "input speed w1", in_fmu=False),
    OutputVariable("omega_out", "rad/s", "output shaft speed w2 (its state, or omega_out_ext "
                                         "when the speed is imposed; MODEL.md 5)"),
    OutputVariable("slip", "rad/s", "slip speed w1 - w2"),
    OutputVariable("torque_friction", "N*m",
                   "asperity friction torque summed over the n pairs (MODEL.md 5, T_c)"),
    OutputVariable("torque_viscous", "N*m",
                   "viscous film-shear torque summed over the n pairs (MODEL.md 5, T_v)"),
    OutputVariable("torque", "N*m", "total transmitted torque T_c + T_v"),
    OutputVariable("clamp_force", "N", "axial load the fixed end plate takes from the pack"),
    OutputVariable("friction_power", "W", "power dissipated by asperity friction T_c (w1-w2)"),
    OutputVariable("viscous_power", "W", "power dissipated by film shear T_v (w1-w2)"),
    OutputVariable("U_gd", "1", "gap deviation coefficient, paper Eq. 18 as printed (MODEL.md 7)"),
    OutputVariable("U_gd_pairs", "1", "gap deviation coefficient over the n friction pairs only"),
    OutputVariable("W_in", "J", "work taken from the input shaft, integral of T w1 dt"),
    OutputVariable("W_res", "J", "work of the output shaft's resistance (or load) torque"),
    OutputVariable("E_fric", "J", "energy dissipated by asperity friction"),
    OutputVariable("E_visc", "J", "energy dissipated by film shear"),
    OutputVariable("energy_dissipated", "J", "E_fric + E_visc"),
    OutputVariable("gap", "m", "oil-film gap h_{i} between element {i} and {j} (MODEL.md 1)",
                   "gap"),
    OutputVariable("x", "m", "axial displacement of element {i} (0 = piston; MODEL.md 1)",
                   "element"),
    OutputVariable("v", "m/s", "axial velocity of element {i}", "element"),
    OutputVariable("torque_friction", "N*m", "asperity friction torque of friction pair {i}",
                   "pair", "pair_torque_friction[{i}]"),
    OutputVariable("torque_viscous", "N*m", "viscous torque of friction pair {i}", "pair",
                   "pair_torque_viscous[{i}]"),
    OutputVariable("contact_ratio", "1", "asperity contact ratio C of pair {i} (MODEL.md 4)",
                   "pair", "contact_ratio[{i}]"),
)

SCALAR_OUTPUT_NAMES = tuple(o.name for o in OUTPUTS if o.block is None)
BLOCK_OUTPUTS = tuple(o for o in OUTPUTS if o.block is not None)


def output_names(n_pairs: int) -> list[str]:
    """Every output column for ``n_pairs`` pairs, in the order of :data:`OUTPUTS`."""
    return [c for o in OUTPUTS for c in o.columns(n_pairs)]


def output_units(n_pairs: int) -> dict[str, str]:
    """``{column: SI unit}`` for every output column."""
    return {c: o.unit for o in OUTPUTS for c in o.columns(n_pairs)}


def output_variable_names(n_pairs: int) -> dict[str, str]:
    """``{column: variable name}``: the FMU's name of each output column (``gap_3`` ->
    ``gap[3]``, ``torque_friction_2`` -> ``pair_torque_friction[2]``), the column's own name
    for a scalar (also those the FMU only takes as inputs: ``p_control``, ``omega_in``)."""
    names = {}
    for o in OUTPUTS:
        columns = o.columns(n_pairs)
        if o.block is None:
            names[columns[0]] = o.name
        else:
            names.update(zip(columns, (n for n, _ in o.fmu_names(n_pairs)), strict=True))
    return names


# ---------------------------------------------------------------------------------------
# What the FMU, SSP and docs layers read
# ---------------------------------------------------------------------------------------
def fmu_input_variables(params: Any) -> list[dict[str, Any]]:
    """The FMU's inputs: name, unit, display unit, start (SI), min, max, description."""
    out = []
    for v in INPUTS:
        e = v.envelope
        out.append({"name": v.name, "unit": v.unit, "display_unit": v.display_unit,
                    "start": v.nominal(params), "min": e.lower.value, "max": e.upper.value,
                    "description": v.description})
    return out


def fmu_output_variables(n_pairs: int) -> list[dict[str, Any]]:
    """The FMU's outputs: name, unit, display unit, description and the index of the value in
    ``Stepper.output_vector()``; inputs repeated as outputs are left out."""
    out = []
    index = 0
    for o in OUTPUTS:
        names = o.fmu_names(n_pairs)
        if o.in_fmu:
            shown = display_units_of(o.unit)
            for k, (name, text) in enumerate(names):
                out.append({"name": name, "unit": o.unit, "display_unit":
                            shown[0].name if shown else None, "description": text,
                            "output_index": index + k})
        index += len(names)
    return out


def port(name: str) -> tuple[str, str, str]:
    """(name, causality, SI unit) of the clutch connector ``name`` (an input or a scalar
    output), for SSP connectors."""
    if name in _BY_NAME:
        return name, "input", _BY_NAME[name].unit
    for o in OUTPUTS:
        if o.block is None and o.name == name:
            return name, "output", o.unit
    raise KeyError(f"the clutch has no scalar connector {name!r}")


def variable_table_markdown(n_pairs: int = 8) -> str:
    """The docs' table of the clutch's inputs and scalar outputs (Markdown)."""
    lines = ["| variable | causality | unit | display unit | envelope | description |",
             "| --- | --- | --- | --- | --- | --- |"]
    for v in INPUTS:
        e = v.envelope
        lines.append(f"| `{v.name}` | input | {v.unit} | {v.display_unit or ''} | "
                     f"{e.lower.value:g}..{e.upper.value:g} | {v.description} |")
    for o in OUTPUTS:
        if not o.in_fmu:
            continue
        name = o.fmu_name or (o.name if o.block is None else o.name + "[{i}]")
        text = o.description.replace("{i}", "i").replace("{j}", "i+1")
        shown = ", ".join(d.name for d in display_units_of(o.unit))
        lines.append(f"| `{name.format(i='i')}` | output | {o.unit} | {shown} |  | {text} |")
    return "\n".join(lines) + "\n"
