"""Clutch parameters: one frozen dataclass, SI units, the source of every value.

Every field carries metadata: ``unit`` (SI), ``description``, ``source`` (where the
value comes from: the paper's Table 1, a section of MODEL.md, or **[assumed]**), and
physical ``bounds`` used by :func:`validate`.  Parameter sets are TOML files in
``parameter_sets/`` (one per source); :func:`load_parameters` reads one by name or path
and reports *every* problem of a bad file in one :class:`ParameterError`.

This module is the single source of truth for the parameter list: the packed array the
compiled model reads (``model.pack_parameters``, laid out by ``model.PACKED_SLOTS``), the
FMU's parameter variables, the SSP parameter sets and the CLI's ``--set`` all derive from
:func:`fields_info`.

Adding a parameter:

1. one field here, in its section, with ``_p(unit, description, source, bounds...)``;
2. its value in every TOML set of ``parameter_sets/`` (a set missing it is refused, naming it);
3. read it in a kernel as ``P[Slot.<name>]`` (``model.Slot``: every field without a
   ``not_packed`` reason is packed under its own name, in field order).  A value the kernels
   need only in a combined form is marked ``not_packed="why"`` and its combination added to
   ``model.DERIVED_SLOTS``.

Nothing else is typed by hand: the indices, the packing, the FMU variable, the SSP ``.ssv``
entries (when ``cosim/ssp_package.py`` regenerates them) and ``wetclutch params`` follow
(``_jit.py`` recompiles the kernels, as this file is part of their cache key);
``tests/test_parameters.py`` checks that every field is packed or says why not.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from wetclutch_core.io import toml_value

PARAMETER_SET_DIR = Path(__file__).with_name("parameter_sets")
#: MODEL.md 1-8 fitted to the paper's Table 2 (``wetclutch calibrate``): the default set
#: while paper_reproduction does not meet the acceptance (:func:`default_parameter_set_name`)
DEFAULT_PARAMETER_SET = "paper_calibrated"
#: ... and the set used while no calibrated file exists
FALLBACK_PARAMETER_SET = "paper_table1"
#: the best MODEL.md 11 variant of the model discrimination (studies/fitting.py,
#: studies/variants.toml): the default set when its [meta] records the acceptance met
REPRODUCTION_PARAMETER_SET = "paper_reproduction"

#: Friction laws of MODEL.md section 5, by name -> integer code used by the compiled model.
FRICTION_LAWS = {"constant": 0, "stribeck": 1, "paper_fit": 2}


def code_list(codes: dict[str, int]) -> str:
    """"constant = 0, stribeck = 1, ...": a choice's Integer codes as the FMU variable and the
    SSP parameter sets describe them."""
    return ", ".join(f"{name} = {code}" for name, code in codes.items())

INF = math.inf


class ParameterError(ValueError):
    """A parameter set (or a single value) is invalid; ``problems`` lists every issue."""

    def __init__(self, problems: list[str], origin: str = "parameters") -> None:
        self.problems = capped(list(problems))
        self.origin = origin
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{origin}: {len(problems)} problem(s):\n{lines}")


#: longest list of problems shown; the rest is counted ("and N more")
MAX_PROBLEMS = 20


def capped(problems: list[str], limit: int = MAX_PROBLEMS) -> list[str]:
    """The first ``limit`` problems, then one line "and N more" (a list of ``limit + 1``, as
    :func:`unknown_parameter_problems` returns, is kept whole)."""
    if len(problems) <= limit + 1:
        return problems
    return problems[:limit] + [f"and {len(problems) - limit} more"]


def nearest_names(name: str, known) -> str:
    """"did you mean 'k_s'?" naming the closest known names (difflib), else a pointer to
    `wetclutch params`: a misspelt name gets a suggestion, not the list of every field."""
    import difflib

    close = difflib.get_close_matches(name, list(known), n=3, cutoff=0.6)
    if close:
        return "did you mean " + " or ".join(repr(c) for c in close) + "? (all: `wetclutch " \
            "params`)"
    return "`wetclutch params` lists the names"


def unknown_parameter_problems(keys, prefix: str = "") -> list[str]:
    """"unknown parameter 'x'" for each key that is not a field (first MAX_PROBLEMS named)."""
    names = field_names()
    unknown = [k for k in keys if k not in names]
    shown = [f"{prefix}unknown parameter {k!r}; {nearest_names(k, names)}"
             for k in unknown[:MAX_PROBLEMS]]
    if len(unknown) > MAX_PROBLEMS:
        shown.append(f"and {len(unknown) - MAX_PROBLEMS} more unknown parameters")
    return shown


def _p(
    unit: str,
    description: str,
    source: str,
    lower: float = 0.0,
    upper: float = INF,
    *,
    strict: bool = True,
    integer: bool = False,
    tunable: bool = True,
    off: float | None = None,
    not_packed: str = "",
) -> Any:
    """Field factory: required (no default; defaults live in the TOML sets) with metadata.

    ``strict`` makes the lower bound exclusive.  ``tunable`` says whether the value may
    change during a simulation (FMI causality parameter, variability tunable) -- geometry and
    the number of pairs change the state layout or the initial state, so they are fixed.
    ``off`` (sub-models of MODEL.md 11 only): the value that switches the sub-model off and
    reproduces MODEL.md 1-8 exactly; it is the field's default, so that a set written before
    the sub-model existed still loads.
    ``not_packed``: why the compiled kernels do not read this field directly (empty: they do,
    as ``P[Slot.<name>]``, see ``model.pack_parameters``).
    """
    extra = {} if off is None else {"default": off}
    return field(
        **extra,
        metadata={
            "unit": unit,
            "description": description,
            "source": source,
            "bounds": (lower, upper),
            "strict": strict,
            "integer": integer,
            "tunable": tunable,
            "off": off,
            "not_packed": not_packed,
        }
    )


T1 = "paper Table 1"
#: reasons for ``not_packed`` (the kernels read these fields through derived slots)
GEOMETRY = "enters through the derived slots friction_area, annulus_factor, polar_factor, " \
    "moment_factor, mean_radius"
INITIAL = "initial state only (model.initial_state)"
CANCELS = "cancels out of the gap relation (MODEL.md 1)"
PERMEABILITY = "packed as permeability_term = 12 psi d_m"
CONTACT = "packed as contact_pressure_coefficient / contact_ratio_coefficient"
FRICTION = "packed in the friction coefficient block (physics.friction.C_*)"
NOMINAL = "start value of an input (interface.INPUTS), not read by the kernels"


@dataclass(frozen=True)
class ClutchParameters:
    """All parameters of the wet-clutch model (MODEL.md sections 1-9), SI units."""

    # --- geometry and masses (MODEL.md 1, 9) -------------------------------------------
    n_pairs: int = _p("1", "number of friction pairs n", T1, 1, 256, strict=False,
                      integer=True, tunable=False)
    R_o: float = _p("m", "outer radius of the friction annulus", T1, tunable=False,
                    not_packed=GEOMETRY)
    R_i: float = _p("m", "inner radius of the friction annulus (printed as 'outer' in the paper)",
                    T1, tunable=False, not_packed=GEOMETRY)
    h_o: float = _p("m", "nominal gap of every film (all gaps equal at x = 0)", T1,
                    tunable=False)
    h0_initial: float = _p("m", "initial gap 0 (piston / first steel plate)",
                           "paper Sec. 3.1 (MODEL.md 1)", tunable=False, not_packed=INITIAL)
    h1_initial: float = _p("m", "initial gap 1 (first steel plate / first friction plate)",
                           "paper Sec. 3.1 (MODEL.md 1)", tunable=False, not_packed=INITIAL)
    m_p: float = _p("kg", "piston mass", T1, tunable=False)
    m_s: float = _p("kg", "steel plate mass", T1, tunable=False)
    m_f: float = _p("kg", "friction plate mass", T1, tunable=False)
    H_sd: float = _p("m", "steel plate thickness (cancels out of the gap relation, MODEL.md 1)",
                     T1, tunable=False, not_packed=CANCELS)
    H_fd: float = _p("m", "friction plate thickness (cancels out of the gap relation, MODEL.md 1)",
                     T1, tunable=False, not_packed=CANCELS)

    # --- piston, springs, damping (MODEL.md 2) -----------------------------------------
    A_p: float = _p("m2", "piston area", "MODEL.md 2 [assumed]: friction annulus pi(R_o^2-R_i^2)")
    k_r: float = _p("N/m", "return spring stiffness", T1)
    return_spring_preload: float = _p("N", "return spring preload", "MODEL.md 2 [assumed]",
                                      strict=False)
    piston_stop_stiffness: float = _p("N/m", "stiffness of the piston's hard retraction stop",
                                      "MODEL.md 2 [assumed]")
    piston_stop_damping: float = _p("N*s/m", "damping of the piston stop while in contact",
                                    "MODEL.md 2 [assumed]", strict=False)
    piston_stop_smoothing: float = _p("m", "length over which the stop's one-sided law is "
                                      "smoothed (softplus)", "MODEL.md 2 [assumed]")
    k_s: float = _p("N/m", "wave spring stiffness (Eq. 3) between consecutive steel plates",
                    "MODEL.md 2 [assumed]: Eq. 3 with the spring in parameter_sets notes",
                    strict=False)
    wave_spring_smoothing: float = _p("m", "length over which the wave springs' no-pull rule is "
                                      "smoothed (softplus)", "MODEL.md 2 [assumed]")
    c_s: float = _p("N*s/m", "damping coefficient on piston and steel plates (Eq. 4)", T1,
                    strict=False)

    # --- spline friction (MODEL.md 2, Eqs. 5-6) ----------------------------------------
    mu_s: float = _p("1", "spline friction coefficient", T1, strict=False)
    R_s: float = _p("m", "spline pitch radius of the steel plates (drum, outside)",
                    "MODEL.md 2 [assumed]")
    R_f: float = _p("m", "spline pitch radius of the friction plates (hub, inside)",
                    "MODEL.md 2 [assumed]")
    spline_pressure_angle: float = _p("rad", "spline pressure angle alpha",
                                      "MODEL.md 2 [assumed]", 0.0, math.pi / 2, strict=False,
                                      not_packed="packed as cos_alpha")
    spline_velocity_eps: float = _p("m/s", "splines' sign(v): stick band of the Karnopp model "
                                    "(stick_friction = 1) or velocity scale of tanh(v/v_eps) "
                                    "(stick_friction = 0); a numerical parameter",
                                    "MODEL.md 2, 11k [assumed]")

    # --- film and lubricant (MODEL.md 3, 6) --------------------------------------------
    psi: float = _p("m2", "permeability of the friction material", T1, strict=False,
                    not_packed=PERMEABILITY)
    d_m: float = _p("m", "friction material thickness", T1, strict=False, not_packed=PERMEABILITY)
    rho: float = _p("kg/m3", "lubricant density", T1,
                    not_packed="enters through eta_0 = 27.6 cSt * rho (MODEL.md 6)")
    eta_0: float = _p("Pa*s", "dynamic viscosity at T_0 (27.6 cSt * rho)",
                      "MODEL.md 6 [assumed]: MIL-PRF-23699-class oil")
    T_0: float = _p("K", "reference temperature of eta_0", "MODEL.md 6 [assumed]", 138.0)
    phi_r_H_min: float = _p("1", "H at which the pressure flow factor phi_r is floored",
                            "MODEL.md 3 [assumed]")
    film_gap_floor: float = _p("m", "smallest gap used in the squeeze-film law (robustness)",
                               "MODEL.md 3 [assumed]")
    shear_flow_factor: float = _p("1", "phi_f + phi_fs of the viscous torque",
                                  "MODEL.md 5 [assumed]: 1")
    torque_gap_floor: float = _p("m", "lower bound of h in the viscous torque",
                                 "MODEL.md 5 [assumed]: sigma")

    # --- asperity contact (MODEL.md 4) --------------------------------------------------
    asperity_density: float = _p("1/m2", "asperity density lambda", T1, not_packed=CONTACT)
    asperity_radius: float = _p("m", "asperity radius R", T1, not_packed=CONTACT)
    sigma: float = _p("m", "combined RMS roughness", T1)
    E_eq: float = _p("Pa", "equivalent Young's modulus E'", T1, not_packed=CONTACT)
    A_red: float = _p("1", "non-groove area coefficient", T1, 0.0, 1.0)
    gamma_deform: float = _p("1", "deformation coefficient gamma of the contact ratio",
                             "MODEL.md 4 [assumed]: 1", not_packed=CONTACT)

    # --- torques and output shaft (MODEL.md 5) -----------------------------------------
    I_f: float = _p("kg*m2", "output shaft inertia", T1)
    T_r: float = _p("N*m", "resistance torque of the output shaft", T1, strict=False)
    slip_eps: float = _p("rad/s", "slip's sgn(dw): stick band of the Karnopp lock-up "
                         "(stick_friction = 1) or slip scale of tanh(dw/eps) (stick_friction = "
                         "0); a numerical parameter", "MODEL.md 5, 11k [assumed]")
    shaft_speed_eps: float = _p("rad/s", "speed scale of tanh(w2/eps) in the resistance torque",
                                "MODEL.md 5 [assumed]")

    # --- friction coefficient laws (MODEL.md 5) -----------------------------------------
    friction_law: str = field(metadata={
        "unit": "", "description": "friction law: constant | stribeck | paper_fit",
        "source": "MODEL.md 5", "choices": tuple(FRICTION_LAWS), "tunable": False,
        "not_packed": FRICTION})
    friction_constant: float = _p("1", "coefficient of the constant law", "MODEL.md 5 [assumed]",
                                  0.0, 1.0, not_packed=FRICTION)
    friction_static: float = _p("1", "Stribeck law: coefficient at zero sliding speed",
                                "MODEL.md 5 [assumed]", 0.0, 1.0, not_packed=FRICTION)
    friction_dynamic: float = _p("1", "Stribeck law: coefficient at high sliding speed",
                                 "MODEL.md 5 [assumed]", 0.0, 1.0, not_packed=FRICTION)
    stribeck_velocity: float = _p("m/s", "Stribeck law: velocity scale", "MODEL.md 5 [assumed]",
                                  not_packed=FRICTION)
    friction_scale: float = _p("1", "multiplier on the paper-fit law (calibration handle)",
                               "MODEL.md 5 [assumed]: 1", not_packed=FRICTION)

    # --- nominal operating point (paper Table 1, MODEL.md 6, 8) -------------------------
    omega_in_nominal: float = _p("rad/s", "nominal input speed (2388 rpm)", T1, strict=False,
                                 not_packed=NOMINAL)
    p_max_nominal: float = _p("Pa", "maximum control pressure of the paper's profile", T1,
                              strict=False, not_packed=NOMINAL)
    T_oil_nominal: float = _p("K", "base oil temperature (also that of the paper's Tables 2-3, "
                              "which it does not state)", "MODEL.md 6 [assumed]: 40 degC",
                              not_packed=NOMINAL)

    # --- sub-models of MODEL.md 11 (each off by default: MODEL.md 1-8 exactly) -----------
    # Bounds are the physically plausible ranges of the cited sources (physics/ module docs).
    pressure_lag: float = _p(
        "s", "actuator lag tau_p: tau_p dp_pist/dt = p_control - p_pist (0 = off)",
        "MODEL.md 11b [assumed]; bounds: clutch fill / pressure-rise times (Shock Vib. 2021, "
        "5522998), physics/actuator.py", 0.0, 0.3, strict=False, off=0.0)
    friction_pressure_exponent: float = _p(
        "1", "friction pressure exponent a: f = f_law ((p_e + p_ref)/(1 MPa + p_ref))^-a",
        "MODEL.md 11c [assumed]; bounds: 2x the fit's (28.3 p_e)^-0.4 (paper Eq. 16), "
        "physics/friction_shape.py", 0.0, 0.8, strict=False, off=0.0)
    friction_pressure_reference: float = _p(
        "Pa", "reference pressure p_ref of the friction pressure factor",
        "MODEL.md 11c [assumed]; bounds: drag-level to clamp-level contact pressure, "
        "physics/friction_shape.py", 1.0e4, 2.0e6, strict=False,
        off=1.0e6)
    lift_coefficient: float = _p(
        "m3", "hydrodynamic lift k_h of a grooved pair (tapered-land Reynolds; 0 = off)",
        "MODEL.md 11a [assumed]; bounds: thrust pad 6 K B L^2 (Hamrock), physics/lift.py",
        0.0, 1.0e-4, strict=False, off=0.0)
    lift_taper_depth: float = _p(
        "m", "wedge height d of the lift's tapered land (fades as the gap exceeds it)",
        "MODEL.md 11a [assumed]; bounds: roughness (Table 1) to micro-groove depth (Yagi et al. "
        "2015), physics/lift.py", 1.0e-6, 1.0e-4, strict=False, off=1.0e-5)
    waviness_stiffness: float = _p(
        "N/m", "waviness spring k_w across each friction pair (0 = off)",
        "MODEL.md 11h [assumed]; bounds: paper Eq. 3 for a waved core <= 1 mm, "
        "physics/separation.py", 0.0, 2.0e5, strict=False, off=0.0)
    waviness_free_height: float = _p(
        "m", "free wave height h_w of the waviness spring (acts while the gap is below it)",
        "MODEL.md 11h [assumed]; bounds: up to 2 h_o, physics/separation.py", 0.0, 1.0e-3,
        strict=False, off=5.0e-4)
    wave_spring_preload_length: float = _p(
        "m", "installed compression l_0 of the wave springs (preload k_s l_0; 0 = off)",
        "MODEL.md 11h [assumed]; bounds: up to 2 h_o, physics/separation.py", 0.0, 1.0e-3,
        strict=False, off=0.0)
    thermal_capacity: float = _p(
        "J/K", "heat capacity C_th of the pack's interface temperature (0 = off)",
        "MODEL.md 11i [assumed]; bounds: the pack's steel, 460 J/(kg K) (Table 1 masses), "
        "physics/thermal.py", 0.0, 1930.0, strict=False, off=0.0)
    cooling_time: float = _p(
        "s", "cooling time constant tau_th of the pack by the oil flow",
        "MODEL.md 11i [assumed]; bounds: oil-flow cooling, physics/thermal.py", 0.5, 60.0,
        strict=False, off=10.0)
    friction_temperature_coefficient: float = _p(
        "1/K", "friction temperature factor b: f = f_law exp(-b theta) (0 = off)",
        "MODEL.md 11c/11i [assumed]; bounds: 2x the fit's e^-0.005T (paper Eq. 16), "
        "physics/thermal.py", 0.0, 0.01, strict=False, off=0.0)
    friction_pressure_sharpness: float = _p(
        "1", "sharpness m of the friction pressure factor's knee (1: the plain power form)",
        "MODEL.md 11c [assumed]; bounds 1..4: physics/friction_shape.py", 1.0, 4.0,
        strict=False, off=1.0)
    stick_friction: float = _p(
        "1", "sign() of the Coulomb laws of the splines (Eqs. 5-6) and of the slip (Eq. 15): "
        "1 = true stick (Karnopp stick band of width spline_velocity_eps / slip_eps), 0 = "
        "tanh regularisation (sections 1-8 as first written)",
        "MODEL.md 11k: Karnopp 1985, physics/spline.py", 0.0, 1.0, strict=False, off=0.0)
    spline_load_viscous: float = _p(
        "1", "share of the viscous drag T_v in the spline load T_i of Eqs. 5-6: 1 = the "
        "pair's whole torque (sections 1-8), 0 = its friction (asperity) torque T_c only",
        "MODEL.md 11j [assumed]: paper Sec. 2.4 names T_c the friction torque", 0.0, 1.0,
        strict=False, off=1.0)
    contact_exact_weight: float = _p(
        "1", "weight w of the exact Greenwood-Tripp F_5/2 in p_c (0 = the paper's fit)",
        "MODEL.md 11e [assumed]: Greenwood & Tripp 1970, physics/contact_exact.py", 0.0, 1.0,
        strict=False, off=0.0)
    asperity_plastic_fraction: float = _p(
        "1", "share chi of the lining asperities' interference below the yield separation "
        "that stays as a permanent set (0 = elastic asperities, sections 1-8)",
        "MODEL.md 11l [assumed]: elastic-plastic asperity unloading (Etsion, Kligerman and "
        "Kadin 2005), physics/plasticity.py; bounds 0..0.9: the first loading's stiffness "
        "(1 - chi of the elastic one) stays a tenth of it or more", 0.0, 0.9,
        strict=False, off=0.0)
    asperity_yield_separation: float = _p(
        "1", "film parameter H_y = h / sigma below which the lining's asperities yield "
        "(acts only with asperity_plastic_fraction > 0)",
        "MODEL.md 11l [assumed]; bounds 0..4: Eq. 10's contact begins at H = 4, "
        "physics/plasticity.py", 0.0, 4.0, strict=False, off=2.0)
    fill_resistance: float = _p(
        "Pa*s/m3", "feed resistance R_f of the piston chamber while it fills: p_pist = p - "
        "R_f A_p v_p for an advancing piston (0 = off)",
        "MODEL.md 11b (fill stroke) [assumed]; bounds: fill flow >= 0.05 L/s at 1 MPa, "
        "physics/actuator.py", 0.0, 2.0e10, strict=False, off=0.0)
    drain_resistance: float = _p(
        "Pa*s/m3", "exhaust resistance R_d of the piston chamber on release: p_pist = p + "
        "R_d A_p |v_p| for a returning piston (0 = a free drain)",
        "MODEL.md 11b (fill stroke) [assumed]; bounds as fill_resistance, physics/actuator.py",
        0.0, 2.0e10, strict=False, off=0.0)
    fill_pressure_exponent: float = _p(
        "1", "pressure exponent k of the feed resistance: R_f (p / 1.6 MPa)^k, 0 = a laminar "
        "feed from the control pressure (fill speed ~ p), 1 = a supply-limited fill (fill "
        "speed independent of the commanded pressure)",
        "MODEL.md 11b (fill stroke) [assumed]; bounds 0..1: physics/actuator.py", 0.0, 1.0,
        strict=False, off=0.0)
    pressure_lag_viscosity_exponent: float = _p(
        "1", "viscosity exponent n of the actuator lag: tau_p (eta(T_oil) / eta(T_0))^n; 1 = a "
        "laminar feed line (Hagen-Poiseuille), 0 = a lag that ignores the oil temperature",
        "MODEL.md 11b [assumed]: laminar line (Merritt 1967), physics/actuator.py", 0.0, 1.0,
        strict=False, off=1.0)
    fill_viscosity_exponent: float = _p(
        "1", "viscosity exponent n of the feed resistance: R_f (eta(T_oil) / eta(T_0))^n; 0 = "
        "the valve's metering orifice (supply-limited fill), 1 = a laminar feed",
        "MODEL.md 11b [assumed]: sharp orifice (Merritt 1967), physics/actuator.py", 0.0, 1.0,
        strict=False, off=0.0)
    drain_viscosity_exponent: float = _p(
        "1", "viscosity exponent n of the exhaust resistance: R_d (eta(T_oil) / eta(T_0))^n; 0 "
        "= the valve's exhaust orifice, 1 = a laminar exhaust",
        "MODEL.md 11b [assumed]: sharp orifice (Merritt 1967), physics/actuator.py", 0.0, 1.0,
        strict=False, off=0.0)
    fill_velocity_smoothing: float = _p(
        "m/s", "piston speed over which the feed resistance switches on (advance vs. drain)",
        "MODEL.md 11b [assumed]: 0.01 mm/s, well below fill speeds of mm/s and the piston's "
        "return speed, physics/actuator.py", 1.0e-6, 1.0e-2, strict=False, off=1.0e-5)

    # -- derived quantities (MODEL.md sections cited) -------------------------------------
    @property
    def friction_area(self) -> float:
        """Nominal friction area A_n = pi (R_o^2 - R_i^2) (MODEL.md 4)."""
        return math.pi * (self.R_o**2 - self.R_i**2)

    @property
    def mean_radius(self) -> float:
        """Sliding-speed radius r_m = (2/3)(R_o^3 - R_i^3)/(R_o^2 - R_i^2)."""
        return 2.0 / 3.0 * (self.R_o**3 - self.R_i**3) / (self.R_o**2 - self.R_i**2)

    def replace(self, **changes: Any) -> ClutchParameters:
        """A copy with ``changes`` applied, validated."""
        new = dataclasses.replace(self, **changes)
        validate(new)
        return new

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (TOML-ready)."""
        return dataclasses.asdict(self)


_FIELDS: tuple[dataclasses.Field, ...] = tuple(dataclasses.fields(ClutchParameters))


def fields_info() -> list[dataclasses.Field]:
    """The dataclass fields in declaration order (with their metadata)."""
    return list(_FIELDS)


def field_names() -> list[str]:
    """Names of all parameters."""
    return [f.name for f in fields_info()]


def check_value(f: dataclasses.Field, value: Any) -> list[str]:
    """Problems of one value against its field's metadata (empty list if fine)."""
    md = f.metadata
    if "choices" in md:
        if value not in md["choices"]:
            return [f"{f.name} = {value!r}: must be one of {', '.join(md['choices'])}"]
        return []
    if isinstance(value, bool) or not isinstance(value, int | float):
        return [f"{f.name} = {value!r}: must be a number ({md['unit']})"]
    if not math.isfinite(value):
        return [f"{f.name} = {value!r}: must be finite"]
    if md["integer"] and int(value) != value:
        return [f"{f.name} = {value!r}: must be an integer"]
    lower, upper = md["bounds"]
    low_ok = value > lower if md["strict"] else value >= lower
    if not low_ok or value > upper:
        rel = ">" if md["strict"] else ">="
        rng = f"{rel} {lower:g}" + ("" if upper == INF else f" and <= {upper:g}")
        unit = "" if md["unit"] in ("", "1") else f" {md['unit']}"
        return [f"{f.name} = {value!r}{unit}: must be {rng} ({md['description']})"]
    return []


def _relational_problems(values: dict[str, Any]) -> list[str]:
    """Problems that involve more than one parameter."""
    problems = []
    try:
        if values["R_i"] >= values["R_o"]:
            problems.append(f"R_i = {values['R_i']} m must be smaller than R_o = {values['R_o']} m")
        if values["h0_initial"] > 2 * values["h_o"] or values["h1_initial"] > 2 * values["h_o"]:
            problems.append("initial gaps h0_initial, h1_initial must not exceed 2 h_o")
        if values.get("stick_friction", 0.0) not in (0.0, 1.0):
            problems.append(f"stick_friction = {values['stick_friction']!r}: must be 0 (tanh) "
                            "or 1 (true stick)")
        if values["friction_static"] <= 0.0 and values.get("friction_law") == "stribeck":
            problems.append("friction_static must be > 0 so that the clutch can lock")
    except (KeyError, TypeError):
        pass  # missing / mistyped keys are reported on their own
    return problems


def validate(params: ClutchParameters) -> None:
    """Raise :class:`ParameterError` listing every problem of ``params``."""
    # the fields are scalars and names: a shallow read, not to_dict's deep copy (3x the cost,
    # paid once per parameter an FMU host sets)
    values = {f.name: getattr(params, f.name) for f in _FIELDS}
    problems: list[str] = []
    for f in _FIELDS:
        problems += check_value(f, values[f.name])
    if not problems:
        problems += _relational_problems(values)
    if problems:
        raise ParameterError(problems)


def parameters_from_dict(data: dict[str, Any], origin: str = "parameters") -> ClutchParameters:
    """Build validated parameters from a flat dict; unknown/missing keys are errors."""
    names = field_names()
    problems = unknown_parameter_problems(data)
    by_name = {f.name: f for f in fields_info()}
    # a MODEL.md 11 sub-model missing from an older set is off
    data = {**{k: by_name[k].metadata["off"] for k in names
               if k not in data and by_name[k].metadata.get("off") is not None}, **data}
    problems += [f"missing parameter {k!r}" for k in names if k not in data]
    for k, v in data.items():
        if k in by_name:
            problems += check_value(by_name[k], v)
    if not problems:
        problems += _relational_problems(data)
    if problems:
        raise ParameterError(problems, origin)
    clean = {k: (int(v) if by_name[k].metadata.get("integer") else
                 (float(v) if isinstance(v, int | float) else v)) for k, v in data.items()}
    return ClutchParameters(**clean)


def available_parameter_sets() -> list[str]:
    """Names of the parameter sets shipped with the package."""
    return sorted(p.stem for p in PARAMETER_SET_DIR.glob("*.toml"))


def resolve_parameter_set(name_or_path: str | Path | None) -> Path:
    """Path of a shipped set (by name) or of a TOML file."""
    if name_or_path is None:
        name_or_path = default_parameter_set_name()
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if path.is_dir():
            raise ParameterError([f"{str(path)!r} is a folder: give a parameter set name or a "
                                  ".toml file"])
        if not path.is_file():
            raise ParameterError([f"parameter file {str(path)!r} does not exist"])
        return path
    candidate = PARAMETER_SET_DIR / f"{name_or_path}.toml"
    if not candidate.is_file():
        raise ParameterError(
            [f"unknown parameter set {str(name_or_path)!r}; shipped sets: "
             f"{', '.join(available_parameter_sets())}, or give a path to a .toml file"])
    return candidate


def default_parameter_set_name() -> str:
    """The default set of every command.

    ``paper_reproduction`` (written by ``wetclutch discriminate --write-set``) when its
    ``[meta]`` marks it as the shipped default (``default = true``: the set that predicts
    best, docs/VALIDATION.md, whatever targets it misses, which its [meta] records) or records
    that it meets every reproduction target with all five behaviours of MODEL.md 8 at every
    point of Tables 2-3 (``meets_acceptance``); else the calibrated set when it exists
    (MODEL.md 10); else Table 1.
    """
    reproduction = PARAMETER_SET_DIR / f"{REPRODUCTION_PARAMETER_SET}.toml"
    if reproduction.is_file():
        try:
            meta = tomllib.loads(reproduction.read_text(encoding="utf-8")).get("meta", {})
        except (tomllib.TOMLDecodeError, UnicodeDecodeError):
            meta = {}
        if meta.get("default") is True or meta.get("meets_acceptance") is True:
            return REPRODUCTION_PARAMETER_SET
    if (PARAMETER_SET_DIR / f"{DEFAULT_PARAMETER_SET}.toml").is_file():
        return DEFAULT_PARAMETER_SET
    return FALLBACK_PARAMETER_SET


#: what a parameter file may hold at its top level
TOP_LEVEL_KEYS = ("base", "parameters", "meta")

#: how deep ``base = ...`` chains may go (a loop is refused long before)
MAX_BASE_DEPTH = 8


def _read_set(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ParameterError([f"not valid TOML: {exc}"], str(path)) from None
    except OSError as exc:
        raise ParameterError([f"cannot read it: {exc.strerror}"], str(path)) from None


def parameter_layers(name_or_path: str | Path | None = None) -> list[dict[str, Any]]:
    """The files that make a parameter set, base first: each ``{"path", "label", "values",
    "meta", "inherits"}``.

    A file may start with ``base = "paper_table1"`` (a shipped name, or a path relative to
    the file) and then list only the values it changes in ``[parameters]``; a file without
    ``base`` lists every field.
    """
    layers: list[dict[str, Any]] = []
    seen: set[Path] = set()
    current: str | Path | None = name_or_path
    origin = Path.cwd()
    while True:
        if isinstance(current, str) and layers and not (PARAMETER_SET_DIR / f"{current}.toml"
                                                        ).is_file():
            current = origin / current  # a relative base is relative to the inheriting file
        try:
            path = resolve_parameter_set(current)
        except ParameterError as exc:
            if not layers:
                raise
            # name the file whose ``base`` points nowhere, not only the missing set
            where = layers[-1]["path"]
            raise ParameterError([f"{where}: base = {layers[-1]['inherits']!r}: {p}"
                                  for p in exc.problems], str(where)) from None
        if path.resolve() in seen or len(layers) >= MAX_BASE_DEPTH:
            raise ParameterError([f"base = {str(current)!r}: the chain of bases loops or is "
                                  f"deeper than {MAX_BASE_DEPTH}"], str(layers[-1]["path"]))
        seen.add(path.resolve())
        doc = _read_set(path)
        base = doc.get("base")
        strangers = [k for k in doc if k not in TOP_LEVEL_KEYS]
        if strangers:
            raise ParameterError(capped([f"unknown top-level key {k!r} (a parameter set has "
                                         "base = ..., [parameters] and [meta])"
                                         for k in strangers]), str(path))
        table = doc.get("parameters", {} if base is not None else None)
        if not isinstance(table, dict):
            raise ParameterError(["no [parameters] table"], str(path))
        unknown = unknown_parameter_problems(table) if layers else []
        if unknown:  # a base's: named in the file that has them, not in the one inheriting it
            # (the --params file's own are listed with its other problems, parameters_from_dict)
            raise ParameterError(unknown, str(path))
        if base is not None and not isinstance(base, str):
            raise ParameterError([f"base = {base!r}: must be a set name or a file path (a "
                                  "string)"], str(path))
        label = path.stem if path.parent == PARAMETER_SET_DIR else str(path)
        layers.append({"path": path, "label": label, "values": table,
                       "meta": doc.get("meta", {}), "inherits": base})
        if base is None:
            return layers[::-1]
        current, origin = base, path.parent


def load_parameters(name_or_path: str | Path | None = None) -> ClutchParameters:
    """Load a parameter set by name (``paper_table1``) or path; ``None`` = the default set.

    The file holds a ``[parameters]`` table with every field of :class:`ClutchParameters`
    (SI units), or ``base = "NAME_OR_FILE"`` at the top and only the values it changes
    (:func:`parameter_layers`); anything else at top level (``[meta]``) is informational.
    """
    layers = parameter_layers(name_or_path)
    merged: dict[str, Any] = {}
    for layer in layers:
        merged.update(layer["values"])
    return parameters_from_dict(merged, str(layers[-1]["path"]))


def parameter_sources(name_or_path: str | Path | None = None) -> dict[str, str]:
    """Where each value of a set comes from: the field's documented source, the source an
    exported set recorded (``meta.value_sources``, "name: source"), the calibration that
    fitted it (a set's ``meta.free_parameters``), or the inheriting file that set it."""
    sources = {f.name: f.metadata["source"] for f in fields_info()}
    for position, layer in enumerate(parameter_layers(name_or_path)):
        fitted = set(layer["meta"].get("free_parameters", []))
        # an exported set (`wetclutch params --export`) records where each value came from
        recorded = dict(item.split(": ", 1) for item in layer["meta"].get("value_sources", [])
                        if isinstance(item, str) and ": " in item)
        for name in layer["values"]:
            if name in recorded:
                sources[name] = recorded[name]
            elif name in fitted:
                sources[name] = (f"fitted by {layer['meta'].get('source', 'a calibration')}"
                                 f" ({layer['label']}, {layer['meta'].get('date', 'undated')})")
            elif position > 0:
                sources[name] = f"set in {layer['label']} (base {layer['inherits']})"
    return sources


def parameter_set_meta(name_or_path: str | Path | None = None) -> dict[str, Any]:
    """The ``[meta]`` table of a parameter set (name, source, notes)."""
    return parameter_layers(name_or_path)[-1]["meta"]


def parse_assignment(text: str) -> tuple[str, Any]:
    """Parse ``name=value`` (CLI ``--set``) into a validated (name, value) pair."""
    if "=" not in text:
        raise ParameterError([f"{text!r}: expected NAME=VALUE"])
    name, raw = (s.strip() for s in text.split("=", 1))
    by_name = {f.name: f for f in fields_info()}
    if name not in by_name:
        raise ParameterError([f"unknown parameter {name!r}; {nearest_names(name, by_name)}"])
    f = by_name[name]
    value: Any = raw
    if "choices" not in f.metadata:
        try:
            value = float(raw)
        except ValueError:
            raise ParameterError([f"{name} = {raw!r}: not a number"]) from None
        if f.metadata["integer"] and value.is_integer():
            value = int(value)
    problems = check_value(f, value)
    if problems:
        raise ParameterError(problems)
    return name, value


def to_toml(params: ClutchParameters, meta: dict[str, Any], header: str = "") -> str:
    """Serialise a parameter set as TOML (``[meta]`` then ``[parameters]``, with units)."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    lines.append("[meta]")
    for k, v in meta.items():
        lines.append(f"{k} = {toml_value(v)}")
    lines.append("")
    lines.append("[parameters]")
    for f in fields_info():
        v = getattr(params, f.name)
        lines.append(f"{f.name} = {toml_value(v)}  # [{f.metadata['unit']}] "
                     f"{f.metadata['description']}; {f.metadata['source']}")
    return "\n".join(lines) + "\n"

