"""Stability of the clutch-driveline coupling per master type: eigenvalues of the discrete-time
coupled linearisation (docs/COSIMULATION.md).

Linearised about an operating point, the clutch FMU's hub is ``I_h w_h' = -D w_h - T_load``
(``D`` = d(T_c + T_v)/d(slip): ~0-100 N m s while slipping, ~4e4 N m s locked) and the
drivetrain FMU is ``theta' = u - w``, ``I_L w' = k theta + c (u - w) - R w`` with the shaft
torque ``T = k theta + c (u - w)`` (``R`` = d(T_r sgn)/dw: 0 spinning, T_r/eps ~ 5e4 N m s at
rest); the clutch holds its step mean ``int T dt / h`` (output ``torque_mean``, the ssd's
connection) or, for comparison, its end value (output ``torque``).
Each FMU integrates its own part exactly over a step with its input held (zero-order hold:
the exact discretisation ``expm`` of the augmented system), as their stiff solvers do.  The
masters differ in which input values they hold:

- Jacobi (libcosim, ecos, fmpy.ssp, ``--method jacobi``): both FMUs get the other's output at
  t_n; the drivetrain's output at t_n was computed with the hub speed of the step before.
- Gauss-Seidel (``--method gauss-seidel``, clutch first): the drivetrain gets the hub speed at
  t_n+1.
- implicit (``--method implicit``): the torn input T_load equals the drivetrain's output at
  t_n+1 (the converged interface equation).

The coupled step is z_n+1 = M z_n with z = (w_h, theta, w, T_held); the coupling is stable when
the spectral radius of M is <= 1 (the rigid-body mode at D = R = 0 has eigenvalue 1 exactly).

The hub-model coupling (``Linearisation.hub_model``, the shipped .ssp; docs/COSIMULATION.md,
"Coupling"): the clutch exports its hub's interface model (speed w_h, torque T_c + T_v, slip
damping D, inertia, the time of these values), the drivetrain publishes the load torque T the
hub is to hold over the next step (``torque_coupling``) as the solution of the linearly
implicit interface equation T = T_free + Z u(T), where T_free + Z u is the drivetrain's mean
shaft torque over the step for the hub speed u held, and u(T) the hub's mean speed over the
step under T; the drivetrain then holds that mean hub speed over its step.  Under a Jacobi
master the drivetrain propagates the hub inputs of t_n to t_n+1 with the hub model; under
Gauss-Seidel (clutch first) it takes the hub inputs of the step before as the start (it tells
the two apart by the hub's time).  On the linearisation both masters give the same map:
z = (w_h, theta, w, T),

    w_h+ = p w_h + g T,    u = m_w w_h + m_T T          (hub: exact, input T held)
    x+ = P x + G u                                       (drivetrain: exact, input u held)
    T+ = (a x+ + Z m_w w_h+) / (1 - Z m_T)              (the interface equation at t_n+1)

where (a, Z) are the drivetrain's step-mean torque coefficients, so the hub and the load
exchange the same impulse T h and the hub's angle advance is the one the shaft twists by.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

MASTERS = ("jacobi", "gauss-seidel", "implicit")
#: Slip damping D [N m s] and load damping R [N m s] over which the worst case is taken: the
#: slipping and locked clutch, the spinning load and the load at rest (T_r / eps).
D_RANGE = (0.0, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 1e3, 1e4, 4e4)
R_RANGE = (0.0, 10.0, 1e3, 4.6e4)
#: Largest step the stability search tries [s].
H_MAX = 0.1


@dataclass(frozen=True)
class Linearisation:
    """The coupled system's linear parameters (SI)."""

    hub_inertia: float
    load_inertia: float
    stiffness: float
    damping: float
    #: The clutch holds the drivetrain's step-mean torque (``torque_mean``) rather than its
    #: end-of-step ``torque`` (without the hub model).
    mean_torque: bool = True
    #: The hub-model coupling (``torque_coupling`` -> T_load, the clutch's hub model ->
    #: drivetrain.hub_*): the shipped connection.
    hub_model: bool = False


def _zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation x+ = Phi x + Gamma u of x' = A x + B u with u held over h."""
    from scipy.linalg import expm

    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    E = expm(block * h)
    return E[:n, :n], E[:n, n:]


def _hub_coefficients(inertia: float, D: float, h: float) -> tuple[float, float, float, float]:
    """(p, g, m_w, m_T): the hub I w' = -D w - T over h with T held: w+ = p w + g T and the
    step mean of w = m_w w + m_T T (exact discretisation with the angle as a quadrature)."""
    P, G = _zoh(np.array([[-D / inertia, 0.0], [1.0, 0.0]]), np.array([[-1.0 / inertia],
                                                                        [0.0]]), h)
    return P[0, 0], G[0, 0], P[1, 0] / h, G[1, 0] / h


def _drivetrain_coefficients(lin: Linearisation, R: float, h: float):
    """(P, G, a, Z): the drivetrain x = (theta, w) over h with the hub speed u held,
    x+ = P x + G u, and its step-mean shaft torque a x + Z u."""
    IL, k, c = lin.load_inertia, lin.stiffness, lin.damping
    Pa, Ga = _zoh(np.array([[0.0, -1.0, 0.0], [k / IL, -(c + R) / IL, 0.0],
                            [k, -c, 0.0]]), np.array([[1.0], [c / IL], [c]]), h)
    return Pa[:2, :2], Ga[:2], Pa[2, :2] / h, Ga[2, 0] / h


def hub_model_matrix(lin: Linearisation, D: float, R: float, h: float,
                     D_model: float | None = None) -> np.ndarray:
    """The coupled one-step map of the hub-model coupling (module docstring), z = (w_h,
    theta, w, T); the same for Jacobi and Gauss-Seidel masters.  ``D_model``: the slip damping
    the drivetrain's hub model uses, when it differs from the hub's (a lagging or wrong
    estimate; default: exact)."""
    p, g, m_w, m_T = _hub_coefficients(lin.hub_inertia, D, h)
    D_model = D if D_model is None else D_model
    pm, gm, m_wm, m_Tm = _hub_coefficients(lin.hub_inertia, D_model, h)
    Pd, Gd, a, Z = _drivetrain_coefficients(lin, R, h)
    e = np.eye(4)
    M = np.zeros((4, 4))
    M[0] = p * e[0] + g * e[3]
    u = m_wm * e[0] + m_Tm * e[3]  # the mean hub speed the drivetrain holds
    M[1:3] = np.hstack([np.zeros((2, 1)), Pd, np.zeros((2, 1))]) + Gd @ u[None, :]
    hub_end = pm * e[0] + gm * e[3]  # the hub at t_n+1 as the drivetrain sees it
    M[3] = (a @ M[1:3] + Z * m_wm * hub_end) / (1.0 - Z * m_Tm)
    return M


def step_matrix(method: str, lin: Linearisation, D: float, R: float, h: float) -> np.ndarray:
    """The coupled one-step map M of ``method`` (z = (w_h, theta, w, T_held)).

    ``T_held`` is the drivetrain's torque output the clutch holds over its next step: the
    step mean ``int T dt / h`` of the last drivetrain step (``lin.mean_torque``, the
    ``torque_mean`` output the ssd connects) or the shaft torque at its end (``torque``).
    """
    if method not in MASTERS:
        raise ValueError(f"master {method!r} is not one of {', '.join(MASTERS)}")
    if lin.hub_model:  # every master: the same map (module docstring)
        return hub_model_matrix(lin, D, R, h)
    Ih, IL, k, c = lin.hub_inertia, lin.load_inertia, lin.stiffness, lin.damping
    Pc, Gc = _zoh(np.array([[-D / Ih]]), np.array([[-1.0 / Ih]]), h)
    # the drivetrain (theta, w) with the impulse J' = k theta - c w + c u (J = 0 at t_n)
    Pa, Ga = _zoh(np.array([[0.0, -1.0, 0.0], [k / IL, -(c + R) / IL, 0.0],
                            [k, -c, 0.0]]), np.array([[1.0], [c / IL], [c]]), h)
    Pd, Gd = Pa[:2, :2], Ga[:2]
    if lin.mean_torque:  # T_held+ = J(t_n+1) / h
        t_state, t_input = Pa[2, :2] / h, Ga[2, 0] / h
    else:  # T_held+ = k theta+ - c w+ + c u
        kc = np.array([k, -c])
        t_state, t_input = kc @ Pd, float(kc @ Gd[:, 0]) + c
    pc, gc = Pc[0, 0], Gc[0, 0]
    e_wh = np.array([1.0, 0.0, 0.0, 0.0])
    e_held = np.array([0.0, 0.0, 0.0, 1.0])
    drive = np.hstack([np.zeros((2, 1)), Pd, np.zeros((2, 1))])  # xd+ without the input
    held_of_state = np.hstack([[0.0], t_state, [0.0]])  # T_held+ without the input
    M = np.zeros((4, 4))
    if method == "jacobi":  # the drivetrain holds w_h(t_n)
        M[0] = pc * e_wh + gc * e_held
        hub = e_wh
    elif method == "gauss-seidel":  # clutch first: the drivetrain holds w_h(t_n+1)
        M[0] = pc * e_wh + gc * e_held
        hub = M[0]
    elif method == "implicit":
        # x = T_held+ = held_of_state z + t_input wh+,  wh+ = pc wh + gc x
        x_row = (held_of_state + t_input * pc * e_wh) / (1.0 - t_input * gc)
        M[0] = pc * e_wh + gc * x_row
        hub = M[0]
    else:
        raise ValueError(f"master {method!r} is not one of {', '.join(MASTERS)}")
    M[1:3] = drive + Gd @ hub[None, :]
    M[3] = held_of_state + t_input * hub
    return M


def spectral_radius(method: str, lin: Linearisation, h: float, D: float = 0.0,
                    R: float = 0.0) -> float:
    """max |eigenvalue| of the coupled step map."""
    return float(np.max(np.abs(np.linalg.eigvals(step_matrix(method, lin, D, R, h)))))


def worst_radius(method: str, lin: Linearisation, h: float) -> float:
    """The largest spectral radius over D_RANGE x R_RANGE (every operating state)."""
    return max(spectral_radius(method, lin, h, D, R) for D in D_RANGE for R in R_RANGE)


def is_stable(method: str, lin: Linearisation, h: float, tolerance: float = 1e-9) -> bool:
    """Every operating state of D_RANGE x R_RANGE has spectral radius <= 1 + tolerance
    (stops at the first that has not)."""
    return all(spectral_radius(method, lin, h, D, R) <= 1.0 + tolerance
               for D in D_RANGE for R in R_RANGE)


def largest_stable_step(method: str, lin: Linearisation, h_max: float = H_MAX,
                        tolerance: float = 1e-9) -> float:
    """The largest h (on a log grid from 1e-5 s to h_max, refined by bisection to 0.1 %) at
    which the worst spectral radius stays <= 1 + tolerance; h_max when every step tried is
    stable."""
    grid = np.logspace(-5, np.log10(h_max), 25)
    lo = hi = None
    for i, h in enumerate(grid):
        if not is_stable(method, lin, h, tolerance):
            if i == 0:
                return 0.0
            lo, hi = grid[i - 1], h
            break
    if lo is None:
        return float(h_max)
    while hi / lo > 1.001:
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if is_stable(method, lin, mid, tolerance) else (lo, mid)
    return float(lo)


def linearisation_of(system) -> Linearisation:
    """The Linearisation of a SystemDescription's bound values and of its connection to
    clutch.T_load (drivetrain.torque_coupling with the hub model connected, torque_mean or
    torque)."""
    source = system.source_of("clutch", "T_load")
    hub = (source is not None and source[1] == "torque_coupling"
           and system.source_of("drivetrain", "hub_inertia") is not None)
    return Linearisation(system.real("clutch", "I_f"), system.real("drivetrain", "I_load"),
                         system.real("drivetrain", "k_shaft"),
                         system.real("drivetrain", "c_shaft"),
                         mean_torque=source is None or source[1] != "torque", hub_model=hub)


def default_lin(hub_model: bool = True) -> Linearisation:
    """The Linearisation of the default system (default clutch set and driveline)."""
    from wetclutch_core.cosim.driveline import DrivelineParameters
    from wetclutch_core.parameters import load_parameters

    driveline, clutch = DrivelineParameters(), load_parameters()
    return Linearisation(driveline.hub_inertia, driveline.load_inertia(clutch),
                         driveline.shaft_stiffness, driveline.shaft_damping,
                         hub_model=hub_model)


def continuous_matrix(lin: Linearisation, D: float, R: float) -> np.ndarray:
    """The physical (uncoupled-in-time) system x' = A x, x = (w_h, theta, w): the hub
    ``I_h w_h' = -D w_h - T``, the shaft ``theta' = w_h - w``, ``T = k theta + c (w_h - w)``,
    the load ``I_L w' = T - R w``."""
    Ih, IL, k, c = lin.hub_inertia, lin.load_inertia, lin.stiffness, lin.damping
    return np.array([[-(D + c) / Ih, -k / Ih, c / Ih],
                     [1.0, 0.0, -1.0],
                     [c / IL, k / IL, -(c + R) / IL]])


def fastest_mode(lin: Linearisation) -> tuple[float, float, float]:
    """(omega_d [rad/s], D, R): the largest damped frequency of the physical system over
    D_RANGE x R_RANGE and the operating state that has it (with the defaults: the hub and the
    load both free, D = R = 0, the shaft's free-free mode sqrt(k (1/I_h + 1/I_L)) damped)."""
    return max((float(np.max(np.abs(np.linalg.eigvals(continuous_matrix(lin, D, R)).imag))),
                D, R) for D in D_RANGE for R in R_RANGE)


def sampling_limit(lin: Linearisation) -> float:
    """pi / omega_d of :func:`fastest_mode` [s]: the largest step whose communication grid
    still resolves the system's fastest mode (half a period per step, the Nyquist limit).

    The linear spectral radius is not the whole story: each FMU predicts the other over a step
    from its linearisation at the step's start, and while the clutch is open the load sticks
    and slips (d(T_r sgn)/dw jumps between T_r/eps and 0 within a step once the shaft torque
    passes T_r).  Beyond this limit the exchanged torque is an alias of the shaft's mode and the
    prediction error at the stick-slip transitions feeds it: measured in libcosim, the
    open-clutch load swings +-13 rad/s from 17.5 ms and the energy account drifts by 2 % of
    the input work at 20 ms (docs/COSIMULATION.md, "The step limit")."""
    return float(np.pi / fastest_mode(lin)[0])


@functools.lru_cache(maxsize=1)
def default_step_limits() -> dict[str, float]:
    """The largest steps of the default system [s] the coupling supports, with the hub model
    and with the hub speed alone: the smaller of the largest Jacobi-stable step of the
    linearisation and :func:`sampling_limit` (what build_fmu.py writes into the drivetrain
    FMU and into the .ssp's clutch FMU, which refuse a larger step with fmi2Error)."""
    hub, speed = default_lin(True), default_lin(False)
    return {"max_step_hub_model": min(largest_stable_step("jacobi", hub), sampling_limit(hub)),
            "max_step_speed_only": min(largest_stable_step("jacobi", speed),
                                       sampling_limit(speed))}


def rigid_coupling_bound(inertia: float, slip_stiffness: float) -> float:
    """The old torque/speed interface (clutch in external-speed mode, the whole shaft in the
    drivetrain FMU): explicit exchange is stable only for h < 2 I_f / (dT/d slip) [s]."""
    return 2.0 * inertia / slip_stiffness
