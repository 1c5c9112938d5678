"""Asperity contact (physics/contact.py, MODEL.md 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from wetclutch_core import load_parameters
from wetclutch_core.model import Slot, pack_parameters
from wetclutch_core.physics.contact import (
    asperity_pressure,
    contact_pressure,
    gaussian_moment_2,
)

P1 = load_parameters("paper_table1")
#: the contact coefficients of Table 1 as the kernels get them (model.pack_parameters)
COEF, RATIO = (float(pack_parameters(P1)[Slot[name]])
               for name in ("contact_pressure_coefficient", "contact_ratio_coefficient"))


def gaussian(s):
    return np.exp(-0.5 * s * s) / math.sqrt(2 * math.pi)


# --- asperity contact (MODEL.md 4) ---------------------------------------------------------
@pytest.mark.parametrize("H", [-0.5, 0.0, 0.7, 1.5, 2.5, 3.9])
def test_contact_ratio_moment_matches_gaussian_quadrature(H):
    F2, dF2 = gaussian_moment_2(H)
    numeric = quad(lambda s: (s - H) ** 2 * gaussian(s), H, np.inf)[0]
    slope = -2 * quad(lambda s: (s - H) * gaussian(s), H, np.inf)[0]
    assert F2 == pytest.approx(numeric, rel=1e-9)
    assert dF2 == pytest.approx(slope, rel=1e-9)


@pytest.mark.parametrize("H", [0.5, 1.0, 1.5, 2.0])
def test_contact_pressure_is_greenwood_tripp_fit_of_the_gaussian(H):
    """p_c / (K E') approximates F_5/2(H) = int (s-H)^2.5 phi ds (the fit is within 10 %)."""
    coef = COEF
    K_E = coef / 4.4086e-5
    pc, _ = contact_pressure(H, coef)
    F52 = quad(lambda s: (s - H) ** 2.5 * gaussian(s), H, np.inf)[0]
    assert pc / K_E == pytest.approx(F52, rel=0.10)


@pytest.mark.parametrize("H", [5.0, 20.0, 38.5, 38.6, 60.0, 1e3])
def test_gaussian_moment_never_goes_negative_far_from_contact(H):
    F2, dF2 = gaussian_moment_2(H)
    assert F2 >= 0.0 and dF2 <= 0.0


def test_contact_vanishes_beyond_four_sigma_and_is_capped():
    coef, ratio = COEF, RATIO
    assert contact_pressure(4.0, coef) == (0.0, 0.0)
    P, _, s, _ = asperity_pressure(-3 * P1.sigma, P1.sigma, coef, ratio, P1.A_red)
    assert s == 1.0 and P > 0  # 1 - A_red C >= 0 (MODEL.md 4)


@pytest.mark.parametrize("h_um", [2.0, 8.0, 15.0, 30.0])
def test_asperity_pressure_derivatives_match_differences(h_um):
    coef, ratio = COEF, RATIO
    h, dh = h_um * 1e-6, 1e-11
    P, dP, s, ds = asperity_pressure(h, P1.sigma, coef, ratio, P1.A_red)
    Pp, _, sp, _ = asperity_pressure(h + dh, P1.sigma, coef, ratio, P1.A_red)
    Pm, _, sm, _ = asperity_pressure(h - dh, P1.sigma, coef, ratio, P1.A_red)
    assert dP == pytest.approx((Pp - Pm) / (2 * dh), rel=1e-5, abs=1e-3)
    assert ds == pytest.approx((sp - sm) / (2 * dh), rel=1e-5, abs=1e-3)


# --- squeeze film (MODEL.md 3) ---------------------------------------------------------------
