"""The asperities' plastic set, a history state (MODEL.md 11l; physics/plasticity.py)."""

from __future__ import annotations

import numpy as np
import pytest

from wetclutch_core import load_parameters, paper_scenario, simulate
from wetclutch_core.history import update_plastic_set
from wetclutch_core.model import (
    WORKSPACE_ROWS,
    StateLayout,
    evaluate,
    gap_terms,
    make_inputs,
    pack_parameters,
)
from wetclutch_core.physics.plasticity import plastic_shift, virgin_set

CHI, H_Y = 0.4, 2.0


@pytest.fixture(scope="module")
def plastic_params():
    return load_parameters().replace(asperity_plastic_fraction=CHI,
                                     asperity_yield_separation=H_Y)


def _gaps_over_sigma(result, p):
    return result.gaps() / p.sigma


def test_shift_is_continuous_at_the_deepest_point_and_stiffer_on_unloading():
    chi, H_y = 0.3, 2.0
    D = virgin_set(1.2, chi, H_y)  # loaded once down to H = 1.2
    assert D == pytest.approx(chi * 0.8)
    # at the deepest point both branches give the same contact argument (force continuous)
    virgin_eff = 1.2 + virgin_set(1.2, chi, H_y)
    shift, _ = plastic_shift(1.2, D, chi, H_y)
    assert 1.2 + shift == pytest.approx(virgin_eff)
    # past it (deeper) the virgin branch: softer, slope 1 - chi; above it the memory: slope 1
    _, slope_deeper = plastic_shift(1.1, D, chi, H_y)
    _, slope_above = plastic_shift(1.5, D, chi, H_y)
    assert slope_deeper == pytest.approx(1.0 - chi)
    assert slope_above == 1.0
    # an unloaded gap keeps the set: the contact ends at H = 4 - D, not at 4
    assert plastic_shift(3.9, D, chi, H_y)[0] == pytest.approx(D)
    # elastic asperities (chi = 0): no shift anywhere, sections 1-8
    for H in (0.5, 1.2, 3.0, 5.0):
        assert plastic_shift(H, 0.0, 0.0, H_y) == (0.0, 1.0)


def test_off_leaves_the_memory_at_zero_and_the_run_unchanged():
    p = load_parameters()
    assert p.asperity_plastic_fraction == 0.0  # the shipped set: elastic asperities
    r = simulate(p, paper_scenario(rpm=2488, t_end=3.0))
    layout = StateLayout(p.n_pairs)
    assert np.all(r.states[:, layout.plastic] == 0.0)
    # a yield separation without a plastic share changes nothing, bit for bit
    r2 = simulate(p.replace(asperity_yield_separation=3.5), paper_scenario(rpm=2488, t_end=3.0))
    assert np.array_equal(r.states, r2.states)


def test_the_memory_never_falls_and_holds_the_deepest_virgin_set(plastic_params):
    p = plastic_params
    r = simulate(p, paper_scenario(rpm=2488, t_end=4.0))
    layout = StateLayout(p.n_pairs)
    D = r.states[:, layout.plastic]
    assert np.all(np.diff(D, axis=0) >= 0.0)  # a memory: never released
    assert np.all(D[:, 0] == 0.0)  # gap 0 (steel on steel, no lining) stays elastic
    H_min = _gaps_over_sigma(r, p).min(axis=0)
    expected = CHI * np.maximum(H_Y - H_min, 0.0)
    # every recorded sample is an accepted step, where the memory is raised: D_end is at
    # least the set of the deepest recorded gap, and at most that of a deeper unrecorded one
    assert np.all(D[-1, 1:] >= expected[1:] * (1 - 1e-12))
    assert np.all(D[-1, 1:] > 0.1)  # the engaged pack (H ~ 1.2) went well past H_y = 2
    assert np.all(D[-1, 1:] <= expected[1:] + 0.02)


def test_a_harder_clamp_leaves_a_larger_set(plastic_params):
    """The paper's mechanism: the higher the oil pressure, the more the asperities yield."""
    layout = StateLayout(plastic_params.n_pairs)
    sets = []
    for mpa in (1.3, 1.7):
        r = simulate(plastic_params, paper_scenario(rpm=2488, pressure_mpa=mpa, t_end=2.5))
        sets.append(r.states[-1, layout.plastic][1:])
    assert np.all(sets[1] > sets[0])


def _jvx(y, U, P):
    ne = int(P[0]) + 1
    Jvx, Jvv = np.empty((ne, ne)), np.empty((ne, ne))
    out = np.empty_like(y)
    evaluate(0.0, y, U, P, out, True, Jvx, Jvv, np.empty(ne), np.empty(ne),
             np.empty(WORKSPACE_ROWS * ne))
    return Jvx, out


@pytest.mark.parametrize("branch", ["virgin", "memory"])
def test_the_jacobian_follows_the_branch_it_is_on(branch):
    """The gap forces' slope in x is (1 - chi) of the elastic one on the first loading and the
    elastic one on the memory; central differences small enough to stay on one branch.
    On paper_table1 (tanh splines): a plate held by the true stick absorbs the change of
    the gap forces, which the analytic blocks leave to the stick law."""
    p = load_parameters("paper_table1").replace(asperity_plastic_fraction=CHI,
                                                asperity_yield_separation=H_Y)
    r = simulate(p, paper_scenario(rpm=2488, t_end=2.0))
    layout = StateLayout(p.n_pairs)
    y = r.states[-1].copy()
    H = _gaps_over_sigma(r, p)[-1]
    assert np.all(H[1:] < H_Y)  # engaged: every lined gap past yield, both branches exist
    virgin = CHI * np.maximum(H_Y - H, 0.0)
    # put every lined gap's memory clearly below (virgin branch) or above (memory) its set
    y[layout.plastic.start + 1:layout.plastic.stop] = (
        virgin[1:] * (0.5 if branch == "virgin" else 1.0) + (0.0 if branch == "virgin"
                                                             else 0.2))
    P = pack_parameters(p)
    U = make_inputs(float(r["p_control"][-1]), r.scenario.omega_in, r.scenario.T_oil)
    Jvx, _ = _jvx(y, U, P)
    ne = p.n_pairs + 1
    dx = 1e-9  # 1e-4 sigma: far from the branches' kink
    J = np.empty((ne, ne))
    for j in range(ne):
        yp, ym = y.copy(), y.copy()
        yp[j] += dx
        ym[j] -= dx
        fp = _jvx(yp, U, P)[1][layout.v]
        fm = _jvx(ym, U, P)[1][layout.v]
        J[:, j] = (fp - fm) / (2 * dx)
    scale = np.max(np.abs(J))
    assert np.max(np.abs(Jvx - J)) / scale < 1e-3


def test_the_set_shifts_the_contact_law_of_the_lined_gaps_only(plastic_params):
    p = plastic_params
    P = pack_parameters(p)
    layout = StateLayout(p.n_pairs)
    n = p.n_pairs
    y = np.zeros(layout.size)
    # every gap at h = 3 sigma, above the yield separation H_y = 2: the memory decides
    x_shift = p.h_o - 3.0 * p.sigma
    y[layout.x] = (n + 1 - np.arange(n + 1)) * x_shift
    args = (1.0e-2, 313.15, 0.0, 0.0, 0.0, P, False)
    elastic = [gap_terms(g, y, n, *args).P_asp for g in range(n + 1)]
    y[layout.plastic] = 0.5  # a set of half a sigma everywhere
    shifted = [gap_terms(g, y, n, *args).P_asp for g in range(n + 1)]
    assert shifted[0] == elastic[0]  # gap 0: steel on steel, elastic
    # flattened asperities: less contact at the same gap
    assert all(s < e for s, e in zip(shifted[1:], elastic[1:], strict=True))
    update_plastic_set(y, P)  # at H = 3 > H_y nothing yields: the memory stays
    assert np.all(y[layout.plastic] == 0.5)


def test_a_restored_state_carries_the_memory_and_replays_bit_identically(plastic_params):
    """get_state / set_state and the serialised state (what an FMU stores) hold the plastic
    set: the release from a restored state is the same, bit for bit."""
    import json

    from wetclutch_core import Stepper, StepperState

    p = plastic_params
    layout = StateLayout(p.n_pairs)
    sc = paper_scenario(rpm=2488)
    st = Stepper(p)
    st.set_inputs(1.6e6, sc.omega_in, sc.T_oil)
    st.advance(1.5)  # engaged: the lined gaps have yielded
    saved = st.get_state()
    assert np.all(saved.y[layout.plastic][1:] > 0.0)
    st.set_inputs(0.0, sc.omega_in, sc.T_oil)
    st.advance(2.5)
    first = st.y.copy()
    doc = json.loads(json.dumps(saved.to_document()))
    again = Stepper(p, t0=saved.t)
    again.set_inputs(1.6e6, sc.omega_in, sc.T_oil)
    again.set_state(StepperState.from_document(doc))
    again.set_inputs(0.0, sc.omega_in, sc.T_oil)
    again.advance(2.5)
    assert np.array_equal(again.y, first)
    # a fresh stepper that forgot the memory releases differently: the memory matters
    forgot = StepperState.from_document(doc)
    forgot.y[layout.plastic] = 0.0
    other = Stepper(p, t0=saved.t)
    other.set_inputs(1.6e6, sc.omega_in, sc.T_oil)
    other.set_state(forgot)
    other.set_inputs(0.0, sc.omega_in, sc.T_oil)
    other.advance(2.5)
    assert not np.array_equal(other.y[layout.x], first[layout.x])
