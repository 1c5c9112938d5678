"""Wave springs, return spring and piston stop (MODEL.md 2, paper Eq. 3)."""

import math

from numba import njit


def wave_spring_stiffness(k: float, E: float, b: float, delta: float, N: float,
                          D_M: float) -> float:
    """Paper Eq. 3: k_s = 16 k E b delta^3 N^4 / (pi^3 D_M^3) [N/m].

    k correction factor, E Young's modulus [Pa], b width [m], delta thickness [m], N number of
    waves, D_M mean diameter [m].
    """
    return 16.0 * k * E * b * delta**3 * N**4 / (math.pi**3 * D_M**3)


#: the single-turn wave spring paper_table1 assumes for Eq. 3 (MODEL.md 2 [assumed]): k, E [Pa],
#: width b [m], thickness delta [m], waves N, mean diameter D_M [m]; k_s = 5.42e5 N/m
TABLE1_WAVE_SPRING = {"k": 1.0, "E": 206e9, "b": 8e-3, "delta": 1.5e-3, "N": 6, "D_M": 0.19}
#: the lowest tensile strength of hardened and tempered carbon spring steel (SAE 1070-1095
#: flat wire) [Pa]: a single-turn wave spring's operating stress must stay below it
SPRING_STEEL_TENSILE_MIN = 1.4e9
#: the manufacturers' multiple-wave factor K of single-turn wave springs by waves per turn:
#: (upper end of the range of N, K)
WAVE_FACTORS = ((4.0, 3.88), (6.5, 2.90), (9.5, 2.30), (math.inf, 2.13))


def eq3_thickness(k_s: float, k: float, E: float, b: float, N: float, D_M: float) -> float:
    """Eq. 3 solved for the thickness: delta = (k_s pi^3 D_M^3 / (16 k E b N^4))^(1/3) [m]."""
    return (k_s * math.pi**3 * D_M**3 / (16.0 * k * E * b * N**4)) ** (1.0 / 3.0)


def single_turn_rate(E: float, b: float, delta: float, N: float, D_M: float) -> float:
    """The spring manufacturers' rate of a single-turn wave spring [N/m] (the Smalley and Rotor
    Clip design formula, the deflection f = P K D_M^3 ID / (E b delta^3 N^4 OD) inverted):
    k = E b delta^3 N^4 OD / (K D_M^3 ID), OD = D_M + b, ID = D_M - b, K of :data:`WAVE_FACTORS`.
    For paper_table1's spring it is 0.73 of Eq. 3 at k = 1."""
    K = next(factor for top, factor in WAVE_FACTORS if N <= top)
    return E * b * delta**3 * N**4 * (D_M + b) / (K * D_M**3 * (D_M - b))


def single_turn_thickness(k_s: float, E: float, b: float, N: float, D_M: float) -> float:
    """:func:`single_turn_rate` solved for the thickness delta [m] that gives the rate k_s."""
    return (k_s / single_turn_rate(E, b, 1.0, N, D_M)) ** (1.0 / 3.0)


def single_turn_stress(force: float, b: float, delta: float, N: float, D_M: float) -> float:
    """Operating (bending) stress of a single-turn wave spring under ``force`` [Pa]:
    S = 3 pi P D_M / (4 b delta^2 N^2) (the manufacturers' design formula)."""
    return 3.0 * math.pi * force * D_M / (4.0 * b * delta**2 * N**2)


@njit(cache=True)
def softplus(z: float) -> tuple:
    """ln(1 + e^z) and its derivative, the logistic function (overflow-safe)."""
    if z > 35.0:
        return z, 1.0
    if z < -35.0:
        e = math.exp(z)
        return e, e
    e = math.exp(z)
    return math.log1p(e), e / (1.0 + e)


@njit(cache=True)
def wave_spring_force(compression: float, k_s: float, smoothing: float) -> tuple:
    """Push-apart force of a wave spring that cannot pull (MODEL.md 2), smoothed:

    F = k_s * delta * softplus(compression / delta)  ->  k_s * max(compression, 0) as delta -> 0.

    The smoothing length delta [assumed] keeps a relaxed spring (compression ~ 0, where the
    separated pack comes to rest) on a smooth law instead of a kink the stepper would chatter
    on.  Returns (force, dforce/dcompression).
    """
    sp, logistic = softplus(compression / smoothing)
    return k_s * smoothing * sp, k_s * logistic


@njit(cache=True)
def return_spring_force(x0: float, k_r: float, preload: float) -> tuple:
    """Force on the piston from the return spring, -(preload + k_r x0) (MODEL.md 2)."""
    return -(preload + k_r * x0), -k_r


@njit(cache=True)
def piston_stop_force(x0: float, v0: float, stiffness: float, damping: float,
                      smoothing: float) -> tuple:
    """Hard retraction stop at x0 = 0: a stiff one-sided spring-damper (MODEL.md 2 [assumed]).

    F = max(0, k delta softplus(-x0/delta) - c v0 a),  a = logistic(-x0/delta),
    i.e. k max(-x0, 0) - c v0 [x0 < 0] as delta -> 0; it pushes and never pulls.  The smoothing
    length delta keeps the piston resting on the stop on a smooth law.
    Returns (F, dF/dx0, dF/dv0).
    """
    sp, a = softplus(-x0 / smoothing)
    F = stiffness * smoothing * sp - damping * v0 * a
    if F <= 0.0:
        return 0.0, 0.0, 0.0
    da_dx0 = -a * (1.0 - a) / smoothing
    return F, -stiffness * a - damping * v0 * da_dx0, -damping * a
