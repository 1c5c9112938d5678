"""The drivetrain FMU's step (fmu_src/drivetrain_inertia_slave.py) as numba kernels: one
implementation for the slave's Python ``do_step`` and the binary's compiled step (docs/FMU.md,
"Compiled steps", "Drivetrain").  Physics and numerics: the slave's module docstring; the shaft
``theta' = w_h - w``, ``I w' = k theta + c (w_h - w) - T_r tanh(w/eps) - c_v w`` advanced in
closed form (:func:`linear_exact`; step-doubled exponential Rosenbrock-Euler substeps at the
break-away) or by ROS2 (:func:`ros2`); the hub model's prediction (:func:`hub_mean_and_end`),
the coupling torque (:func:`coupling_torque`).  Plain floats and tuples throughout: a *shaft
state* is the 18-tuple of ``ShaftState.as_tuple()`` (:data:`STATE_FIELDS`), an *integration
state* its first 10 entries (t .. h), a *model* ``(u, I_load, T_r, eps, k, c, c_v)`` (u: the
hub speed held over the step).

:func:`shaft_step` is one communication step, answering a code (:data:`OK`, or why not: the
slave logs the message), so nothing here raises.  :data:`drivetrain_step` is a numba ``cfunc``
with the signature of the binary's compiled steps (fmu_src/c/fmi2_instance.h): it reads the
value buffer, calls :func:`shaft_step`, writes the outputs (:func:`shaft_outputs`) and answers
:data:`TAKEN`; a step that is not :data:`OK` is left to Python (:data:`FALLBACK`, the state
untouched).  Both paths call the same compiled functions: bit-identical numbers.

Without numba (or with ``PURE_PYTHON`` set in the module's namespace before it runs, as the
slave does when compiling fails) the source runs as plain Python, without ``drivetrain_step``.
It imports nothing of the package but the step-size control, which the drivetrain FMU also
ships alone (``wetclutch_step_control``).
"""

from __future__ import annotations

import cmath
import math

try:
    if globals().get("PURE_PYTHON"):
        raise ImportError("pure Python asked for")
    from numba import carray, cfunc, njit

    from wetclutch_core.native_abi import FALLBACK, N_CONTROL, SIGNATURE, commit_step, steppable
    from wetclutch_core.native_abi import as_f64_pointer as _f64

    HAVE_NUMBA = True
except ImportError:  # plain Python: the same functions, every step in Python
    HAVE_NUMBA = False

    def njit(*args, **kwargs):  # noqa: ARG001 - numba's signature
        """Without numba: the function itself."""
        if args and callable(args[0]):
            return args[0]
        return lambda func: func

try:
    from wetclutch_core.step_control import next_step_factor as _step_factor
except Exception:  # the package does not load (no numba): the copy the drivetrain FMU ships
    from wetclutch_step_control import next_step_factor as _step_factor

#: no exceptions in compiled code (the cfunc cannot raise): a division by zero gives inf/NaN,
#: which the finiteness checks turn into a Python step.  Cached: the functions Python calls
#: (numba's cache of a function holds the code of what it calls); _INNER: those only the
#: kernels call, compiled into their callers' cache and not cached again on their own
_JIT = {"cache": True, "error_model": "numpy"}
_INNER = {"cache": False, "error_model": "numpy"}
next_step_factor = njit(**_INNER)(_step_factor)

#: the entries of a shaft state (ShaftState.as_tuple())
STATE_FIELDS = ("t", "twist", "omega", "angle", "W_drive", "W_res", "W_damp", "impulse",
                "torque_mean", "h", "torque_coupling", "hub_time", "hub_omega", "hub_torque",
                "hub_damping", "hub_inertia", "hub_slip", "w_pred")
N_STATE = len(STATE_FIELDS)
#: the inputs :func:`shaft_step` takes, in its order (FMU variable names)
INPUT_ORDER = ("omega_hub", "hub_torque", "hub_damping", "hub_inertia", "hub_slip",
               "hub_time", "hub_load_torque")
#: the parameters, in its order
PARAMETER_ORDER = ("I_load", "T_r", "shaft_speed_eps", "k_shaft", "c_shaft",
                   "viscous_damping", "solver_rtol")
#: the outputs of :func:`shaft_outputs`, in its order
OUTPUT_ORDER = ("torque", "omega", "angle", "twist", "resistance_torque", "kinetic_energy",
                "spring_energy", "W_drive", "W_res", "W_damp", "torque_mean",
                "torque_coupling")

#: codes of :func:`shaft_step`
(OK, HUB_NOT_FINITE, STEP_TOO_LARGE, STEP_TOO_LARGE_HUB_MODEL, STATE_NOT_FINITE,
 TOO_MANY_SUBSTEPS, INPUT_INVALID) = range(7)
#: the coupling orders (:func:`hub_at_start`)
ORDER_NONE, ORDER_JACOBI, ORDER_GAUSS_SEIDEL = 0, 1, 2

#: ROS2 coefficient gamma = 1 + 1/sqrt(2) (L-stable choice).
ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
#: Step-size exponent: the embedded (Euler) error estimate of ROS2 is O(h^2).
ERROR_EXPONENT = -0.5
#: Largest number of substeps in one communication step before the step is discarded.
MAX_SUBSTEPS = 100_000
#: max |tanh''(x)| = 4 / (3 sqrt 3), at x = atanh(1/sqrt 3).
TANH_CURVATURE_MAX = 4.0 / (3.0 * math.sqrt(3.0))
TANH_CURVATURE_ARGMAX = math.atanh(1.0 / math.sqrt(3.0))
#: Budget of closed-form substeps (three linearised steps each) in one communication
#: step before ROS2 takes it instead.
MAX_EXP_SUBSTEPS = 64
#: The slip damping of a hub the model predicts locked at the end of a step, relative to I/h:
#: pins the hub at the input speed over the next step (the clutch holds it there).
LOCKED_DAMPING = 1e3


# --- ROS2 -----------------------------------------------------------------------------------
@njit(**_INNER)
def rhs(m, twist, omega):
    """(theta', w', phi', W_drive', W_res', W_damp', J') at (theta, w); J = int T_shaft dt."""
    hub, inertia, T_r, eps, k, c, damping = m
    sgn = math.tanh(omega / eps)
    loss = T_r * sgn + damping * omega
    torque = k * twist + c * (hub - omega)
    rel = hub - omega
    return (rel, (torque - loss) / inertia, omega, torque * hub, loss * omega, c * rel * rel,
            torque)


@njit(**_INNER)
def jacobian(m, twist, omega):
    """d(w')/d theta, d(w')/dw and the quadratures' rows (d/d theta, d/dw) at (theta, w)."""
    hub, inertia, T_r, eps, k, c, damping = m
    sgn = math.tanh(omega / eps)
    dloss = T_r * (1.0 - sgn * sgn) / eps + damping
    loss = T_r * sgn + damping * omega
    return (k / inertia, -(c + dloss) / inertia, k * hub, -c * hub, loss + omega * dloss,
            -2.0 * c * (hub - omega), k, -c)


@njit(**_INNER)
def _stage(rows, r_th, r_w, r0, r1, r2, r3, r4):
    """One ROS2 stage: solve (I - gh J) k = r for (theta, w), then the quadrature rows."""
    gh, det, a21, a22, g_wd_th, g_wd_w, g_wr_w, g_wc_w, g_j_th, g_j_w = rows
    k_th = ((1.0 - gh * a22) * r_th - gh * r_w) / det
    k_w = (gh * a21 * r_th + r_w) / det
    return (k_th, k_w, r0 + gh * k_w, r1 + gh * (g_wd_th * k_th + g_wd_w * k_w),
            r2 + gh * g_wr_w * k_w, r3 + gh * g_wc_w * k_w,
            r4 + gh * (g_j_th * k_th + g_j_w * k_w))


@njit(**_JIT)
def ros2(s, t_end, m, rtol):
    """Integrate the integration state ``s`` to ``t_end`` with the hub speed held:
    (code, state, t) with code OK, STATE_NOT_FINITE (at the substep time t) or
    TOO_MANY_SUBSTEPS (``s`` returned unchanged then).

    ROS2: (1 - g h J) k1 = f(y), (1 - g h J) k2 = f(y + h k1) - 2 k1, y+ = y + h (3 k1 + k2)/2,
    error = h (k1 + k2) / 2 (difference to the embedded Euler solution y + h k1), on
    (theta, w) with the exact 2x2 Jacobian J = [[0, -1], [k/I, -(c + dloss/dw)/I]]; the
    quadratures use their Jacobian rows (block lower-triangular system)."""
    t, th, w = s[0], s[1], s[2]
    q0, q1, q2, q3, q4 = s[3], s[4], s[5], s[6], s[7]
    span = t_end - t
    h = s[9] if s[9] > 0.0 else span
    eps, k, T_r = m[3], m[4], m[2]
    atol_w = rtol * eps
    atol_th = rtol * max(T_r, 1.0) / k
    atol_phi = rtol * max(eps * span, 1e-12)
    g = ROS2_GAMMA
    rejected_before = False
    for _ in range(MAX_SUBSTEPS):
        remaining = t_end - t
        if remaining <= 1e-14 * max(1.0, abs(t_end)):
            return OK, (t_end, th, w, q0, q1, q2, q3, q4, s[8], h), t
        step = min(h, remaining)
        f = rhs(m, th, w)
        a21, a22, g_wd_th, g_wd_w, g_wr_w, g_wc_w, g_j_th, g_j_w = jacobian(m, th, w)
        gh = g * step
        # M = I - gh J = [[1, gh], [-gh a21, 1 - gh a22]]; quadrature rows: k_q = r_q + gh G k
        det = 1.0 - gh * a22 + gh * gh * a21
        rows = (gh, det, a21, a22, g_wd_th, g_wd_w, g_wr_w, g_wc_w, g_j_th, g_j_w)
        k1 = _stage(rows, f[0], f[1], f[2], f[3], f[4], f[5], f[6])
        f2 = rhs(m, th + step * k1[0], w + step * k1[1])
        k2 = _stage(rows, f2[0] - 2.0 * k1[0], f2[1] - 2.0 * k1[1], f2[2] - 2.0 * k1[2],
                    f2[3] - 2.0 * k1[3], f2[4] - 2.0 * k1[4], f2[5] - 2.0 * k1[5],
                    f2[6] - 2.0 * k1[6])
        err_th = 0.5 * step * (k1[0] + k2[0]) / (atol_th + rtol * abs(th))
        err_w = 0.5 * step * (k1[1] + k2[1]) / (atol_w + rtol * abs(w))
        err_phi = 0.5 * step * (k1[2] + k2[2]) / (atol_phi + rtol * abs(q0))
        err = math.sqrt((err_th * err_th + err_w * err_w + err_phi * err_phi) / 3.0)
        if not math.isfinite(err):
            return STATE_NOT_FINITE, s, t
        accepted = err <= 1.0
        if accepted:
            t += step
            th += 0.5 * step * (3.0 * k1[0] + k2[0])
            w += 0.5 * step * (3.0 * k1[1] + k2[1])
            q0 = q0 + 0.5 * step * (3.0 * k1[2] + k2[2])
            q1 = q1 + 0.5 * step * (3.0 * k1[3] + k2[3])
            q2 = q2 + 0.5 * step * (3.0 * k1[4] + k2[4])
            q3 = q3 + 0.5 * step * (3.0 * k1[5] + k2[5])
            q4 = q4 + 0.5 * step * (3.0 * k1[6] + k2[6])
        factor = next_step_factor(err, accepted, rejected_before, ERROR_EXPONENT)
        rejected_before = not accepted
        # an accepted step clipped to t_end says nothing against the unclipped size h
        h = max(h, step * factor) if (accepted and step < h) else step * factor
    return TOO_MANY_SUBSTEPS, s, t


# ---------------------------------------------------------------------------------------------
# The step in closed form where the shaft is linear to within the tolerance
# ---------------------------------------------------------------------------------------------
@njit(**_INNER)
def phi1(z):
    """phi1(z) = (e^z - 1) / z (series near 0), z complex."""
    if abs(z) < 1e-2:
        return 1.0 + z * (0.5 + z * (1.0 / 6 + z * (1.0 / 24 + z / 120)))
    return (cmath.exp(z) - 1.0) / z


@njit(**_INNER)
def _tanh_curvature(x):
    """|tanh''(x)| = 2 |tanh x| sech^2 x."""
    t = math.tanh(abs(x))
    return 2.0 * t * (1.0 - t * t)


@njit(**_INNER)
def _tanh_curvature_bound(lo, hi):
    """max |tanh''| over [lo, hi] (|tanh''| rises on [0, 0.658] and falls beyond)."""
    if lo <= 0.0 <= hi:
        return _tanh_curvature(min(max(-lo, hi), TANH_CURVATURE_ARGMAX))
    a, b = min(abs(lo), abs(hi)), max(abs(lo), abs(hi))
    if a <= TANH_CURVATURE_ARGMAX <= b:
        return TANH_CURVATURE_MAX
    return _tanh_curvature(b if b <= TANH_CURVATURE_ARGMAX else a)


@njit(**_INNER)
def linear_step(s, t_end, m, rtol, checked):
    """The step of the integration state ``s`` to ``t_end`` in closed form for the shaft with
    its loss linearised at the step's start: (True, state) when the linearisation is good to
    the tolerance (or ``checked`` is False), (False, s) where it is not.

    loss(w) = T_r tanh(w/eps) + c_v w ~ L_c + R w, R = loss'(w0), L_c = loss(w0) - R w0.
    With the hub speed u held the shaft is then x' = A x + g, x = (theta, w),
    A = [[0, -1], [k/I, -(c + R)/I]], whose fixed point is x* = ((L_c + R u)/k, u).  With
    A's eigenvalues mu_i and spectral projectors P_1 = (A - mu_2)/(mu_1 - mu_2), P_2 = 1 - P_1:
    x(t) = x* + sum_i e^(mu_i t) v_i, v_i = P_i (x0 - x*), so every quadrature is closed
    form (beta_i = the w-row of v_i):

        int w dt = u h + sum_i beta_i h phi1(mu_i h),
        int (w - u)^2 dt = sum_ij beta_i beta_j h phi1((mu_i + mu_j) h),

    likewise int theta dt; impulse = k int theta + c (u h - int w), W_drive = u impulse,
    W_res = L_c int w + R int w^2, W_damp = c int (w - u)^2 (the energy balance of the
    linearised shaft holds exactly).  Accepted when the linearisation's error bound over the
    step, dL = max|loss''| B^2 / 2 with B = sum_i |beta_i| min(2, |mu_i| h) >= |w(t) - w0|
    (Re mu_i <= 0), moves the speed by at most rtol eps / 10 and the twist by at most a tenth
    of ROS2's twist tolerance (the responses to a force dL held over the step: speed
    <= dL min(h, 1/|mu_1 - mu_2| for real mu) / I, twist <= dL min(h^2/2I, 2/k)): the load
    spinning (tanh saturated, loss'' ~ 0) and the load held at standstill (w barely moving).
    Nearly equal eigenvalues are nudged apart as in :func:`matrix_phis`.  The ROS2 substep
    size ``s[9]`` is carried over unchanged."""
    u, inertia, T_r, eps, k, c, damping = m
    h = t_end - s[0]
    w0 = s[2]
    sgn = math.tanh(w0 / eps)
    R_tanh = T_r * (1.0 - sgn * sgn) / eps
    R = R_tanh + damping
    L_c = T_r * sgn - R_tanh * w0  # loss(w0) - R w0
    a21, a22 = k / inertia, -(c + R) / inertia
    disc = 0.25 * a22 * a22 - a21
    if disc >= 0.0:  # real: the smaller root from the product a21 (no cancellation)
        mu2 = complex(0.5 * a22 + math.copysign(math.sqrt(disc), a22))
        mu1 = a21 / mu2
    else:
        root = 1j * math.sqrt(-disc)
        mu1, mu2 = 0.5 * a22 + root, 0.5 * a22 - root
    if mu1.real > 0.0 or mu2.real > 0.0:
        return False, s
    gap = mu1 - mu2
    nudge = 1e-5 * max(1.0, abs(mu1))
    if abs(gap) < nudge:
        mu1, mu2, gap = mu1 + nudge, mu2 - nudge, complex(2.0 * nudge)
    th_star = (L_c + R * u) / k
    y_th, y_w = s[1] - th_star, w0 - u
    v1_th = (-mu2 * y_th - y_w) / gap
    v1_w = (a21 * y_th + (a22 - mu2) * y_w) / gap
    v2_th, v2_w = y_th - v1_th, y_w - v1_w
    reach = abs(v1_w) * min(2.0, abs(mu1) * h) + abs(v2_w) * min(2.0, abs(mu2) * h)
    curvature = T_r / (eps * eps) * _tanh_curvature_bound((w0 - reach) / eps,
                                                          (w0 + reach) / eps)
    if checked:
        # speed response to a force held over t <= h: <= t / I, and for real eigenvalues
        # <= 1 / (I |mu_1 - mu_2|); twist response <= min(h^2 / 2I, 2 / k) (static 1/k)
        loss_error = 0.5 * curvature * reach * reach
        gain_w = (min(h, 1.0 / abs(gap)) if disc >= 0.0 else h) / inertia
        gain_th = min(0.5 * h * h / inertia, 2.0 / k)
        if not (loss_error * gain_w <= 0.1 * rtol * eps
                and loss_error * gain_th <= 0.1 * rtol * max(T_r, 1.0) / k):
            return False, s
    e1, e2 = cmath.exp(mu1 * h), cmath.exp(mu2 * h)
    p1, p2 = h * phi1(mu1 * h), h * phi1(mu2 * h)
    twist = th_star + (e1 * v1_th + e2 * v2_th).real
    omega = u + (e1 * v1_w + e2 * v2_w).real
    int_dw = (v1_w * p1 + v2_w * p2).real  # int (w - u) dt
    int_th = th_star * h + (v1_th * p1 + v2_th * p2).real
    int_dw2 = (v1_w * v1_w * h * phi1(2.0 * mu1 * h) + v2_w * v2_w * h * phi1(2.0 * mu2 * h)
               + 2.0 * v1_w * v2_w * h * phi1((mu1 + mu2) * h)).real
    int_w = u * h + int_dw
    impulse = k * int_th - c * int_dw
    int_w2 = u * u * h + 2.0 * u * int_dw + int_dw2
    if not (math.isfinite(twist) and math.isfinite(omega) and math.isfinite(int_w)
            and math.isfinite(impulse) and math.isfinite(int_w2) and math.isfinite(int_dw2)):
        return False, s
    return True, (t_end, twist, omega, s[3] + int_w, s[4] + u * impulse,
                  s[5] + L_c * int_w + R * int_w2, s[6] + c * int_dw2, s[7] + impulse, s[8],
                  s[9])


@njit(**_JIT)
def linear_exact(s, t_end, m, rtol):
    """The step of the integration state ``s`` to ``t_end`` in closed-form pieces: (True,
    state), or (False, s) where that does not reach the tolerance within MAX_EXP_SUBSTEPS
    substeps (the caller integrates with :func:`ros2`).

    One :func:`linear_step` where its a-priori bound holds (the load spinning, the load held
    at standstill).  Elsewhere (the break-away) substeps linearised at their start (the
    exponential Rosenbrock-Euler method: exact for the linear part, local error O(H^3) from
    the curvature of tanh), their size H controlled by step doubling: the difference between
    one substep of H and two of H/2 in ROS2's error norm (:func:`ros2`) must be <= 1; the two
    halves are kept, H scales by 0.9 err^(-1/3) within [0.2, 4]."""
    if not t_end > s[0]:
        return False, s
    done, out = linear_step(s, t_end, m, rtol, True)
    if done:
        return True, out
    t, cur = s[0], s
    span = t_end - t
    eps, k, T_r = m[3], m[4], m[2]
    atol_w = rtol * eps
    atol_th = rtol * max(T_r, 1.0) / k
    atol_phi = rtol * max(eps * span, 1e-12)
    H = span
    for _ in range(MAX_EXP_SUBSTEPS):
        remaining = t_end - t
        if remaining <= 1e-14 * max(1.0, abs(t_end)):
            return True, (t_end, cur[1], cur[2], cur[3], cur[4], cur[5], cur[6], cur[7],
                          cur[8], cur[9])
        end = t + H if H < remaining else t_end
        ok_full, full = linear_step(cur, end, m, rtol, False)
        ok_half, half = linear_step(cur, t + 0.5 * (end - t), m, rtol, False)
        ok_two, two = linear_step(half, end, m, rtol, False)
        if not (ok_full and ok_half and ok_two):
            return False, s
        e_th = (full[1] - two[1]) / (atol_th + rtol * abs(two[1]))
        e_w = (full[2] - two[2]) / (atol_w + rtol * abs(two[2]))
        e_phi = (full[3] - two[3]) / (atol_phi + rtol * abs(two[3]))
        err = math.sqrt((e_th * e_th + e_w * e_w + e_phi * e_phi) / 3.0)
        if not math.isfinite(err):
            return False, s
        factor = min(4.0, 0.9 * err ** (-1.0 / 3.0)) if err > 0.0 else 4.0
        H = (end - t) * (factor if err <= 1.0 else max(0.2, min(0.5, factor)))
        if err <= 1.0:
            t, cur = end, two
    return False, s


# ---------------------------------------------------------------------------------------------
# The coupling (docs/COSIMULATION.md, "Coupling"): the hub model and the predicted load torque
# ---------------------------------------------------------------------------------------------
@njit(**_INNER)
def phi12_from(z, e):
    """phi1(z) = (e^z - 1)/z and phi2(z) = (e^z - 1 - z)/z^2 given ``e`` = e^z: their Taylor
    series to z^4 for |z| < 1e-2, where the closed forms cancel; real or complex z (numba
    compiles one version for each, the real one without complex arithmetic)."""
    if abs(z) < 1e-2:
        z2 = z * z
        return (1.0 + z / 2 + z2 / 6 + z2 * z / 24 + z2 * z2 / 120,
                0.5 + z / 6 + z2 / 24 + z2 * z / 120 + z2 * z2 / 720)
    return (e - 1.0) / z, (e - 1.0 - z) / (z * z)


@njit(**_INNER)
def phi12(z):
    """phi1(z) and phi2(z) of a complex z (:func:`phi12_from`)."""
    return phi12_from(z, cmath.exp(z))


@njit(**_INNER)
def phi12_real(z):
    """phi1(z) and phi2(z) of a real z (:func:`phi12_from`)."""
    return phi12_from(z, math.exp(z))


@njit(**_INNER)
def phi3(z):
    """phi3(z) = (e^z - 1 - z - z^2/2) / z^3 (series near 0), z real."""
    if abs(z) < 1e-2:
        return 1.0 / 6 + z / 24 + z * z / 120 + z * z * z / 720
    return (math.expm1(z) - z - 0.5 * z * z) / (z * z * z)


@njit(**_INNER)
def _sylvester(f1, f2, mu1, mu2, gap, a, b, c, d, h):
    alpha1 = (f1 - f2) / gap
    alpha0 = (mu1 * f2 - mu2 * f1) / gap
    return ((alpha0 + alpha1 * a * h).real, (alpha1 * b * h).real, (alpha1 * c * h).real,
            (alpha0 + alpha1 * d * h).real)


@njit(**_INNER)
def matrix_phis(a, b, c, d, h):
    """phi1(A h) and phi2(A h) of the 2x2 A = [[a, b], [c, d]] (row-major tuples), by
    f(M) = alpha0 I + alpha1 M over the eigenvalues mu of M = A h (Sylvester; the eigenvalues
    are nudged apart when they nearly coincide, an O(nudge^2) error)."""
    tr, det = (a + d) * h, (a * d - b * c) * h * h
    root = cmath.sqrt(complex(0.25 * tr * tr - det))
    mu1, mu2 = 0.5 * tr + root, 0.5 * tr - root
    gap = mu1 - mu2
    nudge = 1e-5 * max(1.0, abs(mu1))
    if abs(gap) < nudge:
        mu1, mu2, gap = mu1 + nudge, mu2 - nudge, complex(2.0 * nudge)
    f11, f21 = phi12(mu1)
    f12, f22 = phi12(mu2)
    return (_sylvester(f11, f12, mu1, mu2, gap, a, b, c, d, h),
            _sylvester(f21, f22, mu1, mu2, gap, a, b, c, d, h))


@njit(**_JIT)
def mean_torque_response(m, twist, omega, h):
    """(T_free, Z): the mean shaft torque over a step of length h from (theta, w) with the hub
    speed u held is T_free + Z u, for the shaft linearised at w (loss ~ loss(w) + R (w' - w)):
    x' = A x + b u + f0, mean x = phi1(A h) x0 + h phi2(A h) (b u + f0), T = k theta + c (u - w).
    """
    _, inertia, T_r, eps, k, c, damping = m
    sgn = math.tanh(omega / eps)
    R = T_r * (1.0 - sgn * sgn) / eps + damping
    loss = T_r * sgn + damping * omega
    P1, P2 = matrix_phis(0.0, -1.0, k / inertia, -(c + R) / inertia, h)
    f0 = -(loss - R * omega) / inertia  # the w-row of f0 (its theta-row is 0)
    free_th = P1[0] * twist + P1[1] * omega + h * P2[1] * f0
    free_w = P1[2] * twist + P1[3] * omega + h * P2[3] * f0
    b_w = c / inertia
    gain_th = h * (P2[0] + P2[1] * b_w)
    gain_w = h * (P2[2] + P2[3] * b_w)
    return k * free_th - c * free_w, k * gain_th - c * gain_w + c


@njit(**_JIT)
def hub_mean_and_end(w0, torque, damping, inertia, load, h, slip, rate):
    """The hub I w' = torque + rate s - D (w - w0) - load from w0 over h (s: time in the
    step): (mean speed, end speed, locked).  D < 0 (a friction law falling with slip) is
    taken as 0: its exponential growth is a local slope, not a prediction over a step.  A hub
    that would pass the input speed w0 + slip within the step locks there (the clutch engages;
    constant acceleration to the lock-up, the input speed after it)."""
    damping = max(damping, 0.0)
    beta = (torque - load) / inertia
    z = -damping * h / inertia
    p1, p2 = phi12_real(z)
    ramp = rate / inertia * h * h
    mean = w0 + beta * h * p2 + ramp * phi3(z)
    end = w0 + beta * h * p1 + ramp * p2
    if slip != 0.0 and (end - w0 - slip) * slip > 0.0 and beta * slip > 0.0:
        t_lock = min(h, slip / beta)
        w_in = w0 + slip
        mean = (w0 * t_lock + 0.5 * beta * t_lock * t_lock + w_in * (h - t_lock)) / h
        return mean, w_in, True
    return mean, end, False


@njit(**_JIT)
def coupling_torque(m, twist, omega, h, w_hub, torque, damping, inertia, rate):
    """The load torque T for the hub to hold over the next step such that the shaft's mean
    torque over that step, driven by the hub's mean speed under T, is T itself:
    T = T_free + Z u, u = w_hub + G (T_hub - T) / I, G = h phi2(-D h / I) (the linearly
    implicit interface equation, solved in closed form).  (w_hub, T_hub, D, I): the hub at the
    step's start; ``rate``: dT_hub/dt over the step (adds rate h^2 phi3(-D h / I) / I to u).
    """
    T_free, Z = mean_torque_response(m, twist, omega, h)
    z = -max(damping, 0.0) * h / inertia
    G = h * phi12_real(z)[1]
    w_eff = w_hub + G * torque / inertia + rate * h * h * phi3(z) / inertia
    return (T_free + Z * w_eff) / (1.0 + Z * G / inertia)


# --- One communication step -----------------------------------------------------------------
@njit(**_INNER)
def _usable(time, omega, torque, damping, inertia, slip):
    return (math.isfinite(time) and math.isfinite(omega) and math.isfinite(torque)
            and math.isfinite(damping) and math.isfinite(inertia) and math.isfinite(slip)
            and inertia > 0.0)


@njit(**_INNER)
def inputs_valid(inputs):
    """Every input (:data:`INPUT_ORDER`) finite and hub_inertia >= 0 (0: no hub model); a
    negative hub_damping is valid (a friction law falling with slip; taken as 0)."""
    return (math.isfinite(inputs[0]) and math.isfinite(inputs[1]) and math.isfinite(inputs[2])
            and math.isfinite(inputs[3]) and math.isfinite(inputs[4])
            and math.isfinite(inputs[5]) and math.isfinite(inputs[6]) and inputs[3] >= 0.0)


@njit(**_INNER)
def hub_at_start(shaft, inputs, k, current_time, step_size, time_rtol):
    """(order, w, T, D, I, slip of the hub at the step's start, load torque the hub holds):
    ORDER_JACOBI when the hub inputs are of the step's start (every FMU steps from t_n),
    ORDER_GAUSS_SEIDEL when of its end (the clutch stepped first: its start is the inputs of
    the step before, ``shaft``'s hub entries), ORDER_NONE without a usable hub model."""
    omega_hub, hub_torque, hub_damping, hub_inertia, hub_slip, hub_time, hub_load = inputs
    if not _usable(hub_time, omega_hub, hub_torque, hub_damping, hub_inertia, hub_slip):
        return ORDER_NONE, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    tol = time_rtol * max(1.0, abs(current_time) + step_size)
    if abs(hub_time - current_time) <= tol:
        held = shaft[10]
        if not math.isfinite(held):
            held = k * shaft[1]
        return (ORDER_JACOBI, omega_hub, hub_torque, hub_damping, hub_inertia, hub_slip, held)
    if (abs(hub_time - current_time - step_size) <= tol
            and _usable(shaft[11], shaft[12], shaft[13], shaft[14], shaft[15], shaft[16])
            and abs(shaft[11] - current_time) <= tol):
        return (ORDER_GAUSS_SEIDEL, shaft[12], shaft[13], shaft[14], shaft[15], shaft[16],
                hub_load)
    return ORDER_NONE, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0


@njit(**_INNER)
def torque_rate(order, shaft, inputs, current_time, step_size, time_rtol):
    """dT_hub/dt over this step, from the hub torques of two communication points: the
    step's own start and end under Gauss-Seidel, the last two starts under Jacobi (the
    clutch torque rises with the pressure; held constant, the hub model would lag it by a
    step or two); 0 without two consecutive points (or two at the same time)."""
    hub_torque, hub_slip, hub_time = inputs[1], inputs[4], inputs[5]
    tol = time_rtol * max(1.0, abs(current_time) + step_size)
    expected = current_time if order == ORDER_GAUSS_SEIDEL else current_time - step_size
    if not (_usable(shaft[11], shaft[12], shaft[13], shaft[14], shaft[15], shaft[16])
            and abs(shaft[11] - expected) <= tol):
        return 0.0
    if hub_slip * shaft[16] <= 0.0:  # the slip changed sign: a lock-up, not a trend
        return 0.0
    span = hub_time - shaft[11]
    if span == 0.0:
        return 0.0
    # the change at a constant hub speed: the part -D dw of the torque's change is the hub's
    # own slip damping, which the hub model already carries; extrapolated as a trend it would
    # feed the hub's oscillation back with a step's delay (docs/COSIMULATION.md, "Stability")
    damping = max(min(inputs[2], shaft[14]), 0.0)
    return (hub_torque - shaft[13] + damping * (inputs[0] - shaft[12])) / span


@njit(**_JIT)
def shaft_step(shaft, inputs, params, limits, current_time, step_size):
    """One doStep(current_time, step_size) of the drivetrain FMU whose communication point
    the caller has checked: (code, new shaft state, detail).

    ``shaft``: the 18-tuple state; ``inputs``: the values of :data:`INPUT_ORDER`;
    ``params``: those of :data:`PARAMETER_ORDER`; ``limits``: (largest step with the hub model,
    largest with the hub speed alone, TIME_MATCH_RTOL).  The shaft is driven by the hub's
    predicted mean speed over the step where the hub model is connected (docs/COSIMULATION.md,
    "Coupling"), else by omega_hub; then the load torque for the hub's next step
    (torque_coupling).  Codes other than OK leave ``shaft`` unchanged: HUB_NOT_FINITE,
    STEP_TOO_LARGE / STEP_TOO_LARGE_HUB_MODEL (detail: the limit), STATE_NOT_FINITE (detail:
    the substep time), TOO_MANY_SUBSTEPS, INPUT_INVALID (another input not finite, or
    hub_inertia < 0: :func:`inputs_valid`)."""
    omega_hub = inputs[0]
    inertia_load, T_r, eps, k, c, c_v, rtol = params
    limit_hub, limit_speed, time_rtol = limits
    if not math.isfinite(omega_hub):
        return HUB_NOT_FINITE, shaft, 0.0
    if not inputs_valid(inputs):
        return INPUT_INVALID, shaft, 0.0
    order, w0, torque, damping, inertia, slip, held = hub_at_start(
        shaft, inputs, k, current_time, step_size, time_rtol)
    limit = limit_hub if order != ORDER_NONE else limit_speed
    first = not math.isfinite(shaft[8])
    if step_size > limit * (1.0 + 1e-9) and not (first and order == ORDER_NONE
                                                 and step_size <= limit_hub):
        # the first step of a master that starts every connector at 0 (fmpy.ssp) has no hub
        # model yet: the limit that applies to it is the connected system's
        if order != ORDER_NONE or first:
            return STEP_TOO_LARGE_HUB_MODEL, shaft, limit_hub
        return STEP_TOO_LARGE, shaft, limit
    u = omega_hub
    rate, w_end, locked = 0.0, 0.0, False
    if order != ORDER_NONE:
        rate = torque_rate(order, shaft, inputs, current_time, step_size, time_rtol)
        u, w_end, locked = hub_mean_and_end(w0, torque, damping, inertia, held, step_size,
                                            slip, rate)
    # from current_time (absorbs the master's round-off); impulse: int T_shaft dt over the step
    start = (current_time, shaft[1], shaft[2], shaft[3], shaft[4], shaft[5], shaft[6], 0.0,
             shaft[8], shaft[9])
    m = (u, inertia_load, T_r, eps, k, c, c_v)
    t_end = current_time + step_size
    done, s = linear_exact(start, t_end, m, rtol)
    if not done:
        code, s, t_fail = ros2(start, t_end, m, rtol)
        if code != OK:
            return code, shaft, t_fail
    torque_mean = s[7] / step_size
    coupling = torque_mean
    if order == ORDER_JACOBI:  # the hub at the step's end, from its model
        if locked:
            damping, rate = max(damping, LOCKED_DAMPING * inertia / step_size), 0.0
        coupling = coupling_torque(
            m, s[1], s[2], step_size, w_end,
            torque + rate * step_size - max(damping, 0.0) * (w_end - w0), damping, inertia,
            0.0 if locked else rate)
    elif order == ORDER_GAUSS_SEIDEL:  # the hub inputs are of the step's end
        coupling = coupling_torque(m, s[1], s[2], step_size, inputs[0], inputs[1], inputs[2],
                                   inputs[3], 0.0 if locked else rate)
    return OK, (s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], torque_mean, s[9], coupling,
                inputs[5], inputs[0], inputs[1], inputs[2], inputs[3], inputs[4],
                math.nan), 0.0


@njit(**_JIT)
def shaft_outputs(shaft, omega_hub, params):
    """The outputs (:data:`OUTPUT_ORDER`) of the shaft state with the input omega_hub now."""
    inertia, T_r, eps, k, c, c_v = params[0], params[1], params[2], params[3], params[4], \
        params[5]
    th, w = shaft[1], shaft[2]
    torque = k * th + c * (omega_hub - w)
    mean = shaft[8] if math.isfinite(shaft[8]) else torque
    coupling = shaft[10] if math.isfinite(shaft[10]) else k * th
    return (torque, w, shaft[3], th, T_r * math.tanh(w / eps) + c_v * w, 0.5 * inertia * w * w,
            0.5 * k * th * th, shaft[4], shaft[5], shaft[6], mean, coupling)


# ---------------------------------------------------------------------------------------------
# The compiled doStep the FMU binary calls (fmu_src/c/fmi2_native.c)
# ---------------------------------------------------------------------------------------------
#: the return codes and control slots of :data:`drivetrain_step`: ``native_abi``
#: the float64 array the context's first slot points to: the shaft state, then the limits
(F_LIMIT_HUB, F_LIMIT_SPEED, F_TIME_RTOL) = range(N_STATE, N_STATE + 3)
N_FLOATS = N_STATE + 3
#: the int64 context: [address of the float64 array, buffer size, the value references of the
#: inputs, parameters and outputs in their orders]
X_INPUTS = 2
X_PARAMETERS = X_INPUTS + len(INPUT_ORDER)
X_OUTPUTS = X_PARAMETERS + len(PARAMETER_ORDER)
N_CONTEXT = X_OUTPUTS + len(OUTPUT_ORDER)

drivetrain_step = None
if HAVE_NUMBA:
    @cfunc(SIGNATURE, cache=True, nopython=True, error_model="numpy")
    def drivetrain_step(t, h, ctx_ptr, values_ptr, control_ptr):  # pragma: no cover
        """One fmi2DoStep(t, h) of the drivetrain FMU (h = 0: a refresh); TAKEN or FALLBACK.

        Nothing is written before ``shaft_step`` has succeeded, and nothing after it can raise
        (no exceptions: ``error_model="numpy"``, indices within bounds), so the slave never
        has a half-written state to restore (the clutch's CONTROL_NATIVE_BUSY is not needed)."""
        ctx = carray(ctx_ptr, (N_CONTEXT,))
        f = carray(_f64(ctx[0]), (N_FLOATS,))
        values = carray(values_ptr, (ctx[1],))
        control = carray(control_ptr, (N_CONTROL,))
        shaft = (f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7], f[8], f[9], f[10], f[11],
                 f[12], f[13], f[14], f[15], f[16], f[17])
        x = X_INPUTS
        inputs = (values[ctx[x]], values[ctx[x + 1]], values[ctx[x + 2]], values[ctx[x + 3]],
                  values[ctx[x + 4]], values[ctx[x + 5]], values[ctx[x + 6]])
        x = X_PARAMETERS
        params = (values[ctx[x]], values[ctx[x + 1]], values[ctx[x + 2]], values[ctx[x + 3]],
                  values[ctx[x + 4]], values[ctx[x + 5]], values[ctx[x + 6]])
        refresh = h == 0.0
        if not refresh:
            if not steppable(t, h, f[0], f[F_TIME_RTOL]):
                return FALLBACK
            code, shaft, _ = shaft_step(shaft, inputs, params,
                                        (f[F_LIMIT_HUB], f[F_LIMIT_SPEED], f[F_TIME_RTOL]),
                                        t, h)
            if code != OK:
                return FALLBACK
            for i in range(N_STATE):
                f[i] = shaft[i]
        out = shaft_outputs(shaft, inputs[0], params)
        for i in range(len(OUTPUT_ORDER)):
            values[ctx[X_OUTPUTS + i]] = out[i]
        return commit_step(control, refresh)


def warm() -> None:
    """Compile (or load from numba's cache) every kernel with the types the slave calls them
    with: a coupled step and a step with the hub speed alone, the outputs, the test-facing
    pieces.  Raises when compiling fails (the slave then steps in plain Python)."""
    shaft = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.nan, 0.0, math.nan,
             *(math.nan,) * 6, math.nan)
    params = (0.2, 1.0, 0.01, 5e3, 10.0, 0.0, 1e-6)
    inputs = (10.0, 50.0, 0.1, 0.1, 200.0, 0.0, 0.0)
    limits = (0.1, 1e-3, 1e-9)
    code, shaft, _ = shaft_step(shaft, inputs, params, limits, 0.0, 1e-3)
    if code != OK:
        raise ArithmeticError(f"the drivetrain kernel's check step failed (code {code})")
    shaft_outputs(shaft, 10.0, params)
    m = (10.0, 0.2, 1.0, 0.01, 5e3, 10.0, 0.0)
    s = shaft[:10]
    ros2(s, 2e-3, m, 1e-6)
    linear_exact(s, 2e-3, m, 1e-6)
    mean_torque_response(m, 0.0, 1.0, 1e-3)
    hub_mean_and_end(1.0, 1.0, 0.1, 0.1, 0.0, 1e-3, 0.0, 0.0)
    coupling_torque(m, 0.0, 1.0, 1e-3, 1.0, 1.0, 0.1, 0.1, 0.0)
