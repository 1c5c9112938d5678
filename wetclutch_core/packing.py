"""The packed parameter array and the input array the compiled kernels read (model.py).

Split out of model.py so that the right-hand side stays one readable file; everything here is
re-exported by ``wetclutch_core.model``.  numba freezes ``Slot``'s values at compile time, so
this file is part of _jit's cache key.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from enum import IntEnum

import numpy as np
from numba import njit

from wetclutch_core.interface import INPUT_NAMES, ShaftMode, shaft_mode_of
from wetclutch_core.parameters import FRICTION_LAWS, ClutchParameters, fields_info
from wetclutch_core.physics.contact import contact_pressure_coefficient, contact_ratio_coefficient
from wetclutch_core.physics.film import annulus_factor
from wetclutch_core.physics.friction import (
    C_CONSTANT,
    C_DYNAMIC,
    C_LAW,
    C_SCALE,
    C_STATIC,
    C_STRIBECK_V,
    N_COEFFICIENTS,
)
from wetclutch_core.state import StateLayout

# ---------------------------------------------------------------------------------------
# Packed parameter array: one ordered table (parameters.py fields, derived slots, friction
# block); the compiled kernels read P[Slot.<name>].  numba freezes Slot's values at compile
# time, so this file and parameters.py are part of _jit's cache key.
# ---------------------------------------------------------------------------------------
#: Slots computed from several fields (MODEL.md sections in the docstrings of the functions).
DERIVED_SLOTS: tuple[tuple[str, Callable[[ClutchParameters], float]], ...] = (
    ("cos_alpha", lambda p: math.cos(p.spline_pressure_angle)),
    ("permeability_term", lambda p: 12.0 * p.psi * p.d_m),
    ("contact_pressure_coefficient", lambda p: contact_pressure_coefficient(
        p.E_eq, p.asperity_density, p.asperity_radius, p.sigma)),
    ("contact_ratio_coefficient", lambda p: contact_ratio_coefficient(
        p.gamma_deform, p.asperity_density, p.asperity_radius, p.sigma)),
    ("friction_area", lambda p: p.friction_area),
    ("annulus_factor", lambda p: annulus_factor(p.R_o, p.R_i)),
    ("polar_factor", lambda p: p.R_o**4 - p.R_i**4),
    ("moment_factor", lambda p: 2.0 * math.pi / 3.0 * (p.R_o**3 - p.R_i**3)),
    ("mean_radius", lambda p: p.mean_radius),
)
#: The friction law's coefficient block, in the order of physics.friction's C_* indices.
FRICTION_BLOCK: dict[int, Callable[[ClutchParameters], float]] = {
    C_LAW: lambda p: FRICTION_LAWS[p.friction_law],
    C_CONSTANT: lambda p: p.friction_constant,
    C_STATIC: lambda p: p.friction_static,
    C_DYNAMIC: lambda p: p.friction_dynamic,
    C_STRIBECK_V: lambda p: p.stribeck_velocity,
    C_SCALE: lambda p: p.friction_scale,
}
#: Fields the kernels read directly: every field without a ``not_packed`` reason.
DIRECT_SLOTS = tuple(f.name for f in fields_info() if not f.metadata.get("not_packed"))
#: Slot names in packing order; the friction block starts at ``friction_coefficients``.
PACKED_SLOTS = DIRECT_SLOTS + tuple(name for name, _ in DERIVED_SLOTS) + (
    "friction_coefficients",)
Slot = IntEnum("Slot", [(name, i) for i, name in enumerate(PACKED_SLOTS)], module=__name__)
N_PACKED = len(PACKED_SLOTS) - 1 + N_COEFFICIENTS


def pack_parameters(params: ClutchParameters) -> np.ndarray:
    """The float64 array the compiled model reads, laid out by :data:`PACKED_SLOTS`."""
    P = np.zeros(N_PACKED)
    for name in DIRECT_SLOTS:
        P[Slot[name]] = getattr(params, name)
    for name, derive in DERIVED_SLOTS:
        P[Slot[name]] = derive(params)
    for index, value in FRICTION_BLOCK.items():
        P[Slot.friction_coefficients + index] = value(params)
    return P


# Inputs held over a call of the integrator: the interface's inputs in its order, then the
# pressure ramp p(t) = max(0, p0 + slope (t - t_ref)) and the shaft mode (interface.ShaftMode).
U_P0 = INPUT_NAMES.index("p_control")
U_OMEGA_IN = INPUT_NAMES.index("omega_in")
U_T_OIL = INPUT_NAMES.index("T_oil")
U_OMEGA_OUT_EXT = INPUT_NAMES.index("omega_out_ext")
U_T_LOAD = INPUT_NAMES.index("T_load")
U_P_SLOPE, U_T_REF, U_SHAFT_MODE = range(len(INPUT_NAMES), len(INPUT_NAMES) + 3)
# the actuator lag (MODEL.md 11b) starts from the piston pressure p_lag0 at t_lag
U_P_LAG0, U_T_LAG = U_SHAFT_MODE + 1, U_SHAFT_MODE + 2
N_INPUTS = U_T_LAG + 1
SHAFT_OWN = int(ShaftMode.OWN)
#: numba option of kernels that pass arrays through without allocating (see "Compiled kernels")
NO_REFCOUNT = {"_nrt": False}
SHAFT_IMPOSED_SPEED = int(ShaftMode.IMPOSED_SPEED)
SHAFT_LOAD_TORQUE = int(ShaftMode.LOAD_TORQUE)

def initial_state(params: ClutchParameters) -> np.ndarray:
    """Paper Sec. 3.1 (MODEL.md 1): h_0, h_1 as given, other gaps h_o, at rest, w2 = 0."""
    layout = StateLayout(params.n_pairs)
    gaps = np.full(layout.n_elements, params.h_o)
    gaps[0] = params.h0_initial
    gaps[1] = params.h1_initial
    y = np.zeros(layout.size)
    x_next = 0.0
    for i in range(layout.n_elements - 1, -1, -1):  # h_i = h_o + x_{i+1} - x_i
        y[i] = x_next + params.h_o - gaps[i]
        x_next = y[i]
    return y


@njit(cache=False, **NO_REFCOUNT)
def store_inputs(U, p_control, omega_in, T_oil, omega_out_ext, T_load, shaft_mode, p_slope,
                 t_ref, p_lag0, t_lag):
    """Write the held inputs into the input array ``U`` (:data:`N_INPUTS`): the interface's
    inputs (SI), the pressure ramp ``p_slope`` from ``t_ref``, the shaft mode's integer code and
    the actuator lag's start ``p_lag0`` at ``t_lag``; an input the mode does not use
    (``omega_out_ext`` unless the speed is imposed, ``T_load`` unless the load torque is) is
    stored as 0.  The one rule for :func:`make_inputs` (run as plain Python, its
    ``py_func``) and the clutch FMU's compiled step (``fmu_step``), compiled into its cache."""
    U[U_P0] = p_control
    U[U_OMEGA_IN] = omega_in
    U[U_T_OIL] = T_oil
    U[U_OMEGA_OUT_EXT] = omega_out_ext if shaft_mode == SHAFT_IMPOSED_SPEED else 0.0
    U[U_T_LOAD] = T_load if shaft_mode == SHAFT_LOAD_TORQUE else 0.0
    U[U_P_SLOPE] = p_slope
    U[U_T_REF] = t_ref
    U[U_SHAFT_MODE] = shaft_mode
    U[U_P_LAG0] = p_lag0
    U[U_T_LAG] = t_lag


def make_inputs(p_control: float, omega_in: float, T_oil: float, omega_out_ext: float = 0.0, *,
                p_slope: float = 0.0, t_ref: float = 0.0, T_load: float = 0.0,
                shaft_mode: ShaftMode | int = ShaftMode.OWN, p_lag0: float = 0.0,
                t_lag: float = 0.0) -> np.ndarray:
    """The input array held over an integrator call (SI units).

    ``shaft_mode`` (:class:`~wetclutch_core.interface.ShaftMode` or its code) says how the
    output shaft is modelled; inputs the mode does not use are stored as 0.  ``p_lag0`` is the
    piston pressure at ``t_lag`` (the start of the call) for the actuator lag of MODEL.md 11b;
    unused when off.
    """
    U = np.zeros(N_INPUTS)
    store_inputs.py_func(U, p_control, omega_in, T_oil, omega_out_ext, T_load,
                         shaft_mode_of(shaft_mode).value, p_slope, t_ref, p_lag0, t_lag)
    return U

