"""Hydrodynamic lift of grooved / wavy friction pairs (MODEL.md 11a), a film force per pair.

Extends MODEL.md 3 (gap force = asperity + squeeze film).  The non-groove land of a grooved
lining (A_red = 0.78) slides over the steel plate with a small wedge of height d between its
leading and trailing edge (land waviness, groove-edge chamfer).  Reynolds' equation for a
fixed-incline slider (Hamrock, Schmid & Jacobson, "Fundamentals of Machine Elements" /
"Fundamentals of Fluid Film Lubrication", ch. 8; Raimondi & Boyd 1955) gives the load of an
infinitely wide pad with outlet film h and inlet film h + d::

    W = 6 eta U B L^2 K(m) / h^2,   m = d / h,
    K(m) = [ln(1 + m) - 2 m / (2 + m)] / m^2          (max K = 0.0267 at m = 1.19)

This module uses it per friction pair with the pad geometry lumped into k_h = 6 K_max B L^2
(the bound of MODEL.md 11a) and the lubricated share 1 - s of the gap (s = A_red C)::

    F_h = k_h eta |v| (1 - s) K(d/h) / (K_max h^2),   v = (w1 - w2) r_m

For h << d, F_h ~ ln(d/h) / d^2 stays finite at contact; for h >> d, K ~ m/12 and
F_h ~ k_h eta |v| d / (12 K_max h^3): the lift fades as the gap opens (it does not push the
separated plates for seconds, unlike k_h / h^2).  k_h = 0 (the default) switches it off.

Bounds: k_h in 0..1e-4 m^3 (MODEL.md 11a: 6 K B L^2 with L = R_o - R_i, B = 2 pi r_m,
K = 0.01-0.03); d in 1..100 um: from the order of the lining's roughness (sigma = 8.4 um, Table 1)
to a fraction of a macro-groove's depth; micro-grooved paper-based linings whose groove depth
sets the friction level: Yagi et al., Tribology Online 10(5) 390-396, 2015, doi:10.2474/trol.10.390.
"""

import math

from numba import njit

#: maximum of K(m), at m = 1.1887 (the optimum fixed-incline pad)
K_MAX = 0.0267072
#: below this m the series of K(m) is used (the closed form cancels)
SERIES_M = 1e-2


@njit(cache=True)
def taper_load_factor(m: float) -> tuple:
    """K(m) = [ln(1+m) - 2m/(2+m)] / m^2 and dK/dm (series m/12 - m^2/8 + 11 m^3/80 near 0)."""
    if m < SERIES_M:
        K = m / 12.0 - m * m / 8.0 + 11.0 * m**3 / 80.0
        return K, 1.0 / 12.0 - m / 4.0 + 33.0 * m * m / 80.0
    num = math.log1p(m) - 2.0 * m / (2.0 + m)
    dnum = 1.0 / (1.0 + m) - 4.0 / (2.0 + m) ** 2
    return num / (m * m), dnum / (m * m) - 2.0 * num / (m * m * m)


@njit(cache=True)
def lift_force(h: float, s: float, ds_dh: float, eta: float, speed: float, k_h: float,
               depth: float, h_floor: float) -> tuple:
    """Lift F_h of the pair (positive pushes the plates apart), dF_h/dh and dF_h/d speed.

    ``speed`` = |v| >= 0 the sliding speed at the mean radius; h floored at ``h_floor``.
    """
    if k_h == 0.0:
        return 0.0, 0.0, 0.0
    dh_fac = 1.0
    if h < h_floor:
        h = h_floor
        dh_fac = 0.0
        ds_dh = 0.0
    m = depth / h
    K, dK_dm = taper_load_factor(m)
    shape = K / (K_MAX * h * h)
    dshape = (dK_dm * (-m / h) / (K_MAX * h * h) - 2.0 * shape / h)
    base = k_h * eta * (1.0 - s)
    F = base * speed * shape
    dF_dh = k_h * eta * speed * (-ds_dh * shape + (1.0 - s) * dshape)
    return F, dF_dh * dh_fac, base * shape
