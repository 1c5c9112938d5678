"""The Rosenbrock solver: convergence, cost on a stiff problem, the persistent stepper."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from wetclutch_core import (
    SolverError,
    SolverOptions,
    Stepper,
    compute_metrics,
    load_parameters,
    paper_scenario,
    simulate,
)
from wetclutch_core.interface import ShaftMode
from wetclutch_core.model import output_names
from wetclutch_core.solver import StepperState


def test_engagement_time_converges_with_tolerance(params):
    """Default vs 100x tighter tolerances: engagement time within 0.1 %
    (the README's solver contract)."""
    sc = paper_scenario(rpm=2488, t_end=2.5)
    coarse = compute_metrics(simulate(params, sc)).engagement_time_s
    fine = compute_metrics(simulate(params, sc, SolverOptions().tightened(100))).engagement_time_s
    assert abs(coarse - fine) < 1e-3 * fine


def test_stiff_problem_is_solved_at_bounded_cost(paper_run):
    """Film stiffness reaches 1e9 1/s; an explicit method would need ~1e10 steps."""
    c = paper_run.counters
    assert c["accepted_steps"] < 20_000
    assert c["rhs_evaluations"] < 4 * (c["accepted_steps"] + c["rejected_steps"]) + 10
    assert c["jacobian_evaluations"] <= c["accepted_steps"] + 1


def _run_stepper(params, scenario, dt):
    st = Stepper(params)
    times = np.arange(0.0, scenario.t_end + 0.5 * dt, dt)
    rows = []
    for t_next in times[1:]:
        t_mid = st.t
        st.set_inputs(float(scenario.pressure(t_mid)), scenario.omega_in, scenario.T_oil)
        st.advance(float(t_next))
        rows.append(st.output_vector().copy())
    return times[1:], np.array(rows), st


def test_stepper_with_held_inputs_reproduces_simulate(params):
    """Zero-order hold at 1 ms vs the exact ramp: same engagement within 0.5 %."""
    sc = paper_scenario(rpm=1688, t_end=1.5)
    ref = compute_metrics(simulate(params, sc)).engagement_time_s
    times, rows, _ = _run_stepper(params, sc, 1e-3)
    slip = np.abs(rows[:, output_names(params.n_pairs).index("slip")])
    k = int(np.nonzero((times > sc.onset_time) & (slip <= 0.01 * sc.omega_in))[0][0])
    assert times[k] == pytest.approx(ref, rel=5e-3, abs=1.5e-3)


@pytest.mark.parametrize("lag", [0.0, 0.065], ids=["default", "lag"])
def test_restored_state_replays_bit_identically(params, lag):
    """In the same stepper and in a new one (as an FMU restores a state), also with the
    actuator lag on (MODEL.md 11b), whose memory the state carries."""
    params = params.replace(pressure_lag=lag) if lag else params
    sc = paper_scenario(rpm=2488)
    st = Stepper(params)
    st.set_inputs(1.6e6, sc.omega_in, sc.T_oil)
    st.advance(0.3)
    saved = st.get_state()
    st.advance(0.45)
    first = st.y.copy(), st.t, st.counters
    st.set_state(saved)
    st.advance(0.45)
    assert np.array_equal(st.y, first[0]) and st.t == first[1]
    assert st.counters == first[2]
    fresh = Stepper(params, t0=saved.t)
    fresh.set_inputs(1.6e6, sc.omega_in, sc.T_oil)
    fresh.set_state(saved)
    fresh.advance(0.45)
    assert np.array_equal(fresh.y, first[0]) and fresh.counters == first[2]
    # the serialised form (what an FMU stores) restores the same replay
    doc = json.loads(json.dumps(saved.to_document()))
    again = Stepper(params, t0=saved.t)
    again.set_inputs(1.6e6, sc.omega_in, sc.T_oil)
    again.set_state(StepperState.from_document(doc))
    again.advance(0.45)
    assert np.array_equal(again.y, first[0]) and again.counters == first[2]


def test_stepper_state_document_round_trips_every_field_exactly():
    state = StepperState(0.1, np.array([1.0, -0.0, np.inf, np.nan]), 1e-5,
                         np.arange(6, dtype=np.int64), p_piston=1.6e6)
    back = StepperState.from_document(json.loads(json.dumps(state.to_document())))
    for f in dataclasses.fields(StepperState):
        a, b = np.asarray(getattr(state, f.name)), np.asarray(getattr(back, f.name))
        assert a.tobytes() == b.tobytes(), f.name  # bit for bit, NaN and -0.0 included
    assert set(state.to_document()) == {f.name for f in dataclasses.fields(StepperState)}
    with pytest.raises(KeyError):
        StepperState.from_document({"t": "0x0p+0"})


def test_stepper_rejects_bad_inputs_and_keeps_its_state(params):
    st = Stepper(params)
    st.advance(0.01)
    y = st.y.copy()
    for bad in [(math.nan, 100.0, 313.0), (-1.0, 100.0, 313.0), (1e6, -5.0, 313.0),
                (1e6, 100.0, -10.0), (1e6, math.inf, 313.0)]:
        with pytest.raises(ValueError, match="must"):
            st.set_inputs(*bad)
    with pytest.raises(ValueError):
        st.advance(0.005)  # backwards in time
    with pytest.raises(ValueError):
        st.advance(math.nan)
    assert np.array_equal(st.y, y) and st.t == 0.01


def test_solver_failure_is_reported_with_the_last_good_time(params):
    st = Stepper(params, SolverOptions(max_steps=3))
    st.set_inputs(1.6e6, 250.0, 313.15)
    with pytest.raises(SolverError) as info:
        st.advance(0.5)
    assert 0.0 <= info.value.t < 0.5 and st.t == info.value.t
    assert np.all(np.isfinite(st.y))


def test_options_are_validated():
    with pytest.raises(ValueError, match="rtol"):
        SolverOptions(rtol=-1).validate()
    with pytest.raises(ValueError, match="h_min"):
        SolverOptions(h_min=1.0, h_max=0.1).validate()


@pytest.mark.parametrize("rpm, p_mpa, t_c, needle", [
    (math.nan, 1.6, 40.0, "input speed"), (-100.0, 1.6, 40.0, "input speed"),
    (2488.0, -1.0, 40.0, "pressure"), (2488.0, math.nan, 40.0, "finite"),
    (2488.0, 1.6, -300.0, "oil temperature"), (1e30, 1.6, 40.0, "input speed"),
    (2488.0, 1e3, 40.0, "control pressure"),
])
def test_simulate_refuses_bad_operating_points(params, rpm, p_mpa, t_c, needle):
    with pytest.raises(ValueError, match=needle):
        simulate(params, paper_scenario(rpm=rpm, pressure_mpa=p_mpa, oil_temp_c=t_c))


def test_metrics_not_reached_within_a_short_run_are_nan(params):
    result = simulate(params, paper_scenario(rpm=2488, t_end=1.5))
    m = compute_metrics(result)
    assert math.isnan(m.disengagement_time_s)  # the release begins at 2.0 s
    assert m.engagement_time_s < 1.5
    early = compute_metrics(simulate(params, paper_scenario(rpm=2488, t_end=0.25)))
    assert math.isnan(early.engagement_time_s)


def test_loose_tolerances_and_non_finite_states_are_refused(params):
    with pytest.raises(ValueError, match="rtol"):
        SolverOptions(rtol=1.0).validate()
    st = Stepper(params)
    bad = st.get_state()
    bad.y[0] = math.nan
    with pytest.raises(ValueError, match="non-finite"):
        st.set_state(bad)
    with pytest.raises(ValueError, match="input speed"):
        st.set_inputs(1e6, 1e6, 313.15)


def test_a_clutch_that_never_engages_has_no_disengagement_time(params):
    m = compute_metrics(simulate(params, paper_scenario(rpm=2488, pressure_mpa=0.0)))
    assert math.isnan(m.engagement_time_s) and math.isnan(m.disengagement_time_s)


def test_accuracy_against_the_exact_solution_of_a_linear_stiff_problem():
    """As scipy's test_ivp: a problem with a known solution.  With the plates made immovable
    (masses 1e30 kg), no pressure and the gaps open (no contact), the shaft in load-torque mode
    obeys I_f w2' = k_v (w1 - w2) - T_load with constant k_v: w2 = w_inf (1 - e^{-lambda t}),
    lambda = k_v / I_f = 4e6 1/s, stiff over 10 ms (lambda t = 4e4).  The error stays within a
    small multiple of the tolerance, at a cost far below an explicit method's lambda t / 2."""
    # Table 1 as printed: no sub-model of MODEL.md 11 (the pack's heating would vary k_v)
    frozen = load_parameters("paper_table1").replace(m_p=1e30, m_s=1e30, m_f=1e30, I_f=1e-8)
    w1 = 250.0
    st = Stepper(frozen)
    st.set_inputs(0.0, w1, 313.15, shaft_mode=ShaftMode.LOAD_TORQUE)
    k_v = st.outputs()["torque_viscous"] / w1  # N m s, at the frozen gaps
    T_load = 0.5 * k_v * w1
    st.set_inputs(0.0, w1, 313.15, T_load=T_load, shaft_mode=ShaftMode.LOAD_TORQUE)
    lam = k_v / frozen.I_f
    assert 1e6 < lam < 1e8
    w_inf = w1 - T_load / k_v
    worst = 0.0
    for t in np.concatenate([np.geomspace(0.1 / lam, 10.0 / lam, 12), [1e-3, 1e-2]]):
        st.advance(t)
        exact = w_inf * (1.0 - math.exp(-lam * t))
        scale = st.options.atol_omega + st.options.rtol * abs(exact)
        worst = max(worst, abs(st.outputs()["omega_out"] - exact) / scale)
    assert worst < 10.0, worst
    steps = st.counters["accepted_steps"] + st.counters["rejected_steps"]
    assert steps < 500 < lam * 1e-2 / 2


def test_compiled_step_factor_is_the_shared_step_control():
    """solver.next_step_factor is step_control.next_step_factor compiled (the drivetrain
    FMU's integrator runs the Python one): same factors, bounds and rejection rules."""
    import math as _math

    from wetclutch_core import solver, step_control

    for err in (0.0, 1e-12, 0.05, 0.7, 1.0, 1.3, 40.0, 1e9, _math.inf, _math.nan):
        for accepted in (err <= 1.0,):
            for rejected_before in (False, True):
                for exponent in (solver.ERROR_EXPONENT, -0.5):
                    args = (err, accepted, rejected_before, exponent)
                    assert solver.next_step_factor(*args) == \
                        step_control.next_step_factor(*args), args
    assert step_control.next_step_factor(0.0, True, False, -0.5) == step_control.MAX_FACTOR
    assert step_control.next_step_factor(1e9, False, False, -0.5) == step_control.MIN_FACTOR
    assert step_control.next_step_factor(2.0, False, True, -0.5) == \
        step_control.REPEATED_REJECTION_FACTOR
    assert step_control.next_step_factor(_math.nan, False, False, -0.5) == \
        step_control.NON_FINITE_FACTOR


def _linear_shaft_problem(lam: float):
    """The plates made immovable (masses 1e30 kg), no pressure, the gaps open: in load-torque
    mode the shaft obeys w2' = lam (w_inf - w2) exactly (lam = k_v / I_f, k_v the film's
    constant viscous coefficient).  Returns (setup, state, inputs, w_inf, index of w2)."""
    from wetclutch_core.model import initial_state, make_inputs
    from wetclutch_core.solver import KernelSetup

    base = load_parameters("paper_table1").replace(m_p=1e30, m_s=1e30, m_f=1e30)
    w1 = 250.0
    st = Stepper(base)
    st.set_inputs(0.0, w1, 313.15, shaft_mode=ShaftMode.LOAD_TORQUE)
    k_v = st.outputs()["torque_viscous"] / w1  # N m s, at the frozen gaps
    params = base.replace(I_f=k_v / lam)
    T_load = 0.5 * k_v * w1
    U = make_inputs(0.0, w1, 313.15, T_load=T_load, shaft_mode=int(ShaftMode.LOAD_TORQUE))
    setup = KernelSetup.build(params)
    return setup, initial_state(params), U, w1 - T_load / k_v, setup.layout.omega_out


def _one_step(setup, y, U, t, h):
    """One trial step of the compiled method: (y_new, embedded estimate err)."""
    from wetclutch_core.model import evaluate
    from wetclutch_core.solver import allocate_workspace, rosenbrock_stages

    ne = setup.params.n_pairs + 1
    jac, lu, stages, ws = allocate_workspace(y.shape[0], ne)
    F0 = stages[7]
    J_ww, dfdt = evaluate(t, y, U, setup.P, F0, True, *jac, ws)
    assert rosenbrock_stages(t, h, y, U, setup.P, F0, dfdt, J_ww, jac, lu, stages, ws,
                             np.zeros(5, dtype=np.int64))
    return stages[8].copy(), stages[3].copy()


def test_the_method_is_third_order_and_its_estimate_second_order():
    """Rodas3 on w2' = lam (w_inf - w2) at fixed steps (lam h <= 0.4, not stiff; a linear
    problem: this checks the stability functions' order, e^z + O(z^4) and e^z + O(z^3)): the
    global error of y_new falls as h^3, that of the embedded solution Y4 = y_new - err as h^2
    (ode23s, the method before, is of order 2)."""
    lam = 8.0
    setup, y0, U, w_inf, iw = _linear_shaft_problem(lam)
    t_end = 1.0
    errors = {}
    for n in (20, 40, 80, 160):
        h = t_end / n
        y, y_emb = y0.copy(), y0.copy()
        for k in range(n):
            y = _one_step(setup, y, U, k * h, h)[0]
            y_new, err = _one_step(setup, y_emb, U, k * h, h)
            y_emb = y_new - err
        exact = w_inf + (y0[iw] - w_inf) * math.exp(-lam * t_end)
        errors[n] = (abs(y[iw] - exact), abs(y_emb[iw] - exact))
    for n in (80, 160):
        order = math.log2(errors[n // 2][0] / errors[n][0])
        order_emb = math.log2(errors[n // 2][1] / errors[n][1])
        assert 2.8 < order < 3.2, (n, order, errors)
        assert 1.7 < order_emb < 2.3, (n, order_emb, errors)


def test_the_error_estimate_is_damped_for_a_stiff_component():
    """One step of lam h = 1e2 .. 1e6 on the stiff linear problem (L-stability and a stiffly
    accurate embedded pair): both the solution's error and the estimate fall like 1 / (lam h),
    so a stiff component that has relaxed does not hold the step size down."""
    lam = 4e6
    setup, y0, U, w_inf, iw = _linear_shaft_problem(lam)
    d0 = abs(y0[iw] - w_inf)
    for z in (1e2, 1e4, 1e6):
        y_new, err = _one_step(setup, y0.copy(), U, 0.0, z / lam)
        assert abs(y_new[iw] - w_inf) < 10.0 / z * d0, z
        assert abs(err[iw]) < 10.0 / z * d0, z


def test_the_paper_scenario_takes_fewer_steps_than_ode23s_did(paper_run):
    """ode23s took 5870 accepted + 921 rejected steps on the paper scenario (default set, n = 8;
    the true stick's bands tripled them); Rodas3 needs about 40 % fewer at the same cost per
    step (the bound leaves room for changes of the physics)."""
    c = paper_run.counters
    assert c["accepted_steps"] + c["rejected_steps"] < 5500, c


def test_a_run_reports_its_cpu_time_over_the_span_of_its_wall_time(paper_run):
    """cpu_time_s (time.process_time over the integration) is what bench_core.py reports
    beside the wall time: positive, and not above the wall time of this single-threaded run
    (beyond the clocks' resolution)."""
    assert 0.0 < paper_run.cpu_time_s <= paper_run.wall_time_s + 0.02
