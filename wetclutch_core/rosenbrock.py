"""The Rodas3 kernels of the stiff solver (solver.py is the contract and the Python API).

Rodas3 (Sandu et al. 1997: order 3 with an embedded order 2, both stiffly accurate, L-stable)
in the Hairer-Wanner form, compiled with numba: the stages (:func:`rosenbrock_stages`), the
error norm, the band-crossing rule of MODEL.md 11k (:func:`band_crossing`) and the stepping loop
(:func:`integrate`).  The method, its step contract and its error control are documented in
wetclutch_core/solver.py's docstring and in docs/MODEL.md Appendix A.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from wetclutch_core import step_control
from wetclutch_core.history import update_plastic_set
from wetclutch_core.linalg import factor_w, solve_w
from wetclutch_core.model import (
    NO_REFCOUNT,
    U_SHAFT_MODE,
    WORKSPACE_ROWS,
    Slot,
    evaluate,
)
from wetclutch_core.packing import SHAFT_IMPOSED_SPEED, U_OMEGA_IN
from wetclutch_core.state import omega_out_index, velocity_index

# Rodas3 (Sandu et al. 1997; the coefficients of KPP's Rosenbrock integrator): the
# Hairer-Wanner form with K_i = h k_i, Y_i = y + sum_j A_ij K_j, gamma_ii = GAMMA
GAMMA = 0.5
A31, A41, A43 = 2.0, 2.0, 1.0  # A21 = A32 = A42 = 0: stage 2 reuses F0
C21, C31, C32, C41, C42, C43 = 4.0, 1.0, -1.0, 1.0, -1.0, -8.0 / 3.0
GAMMA1, GAMMA2 = 0.5, 1.5  # sum_j gamma_ij of stages 1-2 (the f_t terms; 0 for stages 3-4)
# y_new = y + 2 K1 + K3 + K4 = Y4 + K4 (stiffly accurate); the embedded solution is Y4

# integrator status codes
STATUS_DONE = 0
STATUS_BUFFER_FULL = 1
STATUS_STEP_TOO_SMALL = 2
STATUS_TOO_MANY_STEPS = 3
STATUS_NON_FINITE = 4
STATUS_MESSAGES = {
    STATUS_DONE: "done",
    STATUS_BUFFER_FULL: "recording buffer full",
    STATUS_STEP_TOO_SMALL: "step size fell below h_min",
    STATUS_TOO_MANY_STEPS: "too many steps",
    STATUS_NON_FINITE: "state became non-finite",
}

# Step-size control (Hairer-Wanner II, IV.2; scipy's rk.py names), shared with the drivetrain
# FMU (step_control.py): h_new = h * factor, factor = SAFETY err^ERROR_EXPONENT, the embedded
# estimate being O(h^3).
ERROR_EXPONENT = -1.0 / 3.0

# counter indices (one place: COUNTER_NAMES and counters_dict)
COUNT_RHS, COUNT_JACOBIAN, COUNT_LU, COUNT_ACCEPTED, COUNT_REJECTED = range(5)
COUNTER_NAMES = ("rhs_evaluations", "jacobian_evaluations", "lu_factorizations",
                 "accepted_steps", "rejected_steps")
N_COUNTERS = len(COUNTER_NAMES)


# ---------------------------------------------------------------------------------------
# the stepping loop (the linear algebra of W is in linalg.py)
# ---------------------------------------------------------------------------------------
#: step_control.next_step_factor compiled for the stepping loop (called with ERROR_EXPONENT)
next_step_factor = njit(cache=True, **NO_REFCOUNT)(step_control.next_step_factor)
MIN_FACTOR = step_control.MIN_FACTOR


@njit(cache=True, **NO_REFCOUNT)
def error_norm(y, y_new, err_vec, rtol, atol):
    """max_i |err_i| / (atol_i + rtol max(|y_i|, |y_new,i|)) of the embedded estimate
    ``err_vec`` (Rodas3: err = K4 = y_new - Y4); infinity if any term is not finite."""
    err = 0.0
    for i in range(y.shape[0]):
        scale = atol[i] + rtol * max(abs(y[i]), abs(y_new[i]))
        r = abs(err_vec[i]) / scale
        if not (r <= err):  # also catches NaN
            err = r if math.isfinite(r) else math.inf
    return err


@njit(cache=True, **NO_REFCOUNT)
def band_crossing(y, y_new, U, P):
    """Where a step carried a body through its Karnopp stick band (MODEL.md 11k) without
    landing in it: the smallest fraction |s0| / (|s0| + |s1|) of the step to the sign change
    of a speed s (a plate's axial velocity, band ``spline_velocity_eps``; the slip w1 - w2,
    band ``slip_eps``) that is outside its band, on opposite sides, at both ends of the step;
    1 when there is none or without the true stick.

    The error estimate samples f at t and t + h only (Rodas3's stages 3 and 4 both sit at
    t + h): a stick/slip switch stepped over entirely, its band at both ends behind the step,
    can go unseen, and the body reverses instead of sticking (measured: the lock-up at slip_eps
    / 10 then reverses its torque).  The integrator rejects such a step and retries it with
    this fraction of h (at least MIN_FACTOR^2 = 0.04), so that every reversal passes through
    its band.
    """
    if P[Slot.stick_friction] == 0.0:
        return 1.0
    ne = int(P[Slot.n_pairs]) + 1
    iv = velocity_index(ne)
    theta = 1.0
    band = P[Slot.spline_velocity_eps]
    for i in range(1, ne):
        s0, s1 = y[iv + i], y_new[iv + i]
        if s0 * s1 < 0.0 and abs(s0) >= band and abs(s1) >= band:
            theta = min(theta, abs(s0) / (abs(s0) + abs(s1)))
    if int(U[U_SHAFT_MODE]) != SHAFT_IMPOSED_SPEED:
        iw = omega_out_index(ne)
        band = P[Slot.slip_eps]
        s0, s1 = U[U_OMEGA_IN] - y[iw], U[U_OMEGA_IN] - y_new[iw]
        if s0 * s1 < 0.0 and abs(s0) >= band and abs(s1) >= band:
            theta = min(theta, abs(s0) / (abs(s0) + abs(s1)))
    return theta


@njit(cache=True, inline="always")
def allocate_workspace(N, ne):
    """Arrays of one integrator call: Jacobian blocks, LU of W, stages (see rosenbrock_stages)."""
    jac = (np.empty((ne, ne)), np.empty((ne, ne)), np.empty(ne), np.empty(ne))
    lu = (np.zeros((ne, ne)), np.empty(ne, dtype=np.int64), np.empty(ne), np.empty(ne),
          np.empty(1), np.empty(ne))
    stages = (np.empty(N), np.empty(N), np.empty(N), np.empty(N), np.empty(N), np.empty(N),
              np.empty(N), np.empty(N), np.empty(N))
    return jac, lu, stages, np.empty(WORKSPACE_ROWS * ne)


@njit(cache=True, **NO_REFCOUNT)
def rosenbrock_stages(t, h, y, U, P, F0, dfdt, J_ww, jac, lu, stages, ws, counters):
    """One trial step of Rodas3 from (t, y) with F0 = f(t, y) and the Jacobian at y (module
    docstring).

    Leaves the 3rd-order solution in ``stages``' y_new and the embedded estimate in its K4
    (err = y_new - Y4); ``ok`` is False when W cannot be factored.
    """
    Jvx, Jvv, Jvw, Jwx = jac
    M, piv, z, border, schur, rhs = lu
    K1, K2, K3, K4, ys, b, Fs, _, y_new = stages
    N = y.shape[0]
    ne = Jvx.shape[0]
    hg = h * GAMMA
    counters[COUNT_LU] += 1
    if not factor_w(hg, Jvx, Jvv, Jvw, Jwx, J_ww, M, piv, z, border, schur):
        return False
    without_jacobian = ne < 0  # a runtime False: one specialisation of evaluate
    # W K_i = h gamma (f(Y_i) + sum_j C_ij K_j / h + h gamma_i f_t); f_t: the piston row only
    for i in range(N):
        b[i] = hg * F0[i]
    b[ne] += hg * h * GAMMA1 * dfdt
    solve_w(hg, Jvx, Jwx, M, piv, z, border, schur, b, K1, rhs)
    for i in range(N):  # Y2 = y: F0 again
        b[i] = hg * F0[i] + GAMMA * C21 * K1[i]
    b[ne] += hg * h * GAMMA2 * dfdt
    solve_w(hg, Jvx, Jwx, M, piv, z, border, schur, b, K2, rhs)
    for i in range(N):
        ys[i] = y[i] + A31 * K1[i]
    evaluate(t + h, ys, U, P, Fs, without_jacobian, Jvx, Jvv, Jvw, Jwx, ws)
    for i in range(N):
        b[i] = hg * Fs[i] + GAMMA * (C31 * K1[i] + C32 * K2[i])
    solve_w(hg, Jvx, Jwx, M, piv, z, border, schur, b, K3, rhs)
    for i in range(N):
        ys[i] = y[i] + A41 * K1[i] + A43 * K3[i]
    evaluate(t + h, ys, U, P, Fs, without_jacobian, Jvx, Jvv, Jvw, Jwx, ws)
    for i in range(N):
        b[i] = hg * Fs[i] + GAMMA * (C41 * K1[i] + C42 * K2[i] + C43 * K3[i])
    solve_w(hg, Jvx, Jwx, M, piv, z, border, schur, b, K4, rhs)
    for i in range(N):
        y_new[i] = ys[i] + K4[i]
    counters[COUNT_RHS] += 2
    return True


@njit(cache=True)
def integrate(t, t_end, y, h, U, P, rtol, atol, h_min, h_max, max_steps, counters,
              rec_t, rec_y, n_rec):
    """Advance y (in place) from t to t_end with inputs U held; optionally record steps.

    Returns (status, t, h_next, n_rec).  On any status other than done, y and t are those of
    the last accepted step, so the caller may resume or report.
    """
    N = y.shape[0]
    ne = int(P[Slot.n_pairs]) + 1
    jac, lu, stages, ws = allocate_workspace(N, ne)
    Jvx, Jvv, Jvw, Jwx = jac
    F0 = stages[7]
    K4, y_new = stages[3], stages[8]  # the embedded error estimate and the new solution
    capacity = rec_t.shape[0]
    steps = 0
    if h > h_max:
        h = h_max
    if t_end - t <= 0.0:
        return STATUS_DONE, t, h, n_rec
    with_jacobian = ne > 0  # a runtime True: one specialisation of evaluate, not two
    J_ww, dfdt = evaluate(t, y, U, P, F0, with_jacobian, Jvx, Jvv, Jvw, Jwx, ws)
    counters[COUNT_RHS] += 1
    counters[COUNT_JACOBIAN] += 1
    need_jac = False
    rejected_before = False
    while True:
        remaining = t_end - t
        if remaining <= 1e-15 * max(1.0, abs(t_end)):
            return STATUS_DONE, t_end, h, n_rec
        if steps >= max_steps:
            return STATUS_TOO_MANY_STEPS, t, h, n_rec
        if capacity > 0 and n_rec >= capacity:
            return STATUS_BUFFER_FULL, t, h, n_rec
        h_try = h
        last = False
        if h_try >= remaining:
            h_try = remaining
            last = True
        elif 2.0 * h_try > remaining:
            h_try = 0.5 * remaining  # two equal steps rather than a step and a sliver
        if need_jac:
            J_ww, dfdt = evaluate(t, y, U, P, F0, with_jacobian, Jvx, Jvv, Jvw, Jwx, ws)
            counters[COUNT_RHS] += 1
            counters[COUNT_JACOBIAN] += 1
            need_jac = False
        err = math.inf
        if rosenbrock_stages(t, h_try, y, U, P, F0, dfdt, J_ww, jac, lu, stages, ws, counters):
            err = error_norm(y, y_new, K4, rtol, atol)
        steps += 1
        accepted = err <= 1.0
        factor = next_step_factor(err, accepted, rejected_before, ERROR_EXPONENT)
        if accepted:
            theta = band_crossing(y, y_new, U, P)
            if theta < 1.0:  # a stick/slip switch stepped over: retry to land in the band
                accepted = False
                factor = max(theta, MIN_FACTOR * MIN_FACTOR)
        rejected_before = not accepted
        if accepted:
            t = t_end if last else t + h_try
            for i in range(N):
                y[i] = y_new[i]
            update_plastic_set(y, P)  # MODEL.md 11l: the asperities' memory
            counters[COUNT_ACCEPTED] += 1
            need_jac = True
            if capacity > 0:
                rec_t[n_rec] = t
                for i in range(N):
                    rec_y[n_rec, i] = y[i]
                n_rec += 1
            h_new = h_try * factor
            if not last or h_new < h:
                h = h_new
            if h > h_max:
                h = h_max
            if last:
                return STATUS_DONE, t, h, n_rec
        else:
            counters[COUNT_REJECTED] += 1
            h = h_try * factor
            if h < h_min:
                if not math.isfinite(err):
                    return STATUS_NON_FINITE, t, h, n_rec
                return STATUS_STEP_TOO_SMALL, t, h, n_rec
