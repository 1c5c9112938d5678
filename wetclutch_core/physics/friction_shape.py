"""Pressure dependence of the friction coefficient (MODEL.md 11c): a factor on any law of 5.

    f_c = f_law(T, v, p_e) * g(p_e),   g(p_e) = (1 + p_e / p_ref)^(-a)

p_e the mean asperity pressure A_red C p_c [Pa].  a = 0 (the default) gives g = 1: MODEL.md 5
exactly.  For p_e >> p_ref the asperity friction torque T_c ~ p_e f_c ~ p_e^(1 - a): a clamp
force that grows by 30 % raises the slipping torque by only 30 (1 - a) %, which is what the
paper's Table 3 implies (slipping torque ~436 + 87 p[MPa] N m).  g(0) = 1 keeps f_c(p_e -> 0)
finite and > 0 (the clutch can lock).

Bounds: a in 0..0.8 (MODEL.md 11c: the paper's own pin-on-disc fit, Eq. 16, carries the load
power (28.3 p_e)^-0.4 in its first term; 0.8 is twice that); p_ref in 1e4..2e6 Pa (below the
0.5-1.5 MPa clamp pressures of the study, above the ~10 kPa a drag-level contact carries).
"""

from numba import njit


@njit(cache=True)
def pressure_factor(p_e: float, exponent: float, p_ref: float) -> tuple:
    """(g, dg/dp_e) with g = (1 + max(p_e, 0)/p_ref)^(-exponent); g = 1 when exponent = 0."""
    if exponent == 0.0:
        return 1.0, 0.0
    if p_e <= 0.0:
        return 1.0, -exponent / p_ref
    base = 1.0 + p_e / p_ref
    g = base ** (-exponent)
    return g, -exponent * g / (base * p_ref)
