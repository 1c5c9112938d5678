"""Physical invariants over a full paper scenario: energy balance, sum of gaps, gaps >= 0
(MODEL.md 1, 5)."""

from __future__ import annotations

import numpy as np


def test_sum_of_gaps_equals_pack_length_minus_piston_travel(paper_run):
    p = paper_run.params
    total = paper_run.gaps().sum(axis=1)
    expected = (p.n_pairs + 1) * p.h_o - paper_run["x_0"]
    assert np.allclose(total, expected, rtol=0, atol=1e-12)


def test_energy_balance_closes_within_one_percent(paper_run):
    """Work from the input = shaft kinetic energy + resistance work + friction + shear losses."""
    r = paper_run
    w_in = r["W_in"]
    kinetic = 0.5 * r.params.I_f * r["omega_out"] ** 2
    balance = w_in - kinetic - r["W_res"] - r["E_fric"] - r["E_visc"]
    assert w_in[-1] > 1e3
    assert np.max(np.abs(balance)) < 0.01 * w_in[-1]


def test_gaps_stay_non_negative(paper_run):
    assert paper_run.gaps().min() > -1e-9


def test_output_shaft_never_reverses_and_never_overtakes_input(paper_run):
    w2 = paper_run["omega_out"]
    assert w2.min() > -1e-3
    # locked, the slip's stick band (MODEL.md 11k, width slip_eps) lets the shaft ride a
    # fraction of slip_eps above the input while the static friction holds it
    assert w2.max() < paper_run.scenario.omega_in + paper_run.params.slip_eps


def test_dissipated_energy_is_non_decreasing(paper_run):
    """Non-decreasing up to the stick band's own work: a held lock's residual slip |dw| <
    slip_eps (MODEL.md 11k) lets the holding torque do at most T dw dt of either sign."""
    t, E = paper_run.times, paper_run["energy_dissipated"]
    allowed = np.abs(paper_run["torque"][1:]) * paper_run.params.slip_eps * np.diff(t)
    assert np.all(np.diff(E) > -allowed - 1e-9)
    assert np.sum(np.minimum(np.diff(E), 0.0)) > -1e-6 * E[-1]  # negligible in all
