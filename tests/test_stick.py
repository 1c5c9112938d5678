"""The true stick (MODEL.md 11k) in whole runs: held plates stay at rest, the lock holds the
load without a reversal, and the metrics do not move with the output interval or the bands.

The convergence table over every numerical parameter is bench/bench_convergence.py; these
tests check the default point under the changes a user makes most (the output interval, the
splines' band / 10).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wetclutch_core import compute_metrics, paper_scenario, simulate
from wetclutch_core.metrics import PRINTED_RESOLUTION, RELATIVE_RESOLUTION
from wetclutch_core.state import StateLayout


def _changes(a, b) -> dict[str, float]:
    """|a - b| / resolution of every metric with a printed resolution."""
    out = {}
    for name, res in {**PRINTED_RESOLUTION, **RELATIVE_RESOLUTION}.items():
        x, y = getattr(a, name), getattr(b, name)
        scale = res * abs(y) if name in RELATIVE_RESOLUTION else res
        out[name] = abs(x - y) / scale
    return out


def test_default_set_uses_the_true_stick(params):
    assert params.stick_friction == 1


def test_locked_clutch_holds_the_load_without_a_torque_reversal(params, paper_run):
    m = compute_metrics(paper_run)
    t, T = paper_run.times, paper_run["torque"]
    held = (t > m.engagement_time_s + 0.01) & (t < paper_run.scenario.release_time)
    # locked: the clutch passes exactly the resistance torque T_r (paper Eq. 17 with w2' = 0)
    assert np.all(np.abs(T[held] - params.T_r) < 0.03 * params.T_r)
    assert T[t > paper_run.scenario.onset_time].min() >= -1e-6  # no sign reversal anywhere
    # the overshoot is the static friction's peak at lock-up, above the plateau
    assert m.lockup_overshoot_Nm == pytest.approx(m.peak_torque_Nm - params.T_r, rel=1e-3)
    assert 0.0 < m.lockup_overshoot_duration_s < 0.02


def test_held_plates_are_at_rest_after_separation(params, paper_run):
    m = compute_metrics(paper_run)
    assert m.settled
    v = paper_run.states[:, StateLayout(params.n_pairs).v]
    after = paper_run.times > m.settling_time_s
    assert np.max(np.abs(v[after])) < 1e-5  # metrics.MetricDefinitions.settle_speed


def test_metrics_do_not_depend_on_the_output_interval(params, paper_run):
    scenario = paper_scenario(rpm=2488.0, pressure_mpa=1.6, oil_temp_c=40.0)
    sampled = simulate(params, scenario, output_interval=0.1)
    assert len(sampled.times) < 60  # the record is the samples ...
    assert sampled.trace is not None and len(sampled.trace.times) > 1000  # ... metrics: steps
    changes = _changes(compute_metrics(sampled), compute_metrics(paper_run))
    assert max(changes.values()) <= 1.0, changes


def test_metrics_do_not_depend_on_the_stick_band(params, paper_run):
    finer = params.replace(spline_velocity_eps=params.spline_velocity_eps / 10,
                           slip_eps=params.slip_eps / 10)
    run = simulate(finer, paper_scenario(rpm=2488.0, pressure_mpa=1.6, oil_temp_c=40.0,
                                         params=finer))
    changes = _changes(compute_metrics(run), compute_metrics(paper_run))
    assert max(changes.values()) <= 1.0, changes
    assert math.isfinite(compute_metrics(run).disengagement_time_s)


def test_a_lock_up_band_stepped_over_is_retried_so_the_lock_sticks(params):
    """At 25 degC with the lock-up band / 10, Rodas3's error estimate (its stages at t and t + h
    only) let one step carry the slip from +5e-3 to -5e-3 rad/s across the +-1e-3 band: the
    lock reversed its torque (-920 N m) and the overshoot's width collapsed to 5 us.  The
    integrator rejects a step that passes a body through its band (solver.band_crossing):
    the lock sticks, and the width agrees with the default band's."""
    narrow = params.replace(slip_eps=params.slip_eps / 10)
    runs = [simulate(p, paper_scenario(oil_temp_c=25.0, params=p)) for p in (params, narrow)]
    wide_m, narrow_m = (compute_metrics(r) for r in runs)
    run = runs[1]
    assert run["torque"][run.times > run.scenario.onset_time].min() >= -1e-6
    assert abs(narrow_m.lockup_overshoot_duration_s - wide_m.lockup_overshoot_duration_s) \
        <= PRINTED_RESOLUTION["lockup_overshoot_duration_s"]


def test_a_step_across_a_stick_band_is_found():
    """solver.band_crossing: the fraction of the step to the sign change of a plate's velocity
    or of the slip that has both ends outside its band; 1 when a band end was visited."""
    from wetclutch_core import load_parameters
    from wetclutch_core.model import make_inputs
    from wetclutch_core.solver import KernelSetup, band_crossing

    p = load_parameters()
    setup = KernelSetup.build(p)
    layout, band = setup.layout, p.spline_velocity_eps
    U = make_inputs(1.6e6, 250.0, 313.15)
    y = np.zeros(layout.size)
    y[layout.omega_out] = 250.0 - 1.0  # slipping forward
    y_new = y.copy()
    assert band_crossing(y, y_new, U, setup.P) == 1.0
    y[layout.v.start + 2], y_new[layout.v.start + 2] = 3 * band, -band  # through the band
    assert band_crossing(y, y_new, U, setup.P) == pytest.approx(0.75)
    y_new[layout.v.start + 2] = -0.5 * band  # landed in it: resolved
    assert band_crossing(y, y_new, U, setup.P) == 1.0
    y_new[layout.omega_out] = 250.0 + 3.0  # the slip reverses past its band
    assert band_crossing(y, y_new, U, setup.P) == pytest.approx(0.25)
    tanh = KernelSetup.build(p.replace(stick_friction=0.0))
    assert band_crossing(y, y_new, U, tanh.P) == 1.0


def test_tanh_regularisation_is_the_unconverged_alternative(params, paper_run):
    """stick_friction = 0 (tanh) at the same band: engagement off by more than its printed
    resolution -- why the shipped set uses the true stick (docs/VALIDATION.md)."""
    tanh = params.replace(stick_friction=0)
    run = simulate(tanh, paper_scenario(rpm=2488.0, pressure_mpa=1.6, oil_temp_c=40.0,
                                        params=tanh))
    changes = _changes(compute_metrics(run), compute_metrics(paper_run))
    assert changes["engagement_time_s"] > 5.0
