"""The five qualitative behaviours the paper reports (MODEL.md 8), one test each.

They run on the default parameter set (the calibrated one once it exists).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wetclutch_core import compute_metrics
from wetclutch_core.metrics import response_order
from wetclutch_core.studies.behaviours import COAST_NOISE


def _at(result, t):
    return int(np.searchsorted(result.times, t))


def test_four_phases_engagement_engaged_disengagement_disengaged(paper_run):
    r = paper_run
    m = compute_metrics(r)
    w1 = r.scenario.omega_in
    slip = np.abs(r["slip"])
    # I: engagement completes after onset and before release
    assert r.scenario.onset_time < m.engagement_time_s < r.scenario.release_time
    # II: engaged, no slip, until the release
    held = (r.times > m.engagement_time_s + 0.01) & (r.times < r.scenario.release_time)
    assert np.all(slip[held] <= 0.01 * w1)
    # III: disengagement completes: U_gd settles after the release
    assert r.scenario.release_time < m.disengagement_time_s < r.times[-1]
    # IV: disengaged: output at rest, gaps open, no friction torque
    assert r["omega_out"][-1] < 0.01 * w1
    assert r.gaps()[-1, 1:].min() > 2 * r.params.sigma
    assert abs(r["torque_friction"][-1]) < 1.0


def test_engagement_film_thins_viscous_torque_peaks_friction_rises(paper_run):
    r = paper_run
    m = compute_metrics(r)
    k0, ke = _at(r, r.scenario.onset_time), _at(r, m.engagement_time_s)
    mean_gap = r.gaps()[:, 1:].mean(axis=1)
    assert mean_gap[ke] < 0.1 * mean_gap[k0]  # the film thins
    tv = r["torque_viscous"][k0:ke + 1]
    k_peak = int(np.argmax(tv))
    assert 0 < k_peak < tv.size - 1  # rises, then decays ...
    k_locked = _at(r, m.engagement_time_s + 0.1)
    assert abs(r["torque_viscous"][k_locked]) < 0.05 * tv[k_peak]  # ... to (nearly) zero
    tc = r["torque_friction"]
    assert tc[ke] > 10 * max(abs(tc[k0]), 1.0)  # friction torque rises
    # the output reaches the input speed and stays there until the release
    w2 = r["omega_out"]
    k_rel = _at(r, r.scenario.release_time) - 1
    assert np.all(w2[ke:k_rel] > 0.98 * r.scenario.omega_in)


def test_disengagement_friction_decays_films_reopen_shaft_coasts_down(paper_run):
    r = paper_run
    k_rel = _at(r, r.scenario.release_time)
    tc = r["torque_friction"]
    assert abs(tc[-1]) < 1e-3 * abs(tc[k_rel])  # friction torque decays to zero
    mean_gap = r.gaps()[:, 1:].mean(axis=1)
    assert mean_gap[-1] > 10 * mean_gap[k_rel]  # the films reopen
    tv = r["torque_viscous"][k_rel:]
    k_peak = int(np.argmax(tv))
    assert tv[k_peak] > 3 * abs(tv[0])  # viscous torque rises ...
    k_stop = int(np.nonzero(r["omega_out"][k_rel:] < 0.01 * r.scenario.omega_in)[0][0])
    assert 0 < k_peak < k_stop  # ... while the shaft still turns, then decays
    w2 = r["omega_out"][k_rel:]
    # coasts down monotonically (within a tenth of the solver's tolerance on w2: the held
    # lock's residual slip wanders by ~1e-5 rad/s before the lock breaks) ...
    assert np.all(np.diff(w2[:k_stop]) < COAST_NOISE)
    # ... to zero, never reversing (at rest it only creeps within the tanh regularisation
    # band of the resistance torque, where drag torque < T_r holds it)
    assert w2[-1] < 10 * r.params.shaft_speed_eps and w2.min() > -1e-3


def test_first_steel_plate_follows_piston_and_plates_respond_in_sequence(paper_run):
    r = paper_run
    gaps = r.gaps()
    after = r.times > r.scenario.release_time
    # h_0 stays near zero while the pack separates
    assert gaps[after, 0].max() < 0.2 * r.params.h_o
    assert gaps[-1, 1:].mean() > 0.5 * r.params.h_o
    order = response_order(r)
    # plates respond in sequence: left to right on engagement (as in the paper; at least
    # within each plate kind, ResponseOrder.engagement_sequence) ...
    assert order.engagement_sequence().startswith("left to right")
    assert order.engagement_times[0] == min(order.engagement_times)  # the piston leads
    # ... and in a monotone sequence on disengagement (the direction is reported)
    assert order.describe(order.disengagement_times) != "not monotone"


def test_gap_deviation_rises_holds_then_falls_to_a_constant(paper_run):
    r = paper_run
    m = compute_metrics(r)
    u = r["U_gd"]
    k_e = _at(r, m.engagement_time_s + 0.05)
    k_rel = _at(r, r.scenario.release_time) - 1
    held = u[k_e:k_rel]
    assert held.mean() > 3 * u[0]  # rises
    assert np.ptp(held) < 0.02 * held.mean()  # holds
    assert u[-1] < held.mean()  # falls ...
    tail = r.times > r.times[-1] - 0.3
    assert np.ptp(u[tail]) < 0.01 * u[-1]  # ... to a constant
    assert m.settled


def test_crossing_times_are_interpolated_between_solver_steps():
    from wetclutch_core.metrics import _upward_crossing

    t = np.array([0.0, 0.01, 0.02, 0.03])
    x = np.array([0.0, 1.0, 3.0, 4.0])
    assert _upward_crossing(t, x, 2.0, 0.0) == pytest.approx(0.015)  # not the step at 0.02
    assert _upward_crossing(t, x, 1.0, 0.0) == pytest.approx(0.01)
    assert math.isnan(_upward_crossing(t, x, 5.0, 0.0))
    assert _upward_crossing(t, x, 0.5, 0.02) == pytest.approx(0.02)  # nothing before `after`


def test_engagement_sequence_names_the_order_of_each_plate_kind():
    from wetclutch_core.metrics import PER_KIND, ResponseOrder

    def seq(times):
        return ResponseOrder(list(times), []).engagement_sequence()

    assert seq([0, 1, 2, 3, 4]) == "left to right (piston side first)"
    # a steel plate (3) ahead of the friction plate on its left (2): each kind still in order
    assert seq([0, 1, 2.5, 2, 4]) == PER_KIND
    assert seq([0, 2, 1.5, 1, 4]) == "not monotone"  # steel plates 1, 3 out of order
    assert seq([1, 0.5, 2, 3, 4]) == "not monotone"  # the piston not first


def test_plates_of_a_kind_within_the_chain_time_scale_count_as_simultaneous(paper_run):
    from wetclutch_core.metrics import PER_KIND, ResponseOrder, chain_time_scale

    def seq(times, resolution):
        return ResponseOrder(list(times), [], resolution).engagement_sequence()

    # steel plates 3 and 5 (elements 3, 5) reversed by 0.2 ms
    times = [0.0, 1.0e-3, 1.5e-3, 2.2e-3, 2.5e-3, 2.0e-3, 3.0e-3]
    assert seq(times, 0.0) == "not monotone"
    assert seq(times, 0.4e-3) == PER_KIND
    assert ResponseOrder(times, [], 0.4e-3).ties_within_kind() == 1
    assert seq([0.0, 1.0e-3, 1.5e-3, 3.0e-3, 2.5e-3, 2.0e-3, 3.5e-3], 0.4e-3) == "not monotone"
    assert seq([0.5e-3, 0.2e-3, 1.0e-3], 1.0) == "not monotone"  # the piston first, strictly
    p = paper_run.params
    assert chain_time_scale(p) == pytest.approx(math.sqrt(p.m_s / p.k_s))
    assert chain_time_scale(p.replace(k_s=0.0)) == 0.0


def test_a_run_that_never_engages_is_reported_as_such_not_as_an_evaluation_error(params):
    """At 1.0 MPa the clutch does not lock before the release (the default set, and Table 1's
    own): the engagement behaviour says so instead of failing on an empty window."""
    from wetclutch_core import paper_scenario, simulate
    from wetclutch_core.studies.behaviours import behaviour_checks

    result = simulate(params, paper_scenario(rpm=2488.0, pressure_mpa=1.0, oil_temp_c=40.0))
    assert math.isnan(compute_metrics(result).engagement_time_s)
    checks = behaviour_checks(result)
    assert checks["engagement"] == (False, "does not engage")
    assert checks["four_phases"] == (False, "does not engage before the release")
    assert not any(why.startswith("cannot be evaluated") for _, why in checks.values())
