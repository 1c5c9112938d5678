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
"""

from __future__ import annotations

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
    #: The clutch holds the drivetrain's step-mean torque (``torque_mean``, the shipped
    #: connection) rather than its end-of-step ``torque``.
    mean_torque: bool = True


def _zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation x+ = Phi x + Gamma u of x' = A x + B u with u held over h."""
    from scipy.linalg import expm

    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    E = expm(block * h)
    return E[:n, :n], E[:n, n:]


def step_matrix(method: str, lin: Linearisation, D: float, R: float, h: float) -> np.ndarray:
    """The coupled one-step map M of ``method`` (z = (w_h, theta, w, T_held)).

    ``T_held`` is the drivetrain's torque output the clutch holds over its next step: the
    step mean ``int T dt / h`` of the last drivetrain step (``lin.mean_torque``, the
    ``torque_mean`` output the ssd connects) or the shaft torque at its end (``torque``).
    """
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


def largest_stable_step(method: str, lin: Linearisation, h_max: float = H_MAX,
                        tolerance: float = 1e-9) -> float:
    """The largest h (on a log grid from 1e-5 s to h_max, refined by bisection) at which the
    worst spectral radius stays <= 1 + tolerance; h_max when every step tried is stable."""
    grid = np.logspace(-5, np.log10(h_max), 41)
    stable = [worst_radius(method, lin, h) <= 1.0 + tolerance for h in grid]
    if all(stable):
        return float(h_max)
    first_bad = stable.index(False)
    if first_bad == 0:
        return 0.0
    lo, hi = grid[first_bad - 1], grid[first_bad]
    for _ in range(20):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if worst_radius(method, lin, mid) <= 1.0 + tolerance else (lo, mid)
    return float(lo)


def linearisation_of(system) -> Linearisation:
    """The Linearisation of a SystemDescription's bound values and of its connection to
    clutch.T_load (drivetrain.torque_mean or drivetrain.torque)."""
    source = system.source_of("clutch", "T_load")
    return Linearisation(system.real("clutch", "I_f"), system.real("drivetrain", "I_load"),
                         system.real("drivetrain", "k_shaft"),
                         system.real("drivetrain", "c_shaft"),
                         mean_torque=source is None or source[1] != "torque")


def rigid_coupling_bound(inertia: float, slip_stiffness: float) -> float:
    """The old torque/speed interface (clutch in external-speed mode, the whole shaft in the
    drivetrain FMU): explicit exchange is stable only for h < 2 I_f / (dT/d slip) [s]."""
    return 2.0 * inertia / slip_stiffness
