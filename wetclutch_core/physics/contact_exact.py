"""Exact Greenwood-Tripp asperity pressure (MODEL.md 11e), blended with the paper's fit.

Extends MODEL.md 4 (paper Eq. 10): the fit 4.4086e-5 (4 - H)^6.804 of the Gaussian moment

    F_5/2(H) = (1 / sqrt(2 pi)) int_H^inf (s - H)^(5/2) exp(-s^2 / 2) ds

is 11 % low at H = 0, 4x low at H = 3 and zero for H >= 4.  This module tabulates F_5/2 once
at import (trapezoid rule in w, s = H + w^2, which removes the (s - H)^(3/2) end singularity;
relative error < 1e-9, tested against quadrature) and interpolates ln F_5/2 by cubic Hermite
splines with the exact slope d ln F_5/2 / dH = -(5/2) F_3/2 / F_5/2.  The pressure is

    p_c = K E' [ (1 - w) 4.4086e-5 (4 - H)^6.804 + w F_5/2(H) ]

w = 0 (the default) is the paper's fit exactly; w = 1 the exact integral (intermediate values
only keep the switch continuous for a search).  Bounds 0..1 by construction; source of the exact
form: Greenwood & Tripp, Proc. IMechE 185 (1970) 625-633 (the paper's Eq. 10 is its fit).
"""

import math

import numpy as np
from numba import njit

from wetclutch_core.physics.contact import GT_COEFFICIENT, GT_EXPONENT, GT_H_MAX, load_share

H_LOW, H_HIGH, H_STEP = -4.0, 10.0, 0.02


def gaussian_moment(n: float, H: np.ndarray, points: int = 801, w_max: float = 8.0
                    ) -> np.ndarray:
    """F_n(H) = (1/sqrt(2 pi)) int_0^inf 2 w^(2n+1) exp(-(w^2 + H)^2 / 2) dw (trapezoid)."""
    w = np.linspace(0.0, w_max, points)
    f = 2.0 * w ** (2.0 * n + 1.0) * np.exp(-0.5 * (w * w + np.atleast_1d(H)[:, None]) ** 2)
    dw = w[1] - w[0]
    integral = dw * (f.sum(axis=1) - 0.5 * (f[:, 0] + f[:, -1]))  # trapezoid rule
    return integral / math.sqrt(2.0 * math.pi)


def _tables() -> tuple[np.ndarray, np.ndarray]:
    H = np.arange(H_LOW, H_HIGH + 0.5 * H_STEP, H_STEP)
    F52 = gaussian_moment(2.5, H)
    F32 = gaussian_moment(1.5, H)
    return np.log(F52), -2.5 * F32 / F52


LN_F52, DLN_F52 = _tables()


@njit(cache=True)
def gt_moment_exact(H: float) -> tuple:
    """(F_5/2(H), dF_5/2/dH) by cubic Hermite interpolation of ln F_5/2; 0 beyond H = 10."""
    if H >= H_HIGH:
        return 0.0, 0.0
    if H <= H_LOW:  # deep penetration: continue ln F linearly (never reached in practice)
        lnf = LN_F52[0] + DLN_F52[0] * (H - H_LOW)
        f = math.exp(lnf)
        return f, f * DLN_F52[0]
    x = (H - H_LOW) / H_STEP
    k = min(int(x), LN_F52.shape[0] - 2)
    t = x - k
    h = H_STEP
    y0, y1 = LN_F52[k], LN_F52[k + 1]
    m0, m1 = DLN_F52[k] * h, DLN_F52[k + 1] * h
    t2, t3 = t * t, t * t * t
    lnf = ((2 * t3 - 3 * t2 + 1) * y0 + (t3 - 2 * t2 + t) * m0 + (-2 * t3 + 3 * t2) * y1
           + (t3 - t2) * m1)
    dlnf = ((6 * t2 - 6 * t) * y0 + (3 * t2 - 4 * t + 1) * m0 + (-6 * t2 + 6 * t) * y1
            + (3 * t2 - 2 * t) * m1) / h
    f = math.exp(lnf)
    return f, f * dlnf


@njit(cache=True)
def asperity_pressure_blend(h: float, sigma: float, p_coefficient: float,
                            ratio_coefficient: float, A_red: float, weight: float) -> tuple:
    """As ``contact.asperity_pressure`` with p_c blended towards the exact F_5/2 by ``weight``.

    ``p_coefficient`` = K E' 4.4086e-5 (the packed coefficient of the fit).
    Returns (P, dP/dh, s, ds/dh), P = A_red C(H) p_c(H).
    """
    H = h / sigma
    if H < GT_H_MAX:
        base = GT_H_MAX - H
        fit = base**GT_EXPONENT
        dfit = -GT_EXPONENT * fit / base
    else:
        fit, dfit = 0.0, 0.0
    exact, dexact = gt_moment_exact(H)
    scale = 1.0 / GT_COEFFICIENT
    pc = p_coefficient * ((1.0 - weight) * fit + weight * scale * exact)
    dpc = p_coefficient * ((1.0 - weight) * dfit + weight * scale * dexact)
    s, ds = load_share(H, ratio_coefficient, A_red)
    return s * pc, (ds * pc + s * dpc) / sigma, s, ds / sigma
