"""Each physics kernel against an independent result (quadrature, ODE solution, definition)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_bvp

from wetclutch_core import load_parameters
from wetclutch_core.model import Slot, pack_parameters
from wetclutch_core.parameters import FRICTION_LAWS
from wetclutch_core.physics.contact import (
    asperity_pressure,
    contact_pressure,
    contact_pressure_coefficient,
    contact_ratio_coefficient,
    gaussian_moment_2,
)
from wetclutch_core.physics.film import annulus_factor, shear_torque_coefficient, squeeze_damping
from wetclutch_core.physics.friction import friction_coefficient, paper_fit_coefficient
from wetclutch_core.physics.spline import spline_friction
from wetclutch_core.physics.springs import (
    piston_stop_force,
    wave_spring_force,
    wave_spring_stiffness,
)
from wetclutch_core.physics.viscosity import roelands_viscosity

P1 = load_parameters("paper_table1")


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
    coef = contact_pressure_coefficient(P1.E_eq, P1.asperity_density, P1.asperity_radius,
                                        P1.sigma)
    K_E = coef / 4.4086e-5
    pc, _ = contact_pressure(H, coef)
    F52 = quad(lambda s: (s - H) ** 2.5 * gaussian(s), H, np.inf)[0]
    assert pc / K_E == pytest.approx(F52, rel=0.10)


@pytest.mark.parametrize("H", [5.0, 20.0, 38.5, 38.6, 60.0, 1e3])
def test_gaussian_moment_never_goes_negative_far_from_contact(H):
    F2, dF2 = gaussian_moment_2(H)
    assert F2 >= 0.0 and dF2 <= 0.0


def test_contact_vanishes_beyond_four_sigma_and_is_capped():
    coef = contact_pressure_coefficient(P1.E_eq, P1.asperity_density, P1.asperity_radius,
                                        P1.sigma)
    ratio = contact_ratio_coefficient(P1.gamma_deform, P1.asperity_density, P1.asperity_radius,
                                      P1.sigma)
    assert contact_pressure(4.0, coef) == (0.0, 0.0)
    P, _, s, _ = asperity_pressure(-3 * P1.sigma, P1.sigma, coef, ratio, P1.A_red)
    assert s == 1.0 and P > 0  # 1 - A_red C >= 0 (MODEL.md 4)


@pytest.mark.parametrize("h_um", [2.0, 8.0, 15.0, 30.0])
def test_asperity_pressure_derivatives_match_differences(h_um):
    coef = contact_pressure_coefficient(P1.E_eq, P1.asperity_density, P1.asperity_radius,
                                        P1.sigma)
    ratio = contact_ratio_coefficient(P1.gamma_deform, P1.asperity_density, P1.asperity_radius,
                                      P1.sigma)
    h, dh = h_um * 1e-6, 1e-11
    P, dP, s, ds = asperity_pressure(h, P1.sigma, coef, ratio, P1.A_red)
    Pp, _, sp, _ = asperity_pressure(h + dh, P1.sigma, coef, ratio, P1.A_red)
    Pm, _, sm, _ = asperity_pressure(h - dh, P1.sigma, coef, ratio, P1.A_red)
    assert dP == pytest.approx((Pp - Pm) / (2 * dh), rel=1e-5, abs=1e-3)
    assert ds == pytest.approx((sp - sm) / (2 * dh), rel=1e-5, abs=1e-3)


# --- squeeze film (MODEL.md 3) ---------------------------------------------------------------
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
    coef = contact_pressure_coefficient(P1.E_eq, P1.asperity_density, P1.asperity_radius,
                                        P1.sigma)
    ratio = contact_ratio_coefficient(P1.gamma_deform, P1.asperity_density, P1.asperity_radius,
                                      P1.sigma)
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
def test_roelands_gives_eta0_at_reference_and_5cst_at_100c():
    assert roelands_viscosity(P1.T_0, 0.0, P1.eta_0, P1.T_0) == pytest.approx(P1.eta_0)
    nu_100 = roelands_viscosity(373.15, 0.0, P1.eta_0, P1.T_0) / P1.rho * 1e6
    assert 4.5 < nu_100 < 6.0  # a 5 cSt turbine oil (MODEL.md 6)
    hot = roelands_viscosity(358.15, 0.0, P1.eta_0, P1.T_0)
    cold = roelands_viscosity(298.15, 0.0, P1.eta_0, P1.T_0)
    assert cold > P1.eta_0 > hot
    assert roelands_viscosity(P1.T_0, 5e6, P1.eta_0, P1.T_0) > P1.eta_0


# --- friction laws (MODEL.md 5) ----------------------------------------------------------------
@pytest.mark.parametrize("law", list(FRICTION_LAWS))
def test_friction_laws_stay_in_the_envelope_and_can_lock(law):
    P = pack_parameters(P1.replace(friction_law=law))
    coeffs = P[Slot.friction_coefficients:]
    grid = [(T, v, pe) for T in np.linspace(293.15, 393.15, 11) for v in np.linspace(0, 30, 31)
            for pe in np.linspace(0, 5e6, 11)]
    values = np.array([friction_coefficient(coeffs, T, v, pe) for T, v, pe in grid])
    assert values.min() >= 0.01 and values.max() <= 0.3
    for T in (293.15, 343.15, 393.15):
        for pe in (0.0, 1e6, 5e6):
            assert friction_coefficient(coeffs, T, 0.0, pe) > 0.0


def test_paper_fit_is_smooth_at_zero_speed_and_pressure():
    f0 = paper_fit_coefficient(313.15, 0.0, 0.0)
    assert paper_fit_coefficient(313.15, 1e-9, 1e-3) == pytest.approx(f0, rel=1e-6)


# --- springs, stop, spline (MODEL.md 2) ------------------------------------------------------
def test_wave_spring_default_is_eq3_with_the_documented_spring():
    """paper_table1 documents k=1, E=206 GPa, b=8 mm, delta=1.5 mm, N=6, D_M=0.19 m."""
    assert P1.k_s == pytest.approx(wave_spring_stiffness(1.0, 206e9, 8e-3, 1.5e-3, 6, 0.19))


def test_wave_spring_cannot_pull_and_stop_cannot_pull():
    delta = 1e-6
    assert wave_spring_force(-1e-4, 1e5, delta)[0] < 1e-30  # extended: no pull
    assert wave_spring_force(1e-4, 1e5, delta)[0] == pytest.approx(10.0, rel=1e-6)
    assert wave_spring_force(0.0, 1e5, delta)[0] == pytest.approx(1e5 * delta * math.log(2))
    assert piston_stop_force(1e-5, 0.0, 1e9, 1e5, 1e-7)[0] < 1e-30  # off the stop
    assert piston_stop_force(-1e-5, 0.0, 1e9, 1e5, 1e-7)[0] == pytest.approx(1e4, rel=1e-6)
    assert piston_stop_force(-1e-6, 1.0, 1e9, 1e5, 1e-7)[0] == 0.0  # leaving fast: no pull


@pytest.mark.parametrize("x", [-3e-6, -1e-7, 0.0, 2e-7, 5e-6])
def test_smoothed_one_sided_laws_have_consistent_slopes(x):
    F, dF = wave_spring_force(x, 1e5, 1e-6)
    dx = 1e-10
    num = (wave_spring_force(x + dx, 1e5, 1e-6)[0] - wave_spring_force(x - dx, 1e5, 1e-6)[0])
    assert dF == pytest.approx(num / (2 * dx), rel=1e-5, abs=1e-6)
    F, dFx, dFv = piston_stop_force(x, -1e-3, 1e9, 1e5, 1e-7)
    fx = [piston_stop_force(x + s * dx, -1e-3, 1e9, 1e5, 1e-7)[0] for s in (1, -1)]
    fv = [piston_stop_force(x, -1e-3 + s * 1e-7, 1e9, 1e5, 1e-7)[0] for s in (1, -1)]
    assert dFx == pytest.approx((fx[0] - fx[1]) / (2 * dx), rel=1e-4, abs=1e-3)
    assert dFv == pytest.approx((fv[0] - fv[1]) / 2e-7, rel=1e-4, abs=1e-3)


def test_spline_friction_opposes_motion_and_scales_with_torque():
    F, dF_dv, _ = spline_friction(1e-3, 100.0, 0.1, 0.1, math.cos(math.pi / 6), 1e-4)
    assert F == pytest.approx(0.1 * 100 / (0.1 * math.cos(math.pi / 6)), rel=1e-6)
    assert spline_friction(-1e-3, 100.0, 0.1, 0.1, 0.866, 1e-4)[0] < 0
    assert spline_friction(1e-3, -100.0, 0.1, 0.1, 0.866, 1e-4)[0] > 0  # |T|
    assert dF_dv >= 0
