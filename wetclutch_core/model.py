"""The clutch model: packed parameters, right-hand side, Jacobian (state layout: state.py).

State vector (MODEL.md 1-2, 5; declared once in ``state.py``), for n friction pairs and
elements i = 0..n::

    y = [ x_0 .. x_n | v_0 .. v_n | w2 | W_in  W_res  E_fric  E_visc  theta ]

x_i axial displacement of element i (0 = piston, odd = steel, even >= 2 = friction plate),
v_i its velocity, w2 the output shaft speed, then four energy quadratures: work taken from the
input (int T w1 dt), work of the resistance torque (int T_r sgn(w2) w2 dt), and the energy
dissipated by asperity friction and by film shear (int T_c (w1 - w2) dt, int T_v (w1 - w2) dt),
and the temperature rise theta of the pack (MODEL.md 11i; stays 0 when that sub-model is off).
theta is the one quadrature that feeds back (viscosity and friction at T_oil + theta): that
coupling is slow (seconds) and taken explicitly, it is not in the Jacobian.

Sub-models of MODEL.md 11 (each a parameter whose default reproduces sections 1-8 bit for bit,
kernels in physics/): actuator lag (11b, ``piston_pressure``), friction pressure and temperature
factors (11c, 11i), exact Greenwood-Tripp (11e), tapered-land lift and waviness spring
(11a, 11h, in ``gap_terms``), wave-spring preload (11h, ``springs_block``), pack temperature
(11i, ``temperature_rise`` and the last quadrature).

Gap g = 0..n lies between element g and g+1 (element n+1 is the fixed end plate, x = 0):
h_g = h_o + x_{g+1} - x_g (MODEL.md 1).  Gap 0 has no relative rotation and no lining.

The Jacobian is returned in the blocks the Rosenbrock solver needs (x' = v exactly, the
quadratures feed nothing back): J_vx, J_vv (banded, (n+1)^2), J_vw (column), J_wx (row), J_ww.
Its entries are analytic except the friction coefficient's slopes in sliding speed and contact
pressure, one-sided differences (``physics.friction.friction_coefficient_slopes``).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from wetclutch_core.history import contact_gap, zero_plastic_rates
from wetclutch_core.interface import (
    BLOCK_OUTPUTS,
    SCALAR_OUTPUT_NAMES,
)
from wetclutch_core.interface import output_names as interface_output_names
from wetclutch_core.packing import (  # noqa: F401  (re-exported: the kernels' layout)
    DERIVED_SLOTS,
    DIRECT_SLOTS,
    FRICTION_BLOCK,
    N_INPUTS,
    N_PACKED,
    NO_REFCOUNT,
    PACKED_SLOTS,
    SHAFT_IMPOSED_SPEED,
    SHAFT_LOAD_TORQUE,
    SHAFT_OWN,
    U_OMEGA_IN,
    U_OMEGA_OUT_EXT,
    U_P0,
    U_P_LAG0,
    U_P_SLOPE,
    U_SHAFT_MODE,
    U_T_LAG,
    U_T_LOAD,
    U_T_OIL,
    U_T_REF,
    Slot,
    initial_state,
    make_inputs,
    pack_parameters,
)
from wetclutch_core.physics.actuator import (
    fill_force,
    fill_resistance_at,
    fill_resistance_slope,
    fill_share,
    lagged_pressure,
    line_viscosity_factor,
)
from wetclutch_core.physics.contact import (
    asperity_pressure,
)
from wetclutch_core.physics.contact_exact import asperity_pressure_blend
from wetclutch_core.physics.film import (
    shear_torque_coefficient,
    squeeze_damping,
)
from wetclutch_core.physics.friction import (
    asperity_friction_torque,
    friction_coefficient,
    friction_coefficient_slopes,
)
from wetclutch_core.physics.friction_shape import pressure_factor
from wetclutch_core.physics.lift import lift_force
from wetclutch_core.physics.separation import waviness_spring_force
from wetclutch_core.physics.smooth import smooth_sign
from wetclutch_core.physics.spline import (
    STUCK,
    karnopp_factor,
    karnopp_force,
    spline_friction,
)
from wetclutch_core.physics.springs import (
    piston_stop_force,
    return_spring_force,
    wave_spring_force,
)
from wetclutch_core.physics.thermal import heating_rate, temperature_factor
from wetclutch_core.physics.viscosity import roelands_viscosity
from wetclutch_core.state import (  # noqa: F401  (StateLayout: re-exported)
    Q_FRIC,
    Q_HEAT,
    Q_IN,
    Q_RES,
    Q_VISC,
    QUADRATURE_OUTPUTS,
    StateLayout,
    gap_width,
    omega_out_index,
    quadrature_index,
    velocity_index,
)


# ---------------------------------------------------------------------------------------
# Compiled kernels.  The per-block helpers take arrays they neither allocate nor keep, and are
# compiled without numba's reference counting (NO_REFCOUNT): the incref/decref pairs around
# each call cost 10-15 % of a step at n = 4 (measured with bench/bench_core.py).
# ---------------------------------------------------------------------------------------
@njit(cache=True)
def control_pressure(t, U):
    """p(t) = max(0, p0 + slope (t - t_ref)) and its time derivative."""
    p = U[U_P0] + U[U_P_SLOPE] * (t - U[U_T_REF])
    if p <= 0.0:
        return 0.0, 0.0
    return p, U[U_P_SLOPE]


@njit(cache=True)
def piston_pressure(t, U, P):
    """The pressure acting on the piston and its time derivative (MODEL.md 2, 11b).

    Without the actuator lag (tau_p = 0) it is the control pressure itself.
    """
    if P[Slot.pressure_lag] <= 0.0:
        return control_pressure(t, U)
    # a laminar feed line: tau_p at the oil temperature (physics/actuator.py)
    tau = P[Slot.pressure_lag] * line_viscosity_factor(
        U[U_T_OIL], P[Slot.eta_0], P[Slot.T_0], P[Slot.pressure_lag_viscosity_exponent])
    return lagged_pressure(t, U[U_P0], U[U_P_SLOPE], U[U_T_REF], U[U_P_LAG0], U[U_T_LAG], tau)


def piston_pressure_at(t: float, U: np.ndarray, P: np.ndarray) -> float:
    """The piston pressure at ``t`` under the inputs ``U`` (to carry the actuator lag of
    MODEL.md 11b from one integrator call to the next)."""
    return float(piston_pressure(t, U, P)[0])


@njit(cache=True)
def temperature_rise(y, ne, P):
    """theta, the pack's temperature rise (MODEL.md 11i); exactly 0 when the sub-model is off."""
    if P[Slot.thermal_capacity] <= 0.0:
        return 0.0
    return y[quadrature_index(ne) + Q_HEAT]


@njit(cache=True)
def element_mass(i, P):
    """m_p for the piston, m_s for odd (steel), m_f for even (friction) elements."""
    if i == 0:
        return P[Slot.m_p]
    if i % 2 == 1:
        return P[Slot.m_s]
    return P[Slot.m_f]


@njit(cache=True, **NO_REFCOUNT)
def prologue(t, y, U, P):
    """What every kernel evaluation starts from (shared by :func:`evaluate`, :func:`output_row`).

    Returns (n, p, dp/dt, w1, w2, dw, sgn(dw), dsgn/d(dw), eta, shaft mode, T_film): the piston
    pressure (the control pressure, or its lag, MODEL.md 11b), the speeds (w2 imposed or the
    state, interface.ShaftMode), the regularised slip sign (MODEL.md 5), Roelands' viscosity at
    the piston pressure, the film pressure level (MODEL.md 6) [assumed], and the film
    temperature T_oil + theta (MODEL.md 11i; T_oil when off).
    """
    n = int(P[Slot.n_pairs])
    p, dp_dt = piston_pressure(t, U, P)
    w1 = U[U_OMEGA_IN]
    shaft_mode = int(U[U_SHAFT_MODE])
    w2 = U[U_OMEGA_OUT_EXT] if shaft_mode == SHAFT_IMPOSED_SPEED else y[omega_out_index(n + 1)]
    dw = w1 - w2
    sgn_dw, dsgn_dw = smooth_sign(dw, P[Slot.slip_eps])
    T_film = U[U_T_OIL] + temperature_rise(y, n + 1, P)
    eta = roelands_viscosity(T_film, p, P[Slot.eta_0], P[Slot.T_0])
    return n, p, dp_dt, w1, w2, dw, sgn_dw, dsgn_dw, eta, shaft_mode, T_film


#: what gap g contributes (:func:`gap_terms`): its gap h and dh/dt; the gap force F (asperity +
#: film [+ lift, waviness spring: MODEL.md 11a, 11h], positive pushes the two elements apart)
#: and its slopes in h, dh/dt and the slip dw; the friction capacity C = A_red C p_c f M of the
#: pair (the asperity torque at sgn(dw) = 1; T_c = sigma C, sigma from :func:`slip_share`) and
#: its slopes in h and dw (through f(|dw| r_m)); the viscous torque T_v = k_v dw, its slope in
#: h and k_v; s = A_red C the asperity load share and P_asp = A_red C p_c (numba compiles it as
#: a named tuple of floats)
GapTerms = namedtuple("GapTerms", ("h", "hdot", "F", "dF_dh", "dF_dhdot", "C", "dC_dh",
                                   "dC_ddw", "T_v", "dTv_dh", "k_v", "s", "P_asp", "dF_ddw"))


@njit(cache=True)
def gap_terms(g, y, n, eta, T_oil, dw, sgn_dw, dsgn_dw, P, want_slopes):
    """Everything gap g contributes (MODEL.md 3-5) as :data:`GapTerms`; the slopes only if
    ``want_slopes``.  ``sgn_dw``, ``dsgn_dw`` smooth |dw| = dw sgn(dw) in the lift (11a)."""
    ne = n + 1
    iv = velocity_index(ne)
    v_next = y[iv + g + 1] if g < n else 0.0
    h = gap_width(g, y, n, P[Slot.h_o])
    hdot = v_next - y[iv + g]
    h_c, dhc_dh = contact_gap(g, h, y, ne, P)  # MODEL.md 11l: the asperities' plastic set
    if P[Slot.contact_exact_weight] == 0.0:
        P_asp, dP_asp, s, ds = asperity_pressure(h_c, P[Slot.sigma],
                                                 P[Slot.contact_pressure_coefficient],
                                                 P[Slot.contact_ratio_coefficient],
                                                 P[Slot.A_red])
    else:  # MODEL.md 11e: exact Greenwood-Tripp F_5/2
        P_asp, dP_asp, s, ds = asperity_pressure_blend(h_c, P[Slot.sigma],
                                                       P[Slot.contact_pressure_coefficient],
                                                       P[Slot.contact_ratio_coefficient],
                                                       P[Slot.A_red],
                                                       P[Slot.contact_exact_weight])
    if dhc_dh != 1.0:
        dP_asp *= dhc_dh
        ds *= dhc_dh
    # gap 0: steel on steel, no lining (MODEL.md 3)
    permeability = P[Slot.permeability_term] if g >= 1 else 0.0
    c, dc = squeeze_damping(h, s, ds, eta, P[Slot.sigma], permeability, P[Slot.annulus_factor],
                            P[Slot.phi_r_H_min], P[Slot.film_gap_floor])
    F = P_asp * P[Slot.friction_area] - c * hdot
    dF_dh = dP_asp * P[Slot.friction_area] - dc * hdot
    dF_dhdot = -c
    if g == 0:
        return GapTerms(h, hdot, F, dF_dh, dF_dhdot, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, s, P_asp,
                        0.0)
    r_m = P[Slot.mean_radius]
    # MODEL.md 11a: hydrodynamic lift, |v| smoothed as dw sgn(dw); 11h: waviness spring
    speed = dw * sgn_dw * r_m
    F_h, dFh_dh, dFh_dspeed = lift_force(h, s, ds, eta, speed, P[Slot.lift_coefficient],
                                         P[Slot.lift_taper_depth], P[Slot.film_gap_floor])
    F_w, dFw_dh = waviness_spring_force(h, P[Slot.waviness_stiffness],
                                        P[Slot.waviness_free_height],
                                        P[Slot.wave_spring_smoothing])
    F += F_h + F_w
    dF_dh += dFh_dh + dFw_dh
    dF_ddw = dFh_dspeed * (sgn_dw + dw * dsgn_dw) * r_m
    v_slide = abs(dw) * r_m
    coefficients = P[Slot.friction_coefficients:]
    if want_slopes:
        f, f_v, f_p = friction_coefficient_slopes(coefficients, T_oil, v_slide, P_asp)
    else:
        f, f_v, f_p = friction_coefficient(coefficients, T_oil, v_slide, P_asp), 0.0, 0.0
    if P[Slot.friction_temperature_coefficient] != 0.0:  # MODEL.md 11c, 11i
        g_t = temperature_factor(temperature_rise(y, ne, P),
                                 P[Slot.friction_temperature_coefficient])
        f *= g_t
        f_v *= g_t
        f_p *= g_t
    if P[Slot.friction_pressure_exponent] != 0.0:  # MODEL.md 11c: pressure factor on any law
        g_p, dg_p = pressure_factor(P_asp, P[Slot.friction_pressure_exponent],
                                    P[Slot.friction_pressure_reference],
                                    P[Slot.friction_pressure_sharpness])
        f_p = f_p * g_p + f * dg_p
        f *= g_p
        f_v *= g_p
    moment = P[Slot.moment_factor]
    C = asperity_friction_torque(P_asp, f, 1.0, moment)
    k_v, dk_v = shear_torque_coefficient(h, s, ds, eta, P[Slot.shear_flow_factor],
                                         P[Slot.polar_factor], P[Slot.torque_gap_floor])
    T_v = k_v * dw
    dC_dh = moment * dP_asp * (f + P_asp * f_p)
    sign_dw = 1.0 if dw >= 0.0 else -1.0
    dC_ddw = P_asp * moment * f_v * r_m * sign_dw
    return GapTerms(h, hdot, F, dF_dh, dF_dhdot, C, dC_dh, dC_ddw, T_v, dk_v * dw, k_v, s,
                    P_asp, dF_ddw)


@njit(cache=True)
def slip_share(dw, capacity, T_hold, P):
    """sigma of T_c = sigma C, the share of the pack's friction capacity C = sum_g C_g that the
    slip's sgn(dw) applies (MODEL.md 5, 11k), and dsigma/d(dw).

    ``stick_friction`` = 1: Karnopp's stick band of width ``slip_eps``
    (physics/spline.py: karnopp_factor): while |dw| < slip_eps and the torque that holds the
    lock, ``T_hold`` = T_res - sum T_v (w2' = 0), is within the capacity, the clutch is locked
    and the residual slip decays; 0: tanh(dw / slip_eps).
    """
    if P[Slot.stick_friction] != 0.0:
        return karnopp_factor(dw, T_hold, capacity, P[Slot.slip_eps])
    return smooth_sign(dw, P[Slot.slip_eps])


#: rows of the work array of :func:`evaluate` (each n + 1 long, indexed by element or gap):
#: the net axial force on each element, the torque T_g = sigma C_g + T_v,g each gap transmits
#: (0 for gap 0) and its slopes in h_g and dw, then what :func:`gap_terms` gives per gap: the
#: capacity C_g and its slopes, T_v,g, its h-slope and k_v
(W_FORCE, W_TORQUE, W_DT_DH, W_DT_DDW, W_C, W_DC_DH, W_DC_DDW, W_TV, W_DTV_DH,
 W_KV) = range(10)
WORKSPACE_ROWS = 10


@njit(cache=True, **NO_REFCOUNT)
def gaps_block(y, n, eta, T_oil, dw, sgn_dw, dsgn_dw, P, ws, want_jacobian, Jvx, Jvv, Jvw):
    """Film and asperity forces of every gap on its two elements, each pair's friction
    capacity and viscous torque (MODEL.md 2-5) into the rows of ``ws``.  Returns (sum C,
    sum T_v)."""
    ne = n + 1
    force = ws[W_FORCE * ne:(W_FORCE + 1) * ne]
    C_total = 0.0
    T_v_total = 0.0
    for g in range(ne):
        gt = gap_terms(g, y, n, eta, T_oil, dw, sgn_dw, dsgn_dw, P, want_jacobian)
        F, dF_dh, dF_dhdot, dF_ddw = gt.F, gt.dF_dh, gt.dF_dhdot, gt.dF_ddw
        # gap g pushes element g back and element g+1 forward (MODEL.md 2)
        force[g] -= F
        if g < n:
            force[g + 1] += F
        ws[W_C * ne + g] = gt.C
        ws[W_DC_DH * ne + g] = gt.dC_dh
        ws[W_DC_DDW * ne + g] = gt.dC_ddw
        ws[W_TV * ne + g] = gt.T_v
        ws[W_DTV_DH * ne + g] = gt.dTv_dh
        ws[W_KV * ne + g] = gt.k_v
        C_total += gt.C
        T_v_total += gt.T_v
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
            if dF_ddw != 0.0:  # lift (MODEL.md 11a): dw = w1 - w2
                Jvw[g] += dF_ddw / mg
                if g < n:
                    Jvw[g + 1] -= dF_ddw / element_mass(g + 1, P)
    return C_total, T_v_total


@njit(cache=True, **NO_REFCOUNT)
def torque_block(n, sigma, dsigma, ws):
    """T_g = sigma C_g + T_v,g for every gap and its slopes in h_g and dw (MODEL.md 5, 11k:
    ``sigma`` from :func:`slip_share`).  Returns sum_g sigma C_g, the friction torque."""
    ne = n + 1
    T_c_total = 0.0
    for g in range(ne):
        C = ws[W_C * ne + g]
        T_c = sigma * C
        T_c_total += T_c
        ws[W_TORQUE * ne + g] = T_c + ws[W_TV * ne + g]
        ws[W_DT_DH * ne + g] = sigma * ws[W_DC_DH * ne + g] + ws[W_DTV_DH * ne + g]
        ws[W_DT_DDW * ne + g] = (sigma * ws[W_DC_DDW * ne + g] + C * dsigma
                                 + ws[W_KV * ne + g])
    return T_c_total


@njit(cache=True, **NO_REFCOUNT)
def piston_block(y, n, p, dp_dt, T_oil, P, force, want_jacobian, Jvx, Jvv):
    """Pressure, return spring, stop, damping and fill resistance on the piston (MODEL.md 2,
    11b; the resistances at the oil temperature ``T_oil``, physics/actuator.py).  Returns the
    explicit time derivative of the piston force (through p(t): the pressure itself and a
    pressure-dependent feed resistance) for the Rosenbrock stages."""
    x0 = y[0]
    v0 = y[velocity_index(n + 1)]
    F_rs, dF_rs = return_spring_force(x0, P[Slot.k_r], P[Slot.return_spring_preload])
    F_stop, dstop_dx, dstop_dv = piston_stop_force(x0, v0, P[Slot.piston_stop_stiffness],
                                                   P[Slot.piston_stop_damping],
                                                   P[Slot.piston_stop_smoothing])
    # feed / drain resistance of the piston chamber (MODEL.md 11b fill stroke; 0 = off)
    A2 = P[Slot.A_p] * P[Slot.A_p]
    R_fill = fill_resistance_at(p, P[Slot.fill_resistance], P[Slot.fill_pressure_exponent])
    R_fill *= line_viscosity_factor(T_oil, P[Slot.eta_0], P[Slot.T_0],
                                    P[Slot.fill_viscosity_exponent])
    R_drain = P[Slot.drain_resistance] * line_viscosity_factor(
        T_oil, P[Slot.eta_0], P[Slot.T_0], P[Slot.drain_viscosity_exponent])
    F_fill, dfill_dv = fill_force(v0, R_fill * A2, R_drain * A2,
                                  P[Slot.fill_velocity_smoothing])
    force[0] += p * P[Slot.A_p] + F_rs + F_stop - P[Slot.c_s] * v0 + F_fill
    if want_jacobian:
        Jvx[0, 0] += (dF_rs + dstop_dx) / P[Slot.m_p]
        Jvv[0, 0] += (dstop_dv - P[Slot.c_s] + dfill_dv) / P[Slot.m_p]
    # dF/dt = A_p dp/dt - v s(v) A_p^2 dR_f/dp dp/dt (the second only for k > 0)
    dR_dp = fill_resistance_slope(p, R_fill, P[Slot.fill_pressure_exponent])
    dF_dt = P[Slot.A_p] * dp_dt
    if dR_dp != 0.0:
        dF_dt -= v0 * fill_share(v0, P[Slot.fill_velocity_smoothing]) * A2 * dR_dp * dp_dt
    return dF_dt


@njit(cache=True, **NO_REFCOUNT)
def springs_block(y, n, P, force, want_jacobian, Jvx, Jvv):
    """Wave springs between consecutive steel plates and from the last one to the end plate,
    with the steel plates' damping (MODEL.md 2, Eqs. 3-4)."""
    ne = n + 1
    for a in range(1, ne, 2):
        b = a + 2
        x_b = y[b] if b <= n else 0.0
        # the installed preload is a compression offset (MODEL.md 11h; 0 when off)
        F_ws, dF_ws = wave_spring_force(y[a] - x_b + P[Slot.wave_spring_preload_length],
                                        P[Slot.k_s], P[Slot.wave_spring_smoothing])
        force[a] -= F_ws + P[Slot.c_s] * y[velocity_index(ne) + a]
        if b <= n:
            force[b] += F_ws
        if want_jacobian:
            ma = P[Slot.m_s]
            Jvx[a, a] -= dF_ws / ma
            Jvv[a, a] -= P[Slot.c_s] / ma
            if b <= n:
                Jvx[a, b] += dF_ws / ma
                Jvx[b, a] += dF_ws / ma
                Jvx[b, b] -= dF_ws / ma


@njit(cache=True, **NO_REFCOUNT)
def splines_block(y, n, P, ws, sigma, dsigma, want_jacobian, Jvx, Jvv, Jvw):
    """Spline friction on every plate from the torque it passes on (MODEL.md 2, Eqs. 5-6).

    The spline load of plate i is the load of its two faces, T_g = sigma C_g + lambda T_v,g
    (lambda = ``spline_load_viscous``: 1 the whole torque, 0 the friction torque alone,
    MODEL.md 11j); its capacity F_s = mu_s |T| / (R cos alpha).  With ``stick_friction`` the
    plate follows Karnopp's stick band (physics/spline.py: karnopp_force): a held plate's net
    force is -F_s v / v_b; otherwise sgn(v) is tanh(v / v_eps).
    """
    ne = n + 1
    force = ws[W_FORCE * ne:(W_FORCE + 1) * ne]
    lam = P[Slot.spline_load_viscous]
    band = P[Slot.spline_velocity_eps]
    karnopp = P[Slot.stick_friction] != 0.0
    iv = velocity_index(ne)
    for i in range(1, ne):
        tau = 0.0
        for g in (i - 1, i):
            if g >= 1:
                tau += sigma * ws[W_C * ne + g] + lam * ws[W_TV * ne + g]
        radius = P[Slot.R_s] if i % 2 == 1 else P[Slot.R_f]
        scale = P[Slot.mu_s] / (radius * P[Slot.cos_alpha])
        v = y[iv + i]
        mi = element_mass(i, P)
        if karnopp:
            capacity = scale * abs(tau)
            _, mode, share = karnopp_force(v, force[i], capacity, band)
            dS_dv = 0.0
            if mode == STUCK:  # the net force is -F_s v / v_b: nothing else acts
                force[i] = 0.0
                # the row keeps the film and spring terms: the held plate's stiffness is
                # overestimated, which keeps the linearly implicit stages stable across a
                # stick/slip switch inside the step (zeroing the row: 3x the rejected steps)
                if want_jacobian:
                    Jvv[i, i] -= capacity / (band * mi)
            force[i] -= share * capacity
            dS_dtau = share * scale * math.copysign(1.0, tau)
        else:
            S, dS_dv, dS_dtau = spline_friction(v, tau, P[Slot.mu_s], radius, P[Slot.cos_alpha],
                                                band)
            force[i] -= S
        if want_jacobian:
            Jvv[i, i] -= dS_dv / mi
            dtau_dw2 = 0.0
            for g in (i - 1, i):
                if g < 1:
                    continue
                dload_dh = sigma * ws[W_DC_DH * ne + g] + lam * ws[W_DTV_DH * ne + g]
                Jvx[i, g] += dS_dtau * dload_dh / mi
                if g < n:
                    Jvx[i, g + 1] -= dS_dtau * dload_dh / mi
                dtau_dw2 -= (sigma * ws[W_DC_DDW * ne + g] + ws[W_C * ne + g] * dsigma
                             + lam * ws[W_KV * ne + g])
            Jvw[i] -= dS_dtau * dtau_dw2 / mi


@njit(cache=True)
def resisting_torque(U, P, w2, shaft_mode):
    """The torque resisting the output shaft and its slope in w2 (MODEL.md 5): T_r sgn(w2),
    sgn ~ tanh(w2 / shaft_speed_eps), vanishing at standstill; the load torque T_load in
    load-torque mode (interface.ShaftMode)."""
    if shaft_mode == SHAFT_LOAD_TORQUE:
        return U[U_T_LOAD], 0.0
    sgn_w2, dsgn_w2 = smooth_sign(w2, P[Slot.shaft_speed_eps])
    return P[Slot.T_r] * sgn_w2, P[Slot.T_r] * dsgn_w2


@njit(cache=True)
def holding_torque(T_res, T_v_total, shaft_mode):
    """The friction torque that holds the lock (w2' = 0 in paper Eq. 17): T_res - sum T_v; 0
    when the output speed is imposed (no shaft equation: the slip is given)."""
    if shaft_mode == SHAFT_IMPOSED_SPEED:
        return 0.0
    return T_res - T_v_total


@njit(cache=True, **NO_REFCOUNT)
def shaft_block(n, P, T_total, T_res, dT_res_dw2, ws, shaft_mode, dydt, want_jacobian, Jwx):
    """Output shaft (paper Eq. 17): I_f w2' = sum T - T_res (:func:`resisting_torque`); w2 is
    not a state when imposed (interface.ShaftMode).  Returns J_ww."""
    ne = n + 1
    dT_dh = ws[W_DT_DH * ne:(W_DT_DH + 1) * ne]
    dT_ddw = ws[W_DT_DDW * ne:(W_DT_DDW + 1) * ne]
    J_ww = 0.0
    k = omega_out_index(ne)
    if shaft_mode == SHAFT_IMPOSED_SPEED:
        dydt[k] = 0.0
    else:
        dydt[k] = (T_total - T_res) / P[Slot.I_f]
        if want_jacobian:
            acc = 0.0
            for g in range(1, ne):
                Jwx[g] -= dT_dh[g] / P[Slot.I_f]
                if g < n:
                    Jwx[g + 1] += dT_dh[g] / P[Slot.I_f]
                acc -= dT_ddw[g]
            J_ww = (acc - dT_res_dw2) / P[Slot.I_f]
    return J_ww


@njit(cache=True)
def evaluate(t, y, U, P, dydt, want_jacobian, Jvx, Jvv, Jvw, Jwx, ws):
    """Right-hand side dy/dt (MODEL.md 2, 5; paper Eqs. 2, 17) and, optionally, the Jacobian.

    ``ws`` is a work array of at least :data:`WORKSPACE_ROWS` (n+1) floats.  Returns (J_ww,
    df_v0/dt) where the second is the explicit time dependence of the piston's acceleration
    through the pressure ramp.
    """
    n, p, dp_dt, w1, w2, dw, sgn_dw, dsgn_dw, eta, shaft_mode, T_film = prologue(t, y, U, P)
    ne = n + 1
    force = ws[W_FORCE * ne:(W_FORCE + 1) * ne]  # net axial force on each element
    for i in range(ne):
        force[i] = 0.0
    if want_jacobian:
        Jvx[:, :] = 0.0
        Jvv[:, :] = 0.0
        Jvw[:] = 0.0
        Jwx[:] = 0.0
    C_total, T_v_total = gaps_block(y, n, eta, T_film, dw, sgn_dw, dsgn_dw, P, ws,
                                    want_jacobian, Jvx, Jvv, Jvw)
    T_res, dT_res_dw2 = resisting_torque(U, P, w2, shaft_mode)
    sigma, dsigma = slip_share(dw, C_total, holding_torque(T_res, T_v_total, shaft_mode), P)
    T_c_total = torque_block(n, sigma, dsigma, ws)
    dF0_dt = piston_block(y, n, p, dp_dt, U[U_T_OIL], P, force, want_jacobian, Jvx, Jvv)
    springs_block(y, n, P, force, want_jacobian, Jvx, Jvv)
    splines_block(y, n, P, ws, sigma, dsigma, want_jacobian, Jvx, Jvv, Jvw)
    iv = velocity_index(ne)
    for i in range(ne):
        dydt[i] = y[iv + i]
        dydt[iv + i] = force[i] / element_mass(i, P)
    T_total = T_c_total + T_v_total
    J_ww = shaft_block(n, P, T_total, T_res, dT_res_dw2, ws, shaft_mode, dydt, want_jacobian,
                       Jwx)
    q = quadrature_index(ne)
    dydt[q + Q_IN] = T_total * w1
    dydt[q + Q_RES] = T_res * w2
    dydt[q + Q_FRIC] = T_c_total * dw
    dydt[q + Q_VISC] = T_v_total * dw
    dydt[q + Q_HEAT] = heating_rate((T_c_total + T_v_total) * dw, y[q + Q_HEAT],
                                    P[Slot.thermal_capacity], P[Slot.cooling_time])
    zero_plastic_rates(dydt, ne)  # MODEL.md 11l: a memory, raised between steps
    return J_ww, dF0_dt / P[Slot.m_p]


# ---------------------------------------------------------------------------------------
# Outputs: columns and offsets from interface.OUTPUTS
# ---------------------------------------------------------------------------------------
SCALAR_OUTPUTS = SCALAR_OUTPUT_NAMES
N_SCALAR_OUTPUTS = len(SCALAR_OUTPUTS)
(O_P_CONTROL, O_OMEGA_IN, O_OMEGA_OUT, O_SLIP, O_TORQUE_FRICTION, O_TORQUE_VISCOUS, O_TORQUE,
 O_CLAMP_FORCE, O_FRICTION_POWER, O_VISCOUS_POWER, O_U_GD, O_U_GD_PAIRS,
 O_ENERGY_DISSIPATED) = (SCALAR_OUTPUTS.index(name) for name in (
     "p_control", "omega_in", "omega_out", "slip", "torque_friction", "torque_viscous", "torque",
     "clamp_force", "friction_power", "viscous_power", "U_gd", "U_gd_pairs",
     "energy_dissipated"))  # the quadratures' outputs: state.QUADRATURE_OUTPUTS
#: the per-index blocks after the scalars, in table order, and their kind (0: gaps and
#: elements 0..n, 1: pairs 1..n)
BLOCK_KINDS = tuple(0 if o.block in ("gap", "element") else 1 for o in BLOCK_OUTPUTS)
(B_GAP, B_X, B_V, B_TORQUE_FRICTION, B_TORQUE_VISCOUS, B_CONTACT_RATIO) = (
    [o.name for o in BLOCK_OUTPUTS].index(name) for name in (
        "gap", "x", "v", "torque_friction", "torque_viscous", "contact_ratio"))


def output_names(n_pairs: int) -> list[str]:
    """Column names of :func:`output_row` (``interface.OUTPUTS``: scalars, then the blocks)."""
    return interface_output_names(n_pairs)


@njit(cache=True, **NO_REFCOUNT)
def block_start(block, n):
    """Offset in the output row of the first value of block ``block`` (B_*) for n pairs."""
    start = N_SCALAR_OUTPUTS
    for b in range(block):
        start += n + 1 if BLOCK_KINDS[b] == 0 else n
    return start


@njit(cache=True)
def output_row(t, y, U, P, out):
    """Fill ``out`` with the quantities of :func:`output_names` at (t, y) (MODEL.md 5, 7)."""
    # want_damping False as a runtime value (n < 0): a literal would make numba compile
    # output_row_damping (and gap_terms) a second time
    output_row_damping(t, y, U, P, out, P[Slot.n_pairs] < 0.0)


@njit(cache=True)
def output_row_damping(t, y, U, P, out, want_damping):
    """:func:`output_row`, and, if ``want_damping``, return the pack's slip damping
    D = -I_f dw2'/dw2 = sum_g dT_g/d(dw) with the load torque held (the shaft equation of
    :func:`shaft_block` in load-torque form: only T_c + T_v depend on w2), at the output speed
    w2 of the held shaft mode; 0.0 otherwise.  D is the hub model's ``hub_damping``
    (docs/COSIMULATION.md, "Coupling"): one pass over the gaps gives both, where a Jacobian
    evaluation (:func:`evaluate`) would also build every axial block."""
    n, _, _, w1, w2, dw, sgn_dw, dsgn_dw, eta, shaft_mode, T_film = prologue(t, y, U, P)
    p, _ = control_pressure(t, U)  # the output is the control pressure (MODEL.md 8)
    ne = n + 1
    o_gap = block_start(B_GAP, n)
    o_x = block_start(B_X, n)
    o_v = block_start(B_V, n)
    o_tf = block_start(B_TORQUE_FRICTION, n) - 1  # pair blocks are indexed by g = 1..n
    o_tv = block_start(B_TORQUE_VISCOUS, n) - 1
    o_cr = block_start(B_CONTACT_RATIO, n) - 1
    C_total = 0.0
    T_v_total = 0.0
    u_all = 0.0
    clamp = 0.0
    h_o = P[Slot.h_o]
    # the gaps' C, dC/d(dw) and k_v, for the damping (summed as shaft_block sums them)
    slopes = np.empty(3 * ne) if want_damping else np.empty(0)
    for g in range(ne):
        gt = gap_terms(g, y, n, eta, T_film, dw, sgn_dw, dsgn_dw, P, want_damping)
        out[o_gap + g] = gt.h
        u_all += abs(gt.h - h_o) / h_o
        if g >= 1:
            C_total += gt.C
            T_v_total += gt.T_v
            if want_damping:
                slopes[g] = gt.C
                slopes[ne + g] = gt.dC_ddw
                slopes[2 * ne + g] = gt.k_v
            out[o_tf + g] = gt.C  # scaled by sigma below
            out[o_tv + g] = gt.T_v
            out[o_cr + g] = gt.s / P[Slot.A_red]
        if g == n:
            clamp = gt.F  # axial load the fixed end plate takes from the pack
    T_res, _ = resisting_torque(U, P, w2, shaft_mode)
    sigma, dsigma = slip_share(dw, C_total, holding_torque(T_res, T_v_total, shaft_mode), P)
    T_c_total = 0.0
    for g in range(1, ne):
        T_c = sigma * out[o_tf + g]
        out[o_tf + g] = T_c
        T_c_total += T_c
    iv = velocity_index(ne)
    for i in range(ne):
        out[o_x + i] = y[i]
        out[o_v + i] = y[iv + i]
    u_pairs = u_all - abs(out[o_gap] - h_o) / h_o
    q = quadrature_index(ne)
    out[O_P_CONTROL] = p
    out[O_OMEGA_IN] = w1
    out[O_OMEGA_OUT] = w2
    out[O_SLIP] = dw
    out[O_TORQUE_FRICTION] = T_c_total
    out[O_TORQUE_VISCOUS] = T_v_total
    out[O_TORQUE] = T_c_total + T_v_total
    out[O_CLAMP_FORCE] = clamp
    out[O_FRICTION_POWER] = T_c_total * dw
    out[O_VISCOUS_POWER] = T_v_total * dw
    out[O_U_GD] = u_all / n  # paper Eq. 18 as printed: n+1 gaps over n (MODEL.md 7)
    out[O_U_GD_PAIRS] = u_pairs / n  # the n friction pairs only
    for k in range(QUADRATURE_OUTPUTS.shape[0]):  # W_in, W_res, E_fric, E_visc (state.py)
        out[QUADRATURE_OUTPUTS[k, 0]] = y[q + QUADRATURE_OUTPUTS[k, 1]]
    out[O_ENERGY_DISSIPATED] = y[q + Q_FRIC] + y[q + Q_VISC]
    if not want_damping:
        return 0.0
    # D = sum_g dT_g/d(dw) with dT_g/d(dw) as torque_block forms it, summed and turned into
    # J_ww as shaft_block does (its T_res slope is 0 with the load torque held): the same
    # roundings, so D is -J_ww I_f bit for bit
    acc = 0.0
    for g in range(1, ne):
        acc -= sigma * slopes[ne + g] + slopes[g] * dsigma + slopes[2 * ne + g]
    J_ww = (acc - 0.0) / P[Slot.I_f]
    return -J_ww * P[Slot.I_f]


@njit(cache=True)
def output_table(times, states, inputs, P, out):
    """:func:`output_row` for every row; ``inputs`` holds one input array per row."""
    for k in range(times.shape[0]):
        output_row(times[k], states[k], inputs[k], P, out[k])
