"""The clutch model: state layout (declared once), packed parameters, right-hand side, Jacobian.

State vector (MODEL.md 1-2, 5), for n friction pairs and elements i = 0..n::

    y = [ x_0 .. x_n | v_0 .. v_n | w2 | W_in  W_res  E_fric  E_visc ]

x_i axial displacement of element i (0 = piston, odd = steel, even >= 2 = friction plate),
v_i its velocity, w2 the output shaft speed, then four energy quadratures: work taken from the
input (int T w1 dt), work of the resistance torque (int T_r sgn(w2) w2 dt), and the energy
dissipated by asperity friction and by film shear (int T_c (w1 - w2) dt, int T_v (w1 - w2) dt).

Gap g = 0..n lies between element g and g+1 (element n+1 is the fixed end plate, x = 0):
h_g = h_o + x_{g+1} - x_g (MODEL.md 1).  Gap 0 has no relative rotation and no lining.

The Jacobian is returned in the blocks the Rosenbrock solver needs (x' = v exactly, the
quadratures feed nothing back): J_vx, J_vv (banded, (n+1)^2), J_vw (column), J_wx (row), J_ww.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from wetclutch_core.interface import INPUT_NAMES, ShaftMode
from wetclutch_core.parameters import FRICTION_LAWS, ClutchParameters
from wetclutch_core.physics.contact import (
    asperity_pressure,
    contact_pressure_coefficient,
    contact_ratio_coefficient,
)
from wetclutch_core.physics.film import (
    annulus_factor,
    shear_torque_coefficient,
    squeeze_damping,
)
from wetclutch_core.physics.friction import (
    N_COEFFICIENTS,
    asperity_friction_torque,
    friction_coefficient,
    friction_coefficient_slopes,
)
from wetclutch_core.physics.smooth import smooth_sign
from wetclutch_core.physics.spline import spline_friction
from wetclutch_core.physics.springs import (
    piston_stop_force,
    return_spring_force,
    wave_spring_force,
)
from wetclutch_core.physics.viscosity import roelands_viscosity

# ---------------------------------------------------------------------------------------
# Packed parameter array: the compiled kernels read parameters by these indices.
# ---------------------------------------------------------------------------------------
(P_N, P_H_O, P_M_P, P_M_S, P_M_F, P_A_P, P_K_R, P_PRELOAD, P_STOP_K, P_STOP_C, P_K_S, P_C_S,
 P_MU_S, P_R_S, P_R_F, P_COS_ALPHA, P_V_EPS, P_PERM, P_ETA_0, P_T_0, P_PHI_H_MIN, P_FILM_FLOOR,
 P_SHEAR, P_TORQUE_FLOOR, P_SIGMA, P_PC_COEF, P_C_COEF, P_A_RED, P_A_N, P_I_F, P_T_R,
 P_SLIP_EPS, P_SHAFT_EPS, P_FILM_GEOM, P_POLAR, P_MOMENT, P_R_M, P_STOP_SMOOTH, P_SPRING_SMOOTH,
 P_FRICTION) = range(40)
N_PACKED = P_FRICTION + N_COEFFICIENTS

# Inputs held over a call of the integrator: the interface's inputs in its order, then the
# pressure ramp p(t) = max(0, p0 + slope (t - t_ref)) and the shaft mode (interface.ShaftMode).
U_P0 = INPUT_NAMES.index("p_control")
U_OMEGA_IN = INPUT_NAMES.index("omega_in")
U_T_OIL = INPUT_NAMES.index("T_oil")
U_OMEGA_OUT_EXT = INPUT_NAMES.index("omega_out_ext")
U_T_LOAD = INPUT_NAMES.index("T_load")
U_P_SLOPE, U_T_REF, U_SHAFT_MODE = range(len(INPUT_NAMES), len(INPUT_NAMES) + 3)
N_INPUTS = U_SHAFT_MODE + 1
SHAFT_OWN = int(ShaftMode.OWN)
SHAFT_IMPOSED_SPEED = int(ShaftMode.IMPOSED_SPEED)
SHAFT_LOAD_TORQUE = int(ShaftMode.LOAD_TORQUE)

N_QUADRATURES = 4
Q_IN, Q_RES, Q_FRIC, Q_VISC = range(N_QUADRATURES)


@dataclass(frozen=True)
class StateLayout:
    """Where each quantity lives in the state vector (the one declaration of it)."""

    n_pairs: int

    @property
    def n_elements(self) -> int:
        return self.n_pairs + 1

    @property
    def x(self) -> slice:
        return slice(0, self.n_elements)

    @property
    def v(self) -> slice:
        return slice(self.n_elements, 2 * self.n_elements)

    @property
    def omega_out(self) -> int:
        return 2 * self.n_elements

    @property
    def quadratures(self) -> slice:
        return slice(2 * self.n_elements + 1, 2 * self.n_elements + 1 + N_QUADRATURES)

    @property
    def size(self) -> int:
        return 2 * self.n_elements + 1 + N_QUADRATURES

    def names(self) -> list[str]:
        ne = self.n_elements
        return ([f"x_{i}" for i in range(ne)] + [f"v_{i}" for i in range(ne)] + ["omega_out"]
                + ["W_in", "W_res", "E_fric", "E_visc"])


def pack_parameters(params: ClutchParameters) -> np.ndarray:
    """The float64 array the compiled model reads (derived quantities precomputed)."""
    P = np.zeros(N_PACKED)
    P[P_N] = params.n_pairs
    P[P_H_O] = params.h_o
    P[P_M_P] = params.m_p
    P[P_M_S] = params.m_s
    P[P_M_F] = params.m_f
    P[P_A_P] = params.A_p
    P[P_K_R] = params.k_r
    P[P_PRELOAD] = params.return_spring_preload
    P[P_STOP_K] = params.piston_stop_stiffness
    P[P_STOP_C] = params.piston_stop_damping
    P[P_K_S] = params.k_s
    P[P_C_S] = params.c_s
    P[P_MU_S] = params.mu_s
    P[P_R_S] = params.R_s
    P[P_R_F] = params.R_f
    P[P_COS_ALPHA] = math.cos(params.spline_pressure_angle)
    P[P_V_EPS] = params.spline_velocity_eps
    P[P_PERM] = 12.0 * params.psi * params.d_m
    P[P_ETA_0] = params.eta_0
    P[P_T_0] = params.T_0
    P[P_PHI_H_MIN] = params.phi_r_H_min
    P[P_FILM_FLOOR] = params.film_gap_floor
    P[P_SHEAR] = params.shear_flow_factor
    P[P_TORQUE_FLOOR] = params.torque_gap_floor
    P[P_SIGMA] = params.sigma
    P[P_PC_COEF] = contact_pressure_coefficient(params.E_eq, params.asperity_density,
                                                params.asperity_radius, params.sigma)
    P[P_C_COEF] = contact_ratio_coefficient(params.gamma_deform, params.asperity_density,
                                            params.asperity_radius, params.sigma)
    P[P_A_RED] = params.A_red
    P[P_A_N] = params.friction_area
    P[P_I_F] = params.I_f
    P[P_T_R] = params.T_r
    P[P_SLIP_EPS] = params.slip_eps
    P[P_SHAFT_EPS] = params.shaft_speed_eps
    P[P_FILM_GEOM] = annulus_factor(params.R_o, params.R_i)
    P[P_POLAR] = params.R_o**4 - params.R_i**4
    P[P_MOMENT] = 2.0 * math.pi / 3.0 * (params.R_o**3 - params.R_i**3)
    P[P_R_M] = params.mean_radius
    P[P_STOP_SMOOTH] = params.piston_stop_smoothing
    P[P_SPRING_SMOOTH] = params.wave_spring_smoothing
    P[P_FRICTION + 0] = FRICTION_LAWS[params.friction_law]
    P[P_FRICTION + 1] = params.friction_constant
    P[P_FRICTION + 2] = params.friction_static
    P[P_FRICTION + 3] = params.friction_dynamic
    P[P_FRICTION + 4] = params.stribeck_velocity
    P[P_FRICTION + 5] = params.friction_scale
    return P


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


def make_inputs(p_control: float, omega_in: float, T_oil: float, omega_out_ext: float = 0.0,
                external_shaft: bool = False, p_slope: float = 0.0, t_ref: float = 0.0,
                T_load: float = 0.0, shaft_mode: ShaftMode | None = None) -> np.ndarray:
    """The input array held over an integrator call (SI units).

    ``shaft_mode`` (:class:`~wetclutch_core.interface.ShaftMode`) defaults to ``OWN``, or to
    ``IMPOSED_SPEED`` when ``external_shaft`` is true (the older spelling of that mode).
    Inputs the mode does not use are stored as 0.
    """
    mode = resolve_shaft_mode(shaft_mode, external_shaft)
    U = np.zeros(N_INPUTS)
    U[U_P0] = p_control
    U[U_P_SLOPE] = p_slope
    U[U_T_REF] = t_ref
    U[U_OMEGA_IN] = omega_in
    U[U_T_OIL] = T_oil
    if mode == ShaftMode.IMPOSED_SPEED:
        U[U_OMEGA_OUT_EXT] = omega_out_ext
    if mode == ShaftMode.LOAD_TORQUE:
        U[U_T_LOAD] = T_load
    U[U_SHAFT_MODE] = float(mode)
    return U


def resolve_shaft_mode(shaft_mode: ShaftMode | int | None, external_shaft: bool) -> ShaftMode:
    """The shaft mode from the new ``shaft_mode`` or the older ``external_shaft`` flag."""
    if shaft_mode is None:
        return ShaftMode.IMPOSED_SPEED if external_shaft else ShaftMode.OWN
    mode = ShaftMode(shaft_mode)
    if external_shaft and mode != ShaftMode.IMPOSED_SPEED:
        raise ValueError(f"external_shaft = true contradicts shaft_mode = {mode.name}")
    return mode


# ---------------------------------------------------------------------------------------
# Compiled kernels
# ---------------------------------------------------------------------------------------
@njit(cache=True)
def control_pressure(t, U):
    """p(t) = max(0, p0 + slope (t - t_ref)) and its time derivative."""
    p = U[U_P0] + U[U_P_SLOPE] * (t - U[U_T_REF])
    if p <= 0.0:
        return 0.0, 0.0
    return p, U[U_P_SLOPE]


@njit(cache=True)
def element_mass(i, P):
    """m_p for the piston, m_s for odd (steel), m_f for even (friction) elements."""
    if i == 0:
        return P[P_M_P]
    if i % 2 == 1:
        return P[P_M_S]
    return P[P_M_F]


@njit(cache=True)
def gap_terms(g, y, n, eta, T_oil, dw, sgn_dw, dsgn_dw, P, want_slopes):
    """Everything gap g contributes (MODEL.md 3-5); derivatives only if ``want_slopes``.

    Returns (h, hdot, F, dF/dh, dF/dhdot, T_c, T_v, dT/dh, dT/d(dw), s, P_asp) where F is the
    gap force (asperity + film, positive pushes the two elements apart), T = T_c + T_v the torque
    it transmits (0 for gap 0), s = A_red C the asperity load share, P_asp = A_red C p_c.
    """
    ne = n + 1
    x_next = y[g + 1] if g < n else 0.0
    v_next = y[ne + g + 1] if g < n else 0.0
    h = P[P_H_O] + x_next - y[g]
    hdot = v_next - y[ne + g]
    P_asp, dP_asp, s, ds = asperity_pressure(h, P[P_SIGMA], P[P_PC_COEF], P[P_C_COEF],
                                             P[P_A_RED])
    permeability = P[P_PERM] if g >= 1 else 0.0  # gap 0: steel on steel, no lining (MODEL.md 3)
    c, dc = squeeze_damping(h, s, ds, eta, P[P_SIGMA], permeability, P[P_FILM_GEOM],
                            P[P_PHI_H_MIN], P[P_FILM_FLOOR])
    F = P_asp * P[P_A_N] - c * hdot
    dF_dh = dP_asp * P[P_A_N] - dc * hdot
    dF_dhdot = -c
    if g == 0:
        return h, hdot, F, dF_dh, dF_dhdot, 0.0, 0.0, 0.0, 0.0, s, P_asp
    v_slide = abs(dw) * P[P_R_M]
    if want_slopes:
        f, f_v, f_p = friction_coefficient_slopes(P[P_FRICTION:], T_oil, v_slide, P_asp)
    else:
        f, f_v, f_p = friction_coefficient(P[P_FRICTION:], T_oil, v_slide, P_asp), 0.0, 0.0
    moment = P[P_MOMENT]
    T_c = asperity_friction_torque(P_asp, f, sgn_dw, moment)
    k_v, dk_v = shear_torque_coefficient(h, s, ds, eta, P[P_SHEAR], P[P_POLAR],
                                         P[P_TORQUE_FLOOR])
    T_v = k_v * dw
    dT_dh = moment * sgn_dw * dP_asp * (f + P_asp * f_p) + dk_v * dw
    sign_dw = 1.0 if dw >= 0.0 else -1.0
    dT_ddw = P_asp * moment * (f * dsgn_dw + sgn_dw * f_v * P[P_R_M] * sign_dw) + k_v
    return h, hdot, F, dF_dh, dF_dhdot, T_c, T_v, dT_dh, dT_ddw, s, P_asp


@njit(cache=True)
def evaluate(t, y, U, P, dydt, want_jacobian, Jvx, Jvv, Jvw, Jwx, ws):
    """Right-hand side dy/dt (MODEL.md 2, 5; paper Eqs. 2, 17) and, optionally, the Jacobian.

    ``ws`` is a work array of at least 4 (n+1) floats.  Returns (J_ww, df_v0/dt) where the second
    is the explicit time dependence of the piston's acceleration through the pressure ramp.
    """
    n = int(P[P_N])
    ne = n + 1
    p, dp_dt = control_pressure(t, U)
    w1 = U[U_OMEGA_IN]
    T_oil = U[U_T_OIL]
    shaft_mode = int(U[U_SHAFT_MODE])
    w2 = U[U_OMEGA_OUT_EXT] if shaft_mode == SHAFT_IMPOSED_SPEED else y[2 * ne]
    dw = w1 - w2
    sgn_dw, dsgn_dw = smooth_sign(dw, P[P_SLIP_EPS])
    # Roelands at the control pressure: the film pressure level (MODEL.md 6) [assumed].
    eta = roelands_viscosity(T_oil, p, P[P_ETA_0], P[P_T_0])

    force = ws[0:ne]       # net axial force on each element
    torque = ws[ne:2 * ne]  # torque transmitted by gap g (0 for gap 0)
    dT_dh = ws[2 * ne:3 * ne]
    dT_ddw = ws[3 * ne:4 * ne]
    for i in range(ne):
        force[i] = 0.0
    if want_jacobian:
        Jvx[:, :] = 0.0
        Jvv[:, :] = 0.0
        Jvw[:] = 0.0
        Jwx[:] = 0.0

    T_c_total = 0.0
    T_v_total = 0.0
    for g in range(ne):
        (_, _, F, dF_dh, dF_dhdot, T_c, T_v, dTh, dTw, _, _) = gap_terms(
            g, y, n, eta, T_oil, dw, sgn_dw, dsgn_dw, P, want_jacobian)
        # gap g pushes element g back and element g+1 forward (MODEL.md 2)
        force[g] -= F
        if g < n:
            force[g + 1] += F
        torque[g] = T_c + T_v
        dT_dh[g] = dTh
        dT_ddw[g] = dTw
        T_c_total += T_c
        T_v_total += T_v
        if want_jacobian:
            # dh_g/dx_g = -1, dh_g/dx_{g+1} = +1; same for hdot and v
            mg = element_mass(g, P)
            Jvx[g, g] += dF_dh / mg
            Jvv[g, g] += dF_dhdot / mg
            if g < n:
                mg1 = element_mass(g + 1, P)
                Jvx[g, g + 1] -= dF_dh / mg
                Jvv[g, g + 1] -= dF_dhdot / mg
                Jvx[g + 1, g] -= dF_dh / mg1
                Jvv[g + 1, g] -= dF_dhdot / mg1
                Jvx[g + 1, g + 1] += dF_dh / mg1
                Jvv[g + 1, g + 1] += dF_dhdot / mg1

    # piston: pressure, return spring, stop, damping (MODEL.md 2)
    x0 = y[0]
    v0 = y[ne]
    F_rs, dF_rs = return_spring_force(x0, P[P_K_R], P[P_PRELOAD])
    F_stop, dstop_dx, dstop_dv = piston_stop_force(x0, v0, P[P_STOP_K], P[P_STOP_C],
                                                   P[P_STOP_SMOOTH])
    force[0] += p * P[P_A_P] + F_rs + F_stop - P[P_C_S] * v0
    if want_jacobian:
        Jvx[0, 0] += (dF_rs + dstop_dx) / P[P_M_P]
        Jvv[0, 0] += (dstop_dv - P[P_C_S]) / P[P_M_P]

    # wave springs between consecutive steel plates and from the last one to the end plate
    for a in range(1, ne, 2):
        b = a + 2
        x_b = y[b] if b <= n else 0.0
        F_ws, dF_ws = wave_spring_force(y[a] - x_b, P[P_K_S], P[P_SPRING_SMOOTH])
        force[a] -= F_ws + P[P_C_S] * y[ne + a]
        if b <= n:
            force[b] += F_ws
        if want_jacobian:
            ma = P[P_M_S]
            Jvx[a, a] -= dF_ws / ma
            Jvv[a, a] -= P[P_C_S] / ma
            if b <= n:
                Jvx[a, b] += dF_ws / ma
                Jvx[b, a] += dF_ws / ma
                Jvx[b, b] -= dF_ws / ma

    # spline friction on every plate (MODEL.md 2, Eqs. 5-6)
    for i in range(1, ne):
        tau = torque[i] + (torque[i - 1] if i >= 2 else 0.0)
        radius = P[P_R_S] if i % 2 == 1 else P[P_R_F]
        S, dS_dv, dS_dtau = spline_friction(y[ne + i], tau, P[P_MU_S], radius,
                                            P[P_COS_ALPHA], P[P_V_EPS])
        force[i] -= S
        if want_jacobian:
            mi = element_mass(i, P)
            Jvv[i, i] -= dS_dv / mi
            dtau_dw2 = 0.0
            for g in (i - 1, i):
                if g < 1:
                    continue
                Jvx[i, g] += dS_dtau * dT_dh[g] / mi
                if g < n:
                    Jvx[i, g + 1] -= dS_dtau * dT_dh[g] / mi
                dtau_dw2 -= dT_ddw[g]
            Jvw[i] -= dS_dtau * dtau_dw2 / mi

    for i in range(ne):
        dydt[i] = y[ne + i]
        dydt[ne + i] = force[i] / element_mass(i, P)

    # output shaft (paper Eq. 17); resistance torque vanishes at standstill (MODEL.md 5);
    # in load-torque mode a driveline's torque replaces it (interface.ShaftMode)
    sgn_w2, dsgn_w2 = smooth_sign(w2, P[P_SHAFT_EPS])
    if shaft_mode == SHAFT_LOAD_TORQUE:
        T_res = U[U_T_LOAD]
        dT_res_dw2 = 0.0
    else:
        T_res = P[P_T_R] * sgn_w2
        dT_res_dw2 = P[P_T_R] * dsgn_w2
    T_total = T_c_total + T_v_total
    J_ww = 0.0
    if shaft_mode == SHAFT_IMPOSED_SPEED:
        dydt[2 * ne] = 0.0
    else:
        dydt[2 * ne] = (T_total - T_res) / P[P_I_F]
        if want_jacobian:
            acc = 0.0
            for g in range(1, ne):
                Jwx[g] -= dT_dh[g] / P[P_I_F]
                if g < n:
                    Jwx[g + 1] += dT_dh[g] / P[P_I_F]
                acc -= dT_ddw[g]
            J_ww = (acc - dT_res_dw2) / P[P_I_F]
    q = 2 * ne + 1
    dydt[q + Q_IN] = T_total * w1
    dydt[q + Q_RES] = T_res * w2
    dydt[q + Q_FRIC] = T_c_total * dw
    dydt[q + Q_VISC] = T_v_total * dw
    return J_ww, P[P_A_P] * dp_dt / P[P_M_P]


#: output columns of :func:`output_row` after the per-element blocks
SCALAR_OUTPUTS = (
    "p_control", "omega_in", "omega_out", "slip", "torque_friction", "torque_viscous", "torque",
    "clamp_force", "friction_power", "viscous_power", "U_gd", "U_gd_pairs",
    "W_in", "W_res", "E_fric", "E_visc", "energy_dissipated",
)


N_SCALAR_OUTPUTS = len(SCALAR_OUTPUTS)


def output_names(n_pairs: int) -> list[str]:
    """Column names of :func:`output_row` (scalars, then per-gap and per-pair blocks)."""
    ne = n_pairs + 1
    return (list(SCALAR_OUTPUTS) + [f"gap_{g}" for g in range(ne)]
            + [f"x_{i}" for i in range(ne)] + [f"v_{i}" for i in range(ne)]
            + [f"torque_friction_{g}" for g in range(1, ne)]
            + [f"torque_viscous_{g}" for g in range(1, ne)]
            + [f"contact_ratio_{g}" for g in range(1, ne)])


@njit(cache=True)
def output_row(t, y, U, P, out):
    """Fill ``out`` with the quantities of :func:`output_names` at (t, y) (MODEL.md 5, 7)."""
    n = int(P[P_N])
    ne = n + 1
    p, _ = control_pressure(t, U)
    w1 = U[U_OMEGA_IN]
    T_oil = U[U_T_OIL]
    w2 = U[U_OMEGA_OUT_EXT] if int(U[U_SHAFT_MODE]) == SHAFT_IMPOSED_SPEED else y[2 * ne]
    dw = w1 - w2
    sgn_dw, dsgn_dw = smooth_sign(dw, P[P_SLIP_EPS])
    eta = roelands_viscosity(T_oil, p, P[P_ETA_0], P[P_T_0])
    ns = N_SCALAR_OUTPUTS  # out[0:ns] in the order of SCALAR_OUTPUTS
    T_c_total = 0.0
    T_v_total = 0.0
    u_all = 0.0
    clamp = 0.0
    h_o = P[P_H_O]
    for g in range(ne):
        (h, _, F, _, _, T_c, T_v, _, _, s, _) = gap_terms(g, y, n, eta, T_oil, dw, sgn_dw,
                                                           dsgn_dw, P, n < 0)  # False, as a
        # runtime value: a literal would make numba compile gap_terms a second time
        out[ns + g] = h
        u_all += abs(h - h_o) / h_o
        if g >= 1:
            T_c_total += T_c
            T_v_total += T_v
            out[ns + 3 * ne + g - 1] = T_c
            out[ns + 3 * ne + n + g - 1] = T_v
            out[ns + 3 * ne + 2 * n + g - 1] = s / P[P_A_RED]
        if g == n:
            clamp = F  # axial load the fixed end plate takes from the pack
    for i in range(ne):
        out[ns + ne + i] = y[i]
        out[ns + 2 * ne + i] = y[ne + i]
    u_pairs = u_all - abs(out[ns] - h_o) / h_o
    q = 2 * ne + 1
    out[0] = p
    out[1] = w1
    out[2] = w2
    out[3] = dw
    out[4] = T_c_total
    out[5] = T_v_total
    out[6] = T_c_total + T_v_total
    out[7] = clamp
    out[8] = T_c_total * dw
    out[9] = T_v_total * dw
    out[10] = u_all / n  # paper Eq. 18 as printed: n+1 gaps over n (MODEL.md 7)
    out[11] = u_pairs / n  # the n friction pairs only
    out[12] = y[q + Q_IN]
    out[13] = y[q + Q_RES]
    out[14] = y[q + Q_FRIC]
    out[15] = y[q + Q_VISC]
    out[16] = y[q + Q_FRIC] + y[q + Q_VISC]


@njit(cache=True)
def output_table(times, states, inputs, P, out):
    """:func:`output_row` for every row; ``inputs`` holds one input array per row."""
    for k in range(times.shape[0]):
        output_row(times[k], states[k], inputs[k], P, out[k])
