"""Pressure dependence of the friction coefficient (MODEL.md 11c): a factor on any law of 5.

    f_c = f_law(T, v, p_e) * g(p_e),   g(p_e) = ((p_e + p_ref) / (P_N + p_ref))^(-a)

p_e the mean asperity pressure A_red C p_c [Pa]; P_N = 1 MPa the contact pressure at which the
law's coefficients are meant (the clamp pressures of the paper's study are 0.5-1.5 MPa), so
g(P_N) = 1 whatever a: f_s and f_d keep their meaning.  a = 0 (the default) gives g = 1:
MODEL.md 5 exactly.  For p_e >> p_ref the asperity friction torque T_c ~ p_e f_c ~ p_e^(1 - a):
a clamp force 30 % higher raises the slipping torque by only about 30 (1 - a) %, which is what
the paper's Table 3 implies (slipping torque ~436 + 87 p[MPa] N m).  g stays finite at p_e = 0
(f_c(v -> 0) > 0, the clutch can lock) and p_e g(p_e) rises with p_e for a < 1.

Bounds: a in 0..0.8 (MODEL.md 11c: the paper's own pin-on-disc fit, Eq. 16, carries the load
power (28.3 p_e)^-0.4 in its first term; 0.8 is twice that); p_ref in 1e4..2e6 Pa (below the
0.5-1.5 MPa clamp pressures of the study, above the ~10 kPa a drag-level contact carries).
"""

from numba import njit

#: contact pressure at which the friction law's coefficients hold, g(P_N) = 1 [Pa]
P_N = 1.0e6


@njit(cache=True)
def pressure_factor(p_e: float, exponent: float, p_ref: float, sharpness: float = 1.0) -> tuple:
    """(g, dg/dp_e) with g = ((max(p_e, 0) + p_ref) / (P_N + p_ref))^(-exponent) for m = 1,
    and the knee form g = ((P_N^m + p_ref^m) / (p_e^m + p_ref^m))^(a/m) for a sharpness m > 1.

    The knee form keeps the same limits (g(P_N) = 1, g ~ p_e^-a for p_e >> p_ref, finite at
    p_e = 0) but turns from constant to the power law within a narrower band around p_ref, so
    that a strong exponent over the clamp pressures of the study (0.5-2 MPa) no longer makes
    f_c run away at light contact (f_c <= 0.3, MODEL.md 5).  m in 1..4: the transition from a
    load-independent to a falling coefficient of paper-based linings is over a factor ~2-4 in
    pressure (MODEL.md 11c; m = 4 narrows it to ~1.4x either side of p_ref).
    """
    if exponent == 0.0:
        return 1.0, 0.0
    p = max(p_e, 0.0)
    if sharpness == 1.0:
        base = (p + p_ref) / (P_N + p_ref)
        g = base ** (-exponent)
        return g, -exponent * g / (p + p_ref)
    m = sharpness
    pm = p**m
    denom = pm + p_ref**m
    g = ((P_N**m + p_ref**m) / denom) ** (exponent / m)
    dpm = m * p ** (m - 1.0) if p > 0.0 else 0.0
    return g, -exponent / m * g * dpm / denom
