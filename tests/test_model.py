"""The assembled right-hand side: state layout, initial state and the analytic Jacobian."""

from __future__ import annotations

import numpy as np
import pytest

from wetclutch_core import load_parameters, paper_scenario, simulate
from wetclutch_core.interface import ShaftMode
from wetclutch_core.model import (
    WORKSPACE_ROWS,
    StateLayout,
    evaluate,
    initial_state,
    make_inputs,
    output_names,
    output_row,
    output_row_damping,
    pack_parameters,
)


def _rhs(y, U, P, t=0.0):
    n = int(P[0])
    ne = n + 1
    out = np.empty_like(y)
    evaluate(t, y, U, P, out, False, np.empty((ne, ne)), np.empty((ne, ne)), np.empty(ne),
             np.empty(ne), np.empty(WORKSPACE_ROWS * ne))
    return out


def _jacobian_blocks(y, U, P, t=0.0):
    n = int(P[0])
    ne = n + 1
    out = np.empty_like(y)
    Jvx, Jvv = np.empty((ne, ne)), np.empty((ne, ne))
    Jvw, Jwx = np.empty(ne), np.empty(ne)
    J_ww, _ = evaluate(t, y, U, P, out, True, Jvx, Jvv, Jvw, Jwx, np.empty(WORKSPACE_ROWS * ne))
    return Jvx, Jvv, Jvw, Jwx, J_ww


def _fd_jacobian(y, U, P, scales):
    f0 = _rhs(y, U, P)
    J = np.empty((y.size, y.size))
    for j in range(y.size):
        dy = 1e-6 * scales[j]
        yp, ym = y.copy(), y.copy()
        yp[j] += dy
        ym[j] -= dy
        J[:, j] = (_rhs(yp, U, P) - _rhs(ym, U, P)) / (2 * dy)
    return J, f0


def test_initial_state_has_the_papers_gaps(table1_params):
    p = table1_params
    y = initial_state(p)
    layout = StateLayout(p.n_pairs)
    x = np.append(y[layout.x], 0.0)
    gaps = p.h_o + x[1:] - x[:-1]
    assert gaps[0] == pytest.approx(p.h0_initial)
    assert gaps[1] == pytest.approx(p.h1_initial)
    assert np.allclose(gaps[2:], p.h_o)
    assert np.all(y[layout.v] == 0.0) and y[layout.omega_out] == 0.0


#: every sub-model of MODEL.md 11 switched on (their terms enter the analytic Jacobian too)
SUBMODELS_ON = dict(pressure_lag=0.08, friction_law="stribeck", friction_static=0.15,
                    friction_dynamic=0.07, stribeck_velocity=0.5,
                    friction_pressure_exponent=0.5, friction_pressure_reference=2e5,
                    friction_pressure_sharpness=2.5,
                    lift_coefficient=2e-6, lift_taper_depth=2e-5, waviness_stiffness=2e4,
                    waviness_free_height=4e-4, wave_spring_preload_length=2e-4,
                    thermal_capacity=500.0, cooling_time=5.0,
                    friction_temperature_coefficient=0.004, contact_exact_weight=1.0,
                    fill_resistance=3e9, drain_resistance=3e8, fill_pressure_exponent=0.7)


@pytest.mark.parametrize("submodels", [False, True], ids=["MODEL.md 1-8", "MODEL.md 11 on"])
@pytest.mark.parametrize("when", [0.30, 0.36, 2.2, 2.35])
def test_analytic_jacobian_matches_finite_differences(table1_params, when, submodels):
    """Every block the Rosenbrock solver uses agrees with central differences of f."""
    p = table1_params.replace(**SUBMODELS_ON) if submodels else table1_params
    result = simulate(p, paper_scenario(rpm=2488, t_end=when))
    y = result.states[-1].copy()
    layout = StateLayout(p.n_pairs)
    P = pack_parameters(p)
    U = make_inputs(float(result["p_control"][-1]), result.scenario.omega_in,
                    result.scenario.T_oil)
    scales = np.ones(y.size)
    scales[layout.x] = 1e-6
    scales[layout.v] = 1e-5
    scales[layout.omega_out] = 1.0  # 1e-6 rad/s: J_vw is small, keep round-off below it
    J, _ = _fd_jacobian(y, U, P, scales)
    Jvx, Jvv, Jvw, Jwx, J_ww = _jacobian_blocks(y, U, P)
    ix, iv, iw = layout.x, layout.v, layout.omega_out

    def close(analytic, numeric):
        scale = np.max(np.abs(numeric)) + 1e-30
        return np.max(np.abs(analytic - numeric)) / scale

    assert close(Jvx, J[iv, ix]) < 1e-3
    assert close(Jvv, J[iv, iv]) < 1e-3
    assert close(Jvw, J[iv, iw]) < 1e-3
    assert close(Jwx, J[iw, ix]) < 1e-3
    assert J_ww == pytest.approx(J[iw, iw], rel=1e-3, abs=1e-6 * abs(J[iw, iw]) + 1e-9)
    # x' = v exactly, and nothing depends on the energy quadratures; the pack temperature
    # (MODEL.md 11i, last quadrature) feeds back explicitly, outside the analytic blocks
    assert np.allclose(J[ix, iv], np.eye(p.n_pairs + 1))
    energy = slice(layout.quadratures.start, layout.quadratures.stop - 1)
    assert np.allclose(J[:, energy], 0.0)
    if not submodels:
        assert np.allclose(J[:, layout.quadratures], 0.0)


@pytest.mark.parametrize("submodels", [False, True], ids=["MODEL.md 1-8", "MODEL.md 11 on"])
@pytest.mark.parametrize("when", [0.30, 0.9, 2.35])
def test_output_row_damping_is_the_jacobians_slip_damping(table1_params, when, submodels):
    """The hub model's damping from the output pass equals -I_f J_ww of the full Jacobian in
    load-torque form, bit for bit, and the outputs are output_row's."""
    p = table1_params.replace(**SUBMODELS_ON) if submodels else table1_params
    result = simulate(p, paper_scenario(rpm=2488, t_end=when))
    y = result.states[-1].copy()
    P = pack_parameters(p)
    U = make_inputs(float(result["p_control"][-1]), result.scenario.omega_in,
                    result.scenario.T_oil, T_load=3.0, shaft_mode=ShaftMode.LOAD_TORQUE)
    _, _, _, _, J_ww = _jacobian_blocks(y, U, P, t=when)
    n_out = len(output_names(p.n_pairs))
    plain, with_damping = np.empty(n_out), np.empty(n_out)
    output_row(when, y, U, P, plain)
    damping = output_row_damping(when, y, U, P, with_damping, True)
    assert damping == -J_ww * p.I_f
    assert damping > 0.0  # slipping or locked, the pack resists a change of slip
    assert np.array_equal(plain, with_damping)
    assert output_row_damping(when, y, U, P, with_damping, False) == 0.0


def test_explicit_time_derivative_matches_finite_differences_in_t(table1_params):
    """The Rosenbrock stages need df/dt at fixed y: the pressure ramp's A_p dp/dt and, for a
    pressure-dependent feed resistance (MODEL.md 11b, k > 0), its -v s A_p^2 dR_f/dp dp/dt.
    The film viscosity's pressure term (Roelands, MODEL.md 6) also follows p(t) and is left
    out of df/dt (a ~2e-4 share); it is the same at k = 0 and k = 1 for the same state, so the
    difference between the two isolates the feed term."""
    supply = table1_params.replace(fill_resistance=3e9, fill_pressure_exponent=1.0)
    laminar = supply.replace(fill_pressure_exponent=0.0)
    result = simulate(supply, paper_scenario(rpm=2488, t_end=0.3))  # mid-ramp, piston advancing
    y = result.states[-1].copy()
    assert y[supply.n_pairs + 1] > 1e-3  # the piston moves: the feed term is active
    slope = supply.p_max_nominal / 0.15
    U = make_inputs(float(result["p_control"][-1]), result.scenario.omega_in,
                    result.scenario.T_oil, p_slope=slope, t_ref=0.3)
    ne = supply.n_pairs + 1
    work = (np.empty((ne, ne)), np.empty((ne, ne)), np.empty(ne), np.empty(ne),
            np.empty(WORKSPACE_ROWS * ne))

    def piston_acceleration(params, t):
        out = np.empty_like(y)
        _, dfdt = evaluate(t, y, U, pack_parameters(params), out, False, *work)
        return out[ne], dfdt

    def numeric(params, dt=1e-6):
        return (piston_acceleration(params, 0.3 + dt)[0]
                - piston_acceleration(params, 0.3 - dt)[0]) / (2 * dt)

    exact_laminar = piston_acceleration(laminar, 0.3)[1]
    exact_supply = piston_acceleration(supply, 0.3)[1]
    assert exact_laminar == pytest.approx(supply.A_p * slope / supply.m_p, rel=1e-12)
    assert exact_laminar == pytest.approx(numeric(laminar), rel=1e-3)
    assert exact_supply - exact_laminar == pytest.approx(numeric(supply) - numeric(laminar),
                                                         rel=1e-5)
    assert exact_supply < 0.5 * exact_laminar  # the feed resistance rises with p


@pytest.mark.parametrize("n_pairs", [1, 3, 16])
def test_any_number_of_pairs_runs_the_paper_scenario(table1_params, n_pairs):
    # resistance scaled down for small packs so that they can lock (one pair cannot hold
    # 460 N m); a long pack loses clamp force to its longer return-spring travel
    p = table1_params.replace(n_pairs=n_pairs, T_r=table1_params.T_r * min(n_pairs, 8) / 8)
    result = simulate(p, paper_scenario(rpm=1688, t_end=2.5))
    assert result.gaps().shape[1] == n_pairs + 1
    assert np.all(np.isfinite(result.outputs))
    slip = np.abs(result["slip"])
    assert slip[np.searchsorted(result.times, 1.9)] < 0.01 * result.scenario.omega_in


def test_parameters_pack_in_si_units():
    p = load_parameters("paper_table1")
    P = pack_parameters(p)
    assert P[0] == p.n_pairs
    assert np.all(np.isfinite(P))


def test_named_outputs_hold_their_defining_identities(paper_run):
    """Pins output_row's order against output_names: each name means what it says."""
    r = paper_run
    p = r.params
    assert np.allclose(r["torque"], r["torque_friction"] + r["torque_viscous"])
    assert np.allclose(r["slip"], r["omega_in"] - r["omega_out"])
    assert np.allclose(r["energy_dissipated"], r["E_fric"] + r["E_visc"])
    assert np.allclose(r["friction_power"], r["torque_friction"] * r["slip"])
    assert np.allclose(r["viscous_power"], r["torque_viscous"] * r["slip"])
    assert np.allclose(r["p_control"], r.scenario.pressure(r.times))
    n = p.n_pairs
    assert np.allclose(r["torque_friction"],
                       sum(r[f"torque_friction_{g}"] for g in range(1, n + 1)))
    gaps = r.gaps()
    assert np.allclose(r["U_gd"], np.abs(gaps - p.h_o).sum(axis=1) / p.h_o / n)
    assert np.allclose(r["U_gd_pairs"], np.abs(gaps[:, 1:] - p.h_o).sum(axis=1) / p.h_o / n)
    assert np.allclose(r["x_0"], r.states[:, 0])
    assert np.allclose(r[f"v_{n}"], r.states[:, 2 * n + 1])
    ratio = r[f"contact_ratio_{n}"]  # C(H), capped where A_red C reaches 1 (MODEL.md 4)
    assert np.all((ratio >= 0) & (ratio <= (1 + 1e-12) / p.A_red))


@pytest.mark.parametrize("n_pairs", [1, 4, 8, 32])
def test_the_state_declaration_gives_the_layout_names_and_kernel_indices(n_pairs):
    from wetclutch_core.state import (
        QUADRATURE_NAMES,
        omega_out_index,
        plastic_index,
        quadrature_index,
        velocity_index,
    )

    layout = StateLayout(n_pairs)
    ne = layout.n_elements
    names = layout.names()
    assert len(names) == layout.size == 3 * ne + 1 + len(QUADRATURE_NAMES)
    assert names[layout.x] == [f"x_{i}" for i in range(ne)]
    assert names[layout.v] == [f"v_{i}" for i in range(ne)]
    assert names[layout.omega_out] == "omega_out"
    assert tuple(names[layout.quadratures]) == QUADRATURE_NAMES
    assert velocity_index(ne) == layout.v.start
    assert omega_out_index(ne) == layout.omega_out
    assert quadrature_index(ne) == layout.quadratures.start
    assert names[layout.plastic] == [f"D_{i}" for i in range(ne)]
    assert plastic_index(ne) == layout.plastic.start == layout.quadratures.stop
