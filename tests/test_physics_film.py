"""Squeeze film and film shear (physics/film.py, MODEL.md 3, 5)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_bvp

from wetclutch_core import load_parameters
from wetclutch_core.model import Slot, pack_parameters
from wetclutch_core.physics.contact import (
    asperity_pressure,
)
from wetclutch_core.physics.film import annulus_factor, shear_torque_coefficient, squeeze_damping

P1 = load_parameters("paper_table1")
#: the contact coefficients of Table 1 as the kernels get them (model.pack_parameters)
COEF, RATIO = (float(pack_parameters(P1)[Slot[name]])
               for name in ("contact_pressure_coefficient", "contact_ratio_coefficient"))


def _film_force_by_quadrature(h, hdot, eta, s, permeability_term, H_min):
    """Solve (1/r) d/dr[r phi_r (h^3 + 12 psi d_m) dp/dr] = 12 eta dh_T/dt numerically (p = 0 at
    R_i, R_o), then integrate (1 - s) p over the annulus."""
    H = h / P1.sigma
    phi_r = 1 - 0.9 * math.exp(-0.56 * max(H, H_min))
    G = phi_r * (h**3 + permeability_term)
    dhT = 0.5 * (1 + math.erf(H / math.sqrt(2))) * hdot

    # the problem is linear: solve (1/r)(r q')' = 1 for q = p G / (12 eta dh_T/dt)
    def ode(r, u):  # u = [q, r dq/dr]
        return np.vstack([u[1] / r, r])

    r = np.linspace(P1.R_i, P1.R_o, 50)
    sol = solve_bvp(ode, lambda a, b: np.array([a[0], b[0]]), r, np.zeros((2, r.size)),
                    tol=1e-10)
    assert sol.success
    scale = 12 * eta * dhT / G
    return (1 - s) * scale * quad(lambda rr: sol.sol(rr)[0] * 2 * math.pi * rr, P1.R_i,
                                  P1.R_o, epsabs=0, epsrel=1e-11)[0]


@pytest.mark.parametrize("h_um, permeable", [(5.0, True), (20.0, True), (200.0, True),
                                              (20.0, False), (3.0, False)])
def test_film_force_matches_quadrature(h_um, permeable):
    h, hdot, eta, s = h_um * 1e-6, -2e-4, 0.02, 0.3
    perm = 12 * P1.psi * P1.d_m if permeable else 0.0
    c, _ = squeeze_damping(h, s, 0.0, eta, P1.sigma, perm,
                           annulus_factor(P1.R_o, P1.R_i), P1.phi_r_H_min, P1.film_gap_floor)
    F_closed = -c * hdot
    F_numeric = _film_force_by_quadrature(h, hdot, eta, s, perm, P1.phi_r_H_min)
    assert F_closed > 0  # closing gap: repulsive
    assert F_closed == pytest.approx(F_numeric, rel=1e-6)


@pytest.mark.parametrize("h_um", [1.0, 6.0, 12.0, 40.0])
def test_film_damping_and_shear_derivatives_match_differences(h_um):
    coef, ratio = COEF, RATIO
    geometry = annulus_factor(P1.R_o, P1.R_i)
    perm = 12 * P1.psi * P1.d_m

    def c_of(h):
        _, _, s, ds = asperity_pressure(h, P1.sigma, coef, ratio, P1.A_red)
        return squeeze_damping(h, s, ds, 0.02, P1.sigma, perm, geometry, P1.phi_r_H_min,
                               P1.film_gap_floor)

    def k_of(h):
        _, _, s, ds = asperity_pressure(h, P1.sigma, coef, ratio, P1.A_red)
        return shear_torque_coefficient(h, s, ds, 0.02, 1.0, P1.R_o**4 - P1.R_i**4,
                                        P1.torque_gap_floor)

    h, dh = h_um * 1e-6, h_um * 1e-12
    for fn in (c_of, k_of):
        value, slope = fn(h)
        numeric = (fn(h + dh)[0] - fn(h - dh)[0]) / (2 * dh)
        assert slope == pytest.approx(numeric, rel=1e-5)
        assert value > 0


def test_gap_zero_without_lining_is_much_stiffer():
    geometry = annulus_factor(P1.R_o, P1.R_i)
    args = (0.0, 0.0, 0.02, P1.sigma)
    lined, _ = squeeze_damping(5e-6, *args, 12 * P1.psi * P1.d_m, geometry, 0.5, 1e-7)
    steel, _ = squeeze_damping(5e-6, *args, 0.0, geometry, 0.5, 1e-7)
    assert steel > 10 * lined


# --- viscosity (MODEL.md 6) ------------------------------------------------------------------
