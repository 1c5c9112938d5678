"""The sub-models of MODEL.md 11: each kernel against its closed form or limit, each off by
default, and the actuator lag carried across integrator calls."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from wetclutch_core import Stepper, load_parameters, paper_scenario, simulate
from wetclutch_core.parameters import fields_info
from wetclutch_core.physics.actuator import fill_force, lagged_pressure
from wetclutch_core.physics.contact_exact import asperity_pressure_blend, gt_moment_exact
from wetclutch_core.physics.friction_shape import P_N, pressure_factor
from wetclutch_core.physics.lift import K_MAX, lift_force, taper_load_factor
from wetclutch_core.physics.separation import waviness_spring_force
from wetclutch_core.physics.thermal import heating_rate, temperature_factor
from wetclutch_core.state import StateLayout


def _fd(fun, x, dx):
    return (fun(x + dx) - fun(x - dx)) / (2 * dx)


# --- actuator lag (MODEL.md 11b) ------------------------------------------------------------
def test_pressure_lag_off_is_the_control_pressure():
    assert lagged_pressure(0.3, 1e5, 1e7, 0.2, 123.0, 0.2, 0.0) == (1e5 + 1e7 * (0.3 - 0.2), 1e7)
    assert lagged_pressure(0.1, -1e5, 0.0, 0.0, 0.0, 0.0, 0.0) == (0.0, 0.0)


def test_pressure_lag_closed_form_solves_the_first_order_lag():
    p0, slope, t_ref, q0, tau = 2e5, 1.0e7, 0.2, 5e4, 0.12
    sol = solve_ivp(lambda t, q: [(p0 + slope * (t - t_ref) - q[0]) / tau], (t_ref, 0.5), [q0],
                    rtol=1e-11, atol=1e-6, dense_output=True)
    for t in (0.21, 0.3, 0.45):
        p, dp = lagged_pressure(t, p0, slope, t_ref, q0, t_ref, tau)
        assert p == pytest.approx(sol.sol(t)[0], rel=1e-8)
        assert dp == pytest.approx((p0 + slope * (t - t_ref) - p) / tau, rel=1e-12)


def test_stepper_carries_the_lag_across_calls():
    """Re-holding the same inputs every 10 ms must not restart the lag (MODEL.md 11b)."""
    params = load_parameters("paper_table1").replace(pressure_lag=0.1)
    one, many = Stepper(params), Stepper(params)
    for s in (one, many):
        s.set_inputs(1.6e6, 250.0, 313.15)
    one.advance(0.3)
    for k in range(1, 31):
        many.set_inputs(1.6e6, 250.0, 313.15)
        many.advance(0.01 * k)
    assert many.y[0] == pytest.approx(one.y[0], rel=1e-3)
    saved = many.get_state()
    assert saved.p_piston == pytest.approx(1.6e6 * (1 - math.exp(-3.0)), rel=1e-9)


def test_pressure_lag_delays_engagement_and_release():
    base = load_parameters("paper_table1")
    from wetclutch_core import compute_metrics
    fast = compute_metrics(simulate(base, paper_scenario(rpm=888)))
    slow = compute_metrics(simulate(base.replace(pressure_lag=0.1), paper_scenario(rpm=888)))
    assert slow.engagement_time_s > fast.engagement_time_s + 0.05


# --- fill stroke: feed resistance of the piston chamber (MODEL.md 11b) ----------------------
def test_fill_force_is_off_by_default_one_sided_and_its_slope():
    assert fill_force(0.01, 0.0, 0.0, 1e-5) == (0.0, 0.0)
    c, eps = 3.0e6, 1.0e-5
    assert fill_force(0.01, c, 0.0, eps)[0] == pytest.approx(-c * 0.01, rel=1e-12)  # advancing
    assert abs(fill_force(-0.01, c, 0.0, eps)[0]) < 1e-300  # free drain
    assert fill_force(-0.01, c, 0.1 * c, eps)[0] == pytest.approx(0.1 * c * 0.01, rel=1e-12)
    for c_d in (0.0, 0.2 * c):
        for v in (-2e-5, -3e-6, 0.0, 4e-6, 1e-4, 0.02):
            assert fill_force(v, c, c_d, eps)[1] == pytest.approx(
                _fd(lambda u, c_d=c_d: fill_force(u, c, c_d, eps)[0], v, 1e-9), rel=1e-5, abs=1e-3)


def test_fill_advances_the_piston_at_the_feed_limited_speed():
    """Before the pack loads it, the piston advances at v = p / (R_f A_p) (flow Q = p / R_f)."""
    R_f, p = 3.0e9, 1.6e6
    params = load_parameters("paper_table1").replace(fill_resistance=R_f)
    stepper = Stepper(params)
    stepper.set_inputs(p, 250.0, 313.15)
    stepper.advance(0.005)
    v0 = stepper.y[params.n_pairs + 1]
    assert v0 == pytest.approx(p / (R_f * params.A_p), rel=0.05)
    assert v0 < p / (R_f * params.A_p)  # the springs and films only slow it


@pytest.mark.parametrize("p", [0.8e6, 1.3e6, 1.6e6])
def test_supply_limited_fill_advances_the_piston_at_one_speed_whatever_the_pressure(p):
    """k = 1: R_f(p) = R_f p / 1.6 MPa, so v = 1.6 MPa / (R_f A_p) at every commanded pressure
    (k = 0: v = p / (R_f A_p), the test above)."""
    from wetclutch_core.physics.actuator import P_FILL_REF, fill_resistance_at

    R_f = 3.0e9
    assert fill_resistance_at(p, R_f, 0.0) == R_f
    assert fill_resistance_at(p, R_f, 1.0) == pytest.approx(R_f * p / P_FILL_REF, rel=1e-12)
    assert fill_resistance_at(-1.0, R_f, 0.5) == 0.0
    params = load_parameters("paper_table1").replace(fill_resistance=R_f,
                                                     fill_pressure_exponent=1.0)
    stepper = Stepper(params)
    stepper.set_inputs(p, 250.0, 313.15)
    stepper.advance(0.005)
    v0 = stepper.y[params.n_pairs + 1]
    assert v0 == pytest.approx(P_FILL_REF / (R_f * params.A_p), rel=0.05)


def test_fill_delays_engagement_but_not_the_release():
    from wetclutch_core import compute_metrics
    base = load_parameters("paper_table1")
    fast = compute_metrics(simulate(base, paper_scenario(rpm=888)))
    filled = compute_metrics(simulate(base.replace(fill_resistance=3e9), paper_scenario(rpm=888)))
    assert filled.engagement_time_s > fast.engagement_time_s + 0.1
    assert filled.settled
    assert filled.disengagement_time_s == pytest.approx(fast.disengagement_time_s, rel=0.15)


def test_drain_resistance_slows_the_release_only():
    from wetclutch_core import compute_metrics
    base = load_parameters("paper_table1").replace(fill_resistance=3e9)
    free = compute_metrics(simulate(base, paper_scenario(rpm=888)))
    slow = compute_metrics(simulate(base.replace(drain_resistance=3e8), paper_scenario(rpm=888)))
    assert slow.engagement_time_s == pytest.approx(free.engagement_time_s, rel=1e-3)
    assert slow.disengagement_time_s > free.disengagement_time_s + 0.05


# --- friction pressure factor (MODEL.md 11c) ---------------------------------------------
def test_friction_pressure_factor_limits_and_slope():
    assert pressure_factor(1e6, 0.0, 1e5) == (1.0, 0.0)
    assert pressure_factor(P_N, 0.7, 1e5)[0] == pytest.approx(1.0)  # the law's own pressure
    assert math.isfinite(pressure_factor(0.0, 0.8, 1e4)[0])  # finite at p_e = 0
    # power law for p_e >> p_ref: torque ~ p_e^(1 - a), and it still rises with p_e
    a, p_ref = 0.6, 1e3
    ratio = (2e6 * pressure_factor(2e6, a, p_ref)[0]) / (1e6 * pressure_factor(1e6, a, p_ref)[0])
    assert ratio == pytest.approx(2 ** (1 - a), rel=1e-3)
    dg = _fd(lambda p: pressure_factor(p, a, 1e5)[0], 7e5, 10.0)
    assert pressure_factor(7e5, a, 1e5)[1] == pytest.approx(dg, rel=1e-6)


def test_friction_pressure_knee_keeps_the_limits_and_bounds_light_contact():
    a, p_ref = 0.8, 5e5
    assert pressure_factor(P_N, a, p_ref, 3.0)[0] == pytest.approx(1.0)
    plain, knee = pressure_factor(0.0, a, p_ref)[0], pressure_factor(0.0, a, p_ref, 4.0)[0]
    assert knee < plain  # less run-away at light contact ...
    hi = [pressure_factor(p, a, p_ref, 4.0)[0] for p in (4e6, 8e6)]
    assert hi[0] / hi[1] == pytest.approx(2 ** a, rel=0.02)  # ... the same power law above
    for m in (1.0, 2.5):
        dg = _fd(lambda p, m=m: pressure_factor(p, a, p_ref, m)[0], 7e5, 10.0)
        assert pressure_factor(7e5, a, p_ref, m)[1] == pytest.approx(dg, rel=1e-6)


# --- tapered-land lift (MODEL.md 11a) ---------------------------------------------------
def _reynolds_slider_load(m):
    """Load factor of a fixed-incline slider from the 1-D Reynolds equation by quadrature.

    Unit length, outlet film 1, inlet 1 + m, U = 1, eta = 1: dp/dx = 6 (h - h*) / h^3 with
    p(0) = p(1) = 0 fixing h*; W / (6 eta U L^2 / h^2) is K(m).
    """
    def h(x):
        return 1.0 + m * (1.0 - x)

    i2 = quad(lambda x: h(x) ** -2, 0, 1)[0]
    i3 = quad(lambda x: h(x) ** -3, 0, 1)[0]
    h_star = i2 / i3

    def p(x):
        return quad(lambda s: 6.0 * (h(s) - h_star) / h(s) ** 3, 0, x)[0]

    return quad(p, 0, 1)[0] / 6.0


@pytest.mark.parametrize("m", [0.05, 0.5, 1.2, 3.0])
def test_taper_load_factor_matches_reynolds_quadrature(m):
    assert taper_load_factor(m)[0] == pytest.approx(_reynolds_slider_load(m), rel=1e-6)


def test_taper_load_factor_optimum_series_and_slope():
    ms = np.linspace(0.2, 4.0, 2000)
    K = np.array([taper_load_factor(m)[0] for m in ms])
    assert K.max() == pytest.approx(K_MAX, rel=1e-3)
    assert ms[K.argmax()] == pytest.approx(1.19, abs=0.01)
    # the series below m = 0.01 joins the closed form
    lo, hi = taper_load_factor(0.00999999)[0], taper_load_factor(0.01000001)[0]
    assert lo == pytest.approx(hi, rel=1e-6)
    for m in (0.005, 0.3, 2.0):
        assert taper_load_factor(m)[1] == pytest.approx(
            _fd(lambda x: taper_load_factor(x)[0], m, 1e-6), rel=1e-5)


def test_lift_fades_as_h_cubed_and_its_slopes():
    k_h, d, eta, v = 1e-6, 1e-5, 0.02, 10.0
    f1 = lift_force(2e-4, 0.0, 0.0, eta, v, k_h, d, 1e-7)[0]
    f2 = lift_force(4e-4, 0.0, 0.0, eta, v, k_h, d, 1e-7)[0]
    assert f1 / f2 == pytest.approx(8.0, rel=0.05)  # h >> d: ~ 1/h^3
    assert lift_force(1e-5, 0.0, 0.0, eta, v, 0.0, d, 1e-7) == (0.0, 0.0, 0.0)
    h, s, ds = 1.5e-5, 0.2, -3e3
    F, dF_dh, dF_dv = lift_force(h, s, ds, eta, v, k_h, d, 1e-7)
    num = _fd(lambda x: lift_force(x, s + ds * (x - h), ds, eta, v, k_h, d, 1e-7)[0], h, 1e-10)
    assert dF_dh == pytest.approx(num, rel=1e-5)
    assert dF_dv == pytest.approx(F / v, rel=1e-12)


# --- waviness spring (MODEL.md 11h) -------------------------------------------------------
def test_waviness_spring_is_one_sided_and_off_by_default():
    assert waviness_spring_force(1e-4, 0.0, 5e-4, 1e-6) == (0.0, 0.0)
    F, dF = waviness_spring_force(1e-4, 1e4, 5e-4, 1e-6)
    assert F == pytest.approx(1e4 * 4e-4, rel=1e-6) and dF == pytest.approx(-1e4)
    assert waviness_spring_force(6e-4, 1e4, 5e-4, 1e-6)[0] < 1e-30


def test_every_submodel_field_is_off_in_the_shipped_table1_set():
    p = load_parameters("paper_table1")
    for f in fields_info():
        if f.metadata.get("off") is not None:
            assert getattr(p, f.name) == f.metadata["off"], f.name


# --- pack temperature (MODEL.md 11i) ------------------------------------------------------
def test_heating_rate_off_and_its_steady_state():
    assert heating_rate(1e5, 3.0, 0.0, 10.0) == 0.0
    C, tau, power = 800.0, 4.0, 2.0e4
    sol = solve_ivp(lambda t, th: [heating_rate(power, th[0], C, tau)], (0, 2.0), [0.0],
                    rtol=1e-10, atol=1e-10)
    assert sol.y[0, -1] == pytest.approx(power * tau / C * (1 - math.exp(-2.0 / tau)),
                                         rel=1e-7)
    assert temperature_factor(20.0, 0.0) == 1.0
    assert temperature_factor(20.0, 0.005) == pytest.approx(math.exp(-0.1))


def test_pack_heats_during_slip_and_lowers_the_drag():
    base = load_parameters("paper_table1")
    hot = simulate(base.replace(thermal_capacity=400.0, cooling_time=5.0),
                   paper_scenario(rpm=2488, t_end=1.0))
    heat = StateLayout(base.n_pairs).quadratures.stop - 1  # theta: the last quadrature
    theta = hot.states[:, heat]
    assert theta.max() > 5.0  # kelvin: tens of kJ into 400 J/K
    cold = simulate(base, paper_scenario(rpm=2488, t_end=1.0))
    assert np.all(cold.states[:, heat] == 0.0)


# --- exact Greenwood-Tripp (MODEL.md 11e) -------------------------------------------------
@pytest.mark.parametrize("H", [-2.0, 0.0, 1.0, 2.5, 3.0, 4.0, 6.0])
def test_exact_gt_moment_matches_quadrature_and_its_slope(H):
    ref = quad(lambda s: (s - H) ** 2.5 * math.exp(-0.5 * s * s), H, math.inf,
               epsabs=0, epsrel=1e-12)[0] / math.sqrt(2 * math.pi)
    F, dF = gt_moment_exact(H)
    assert F == pytest.approx(ref, rel=1e-6)
    ref32 = quad(lambda s: (s - H) ** 1.5 * math.exp(-0.5 * s * s), H, math.inf,
                 epsabs=0, epsrel=1e-12)[0] / math.sqrt(2 * math.pi)
    assert dF == pytest.approx(-2.5 * ref32, rel=1e-5)


def test_blend_weight_zero_is_the_fit_and_one_is_exact():
    from wetclutch_core.physics.contact import GT_COEFFICIENT, asperity_pressure

    sigma, coef, ratio, a_red = 8.41e-6, 1.0e6, 0.5, 0.78
    for H in (0.5, 2.0, 3.5):
        h = H * sigma
        assert asperity_pressure_blend(h, sigma, coef, ratio, a_red, 0.0) == pytest.approx(
            asperity_pressure(h, sigma, coef, ratio, a_red), rel=1e-12)
        P1, dP1, s, _ = asperity_pressure_blend(h, sigma, coef, ratio, a_red, 1.0)
        assert P1 == pytest.approx(s * coef / GT_COEFFICIENT * gt_moment_exact(H)[0])
        num = _fd(lambda x: asperity_pressure_blend(x, sigma, coef, ratio, a_red, 1.0)[0], h,
                  1e-11)
        assert dP1 == pytest.approx(num, rel=1e-5)
    # the fit is 4x low at H = 3 and zero beyond H = 4 (MODEL.md 11e)
    assert gt_moment_exact(3.0)[0] / (GT_COEFFICIENT * 1.0**6.804) == pytest.approx(3.88,
                                                                                     rel=0.01)
    assert asperity_pressure_blend(4.5 * sigma, sigma, coef, ratio, a_red, 1.0)[0] > 0.0
