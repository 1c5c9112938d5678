"""What the model predicts where it was not fitted (MODEL.md 6, 8, 10, 11b).

The oil temperature is one of the FMU's three inputs and no fit sees it: the disengagement
must get faster as the oil warms, through the films (MODEL.md 3, 6) and the laminar feed line
of the actuator lag (physics/actuator.py), and the metrics must not move below their printed
digits (metrics.MetricDefinitions).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wetclutch_core import compute_metrics, load_parameters, paper_scenario, simulate
from wetclutch_core.metrics import PRINTED_RESOLUTION
from wetclutch_core.model import make_inputs, pack_parameters, piston_pressure_at
from wetclutch_core.parameters import default_parameter_set_name, parameter_set_meta
from wetclutch_core.physics.actuator import line_viscosity_factor
from wetclutch_core.physics.viscosity import roelands_viscosity
from wetclutch_core.solver import SolverOptions
from wetclutch_core.units import celsius_to_kelvin


@pytest.fixture(scope="module")
def params():
    return load_parameters()


def _metrics(params, **kw):
    return compute_metrics(simulate(params, paper_scenario(**kw)))


def test_line_viscosity_factor_is_laminar_or_orifice():
    eta_0, T_0 = 0.02415, 313.15
    for T in (293.15, 313.15, 358.15, 393.15):
        assert line_viscosity_factor(T, eta_0, T_0, 0.0) == 1.0  # an orifice: exactly 1
        laminar = line_viscosity_factor(T, eta_0, T_0, 1.0)
        assert laminar == pytest.approx(roelands_viscosity(T, 0.0, eta_0, T_0) / eta_0)
    assert line_viscosity_factor(T_0, eta_0, T_0, 1.0) == pytest.approx(1.0)
    # warmer oil, thinner oil, a shorter lag
    assert line_viscosity_factor(358.15, eta_0, T_0, 1.0) < 0.5


def test_pressure_lag_is_shorter_in_warm_oil():
    """The chamber pressure after a release from 1.6 MPa falls faster at 85 than at 25 degC
    (tau_p ~ eta(T_oil), a laminar feed line), and not at all differently when the lag is
    declared viscosity-free (exponent 0)."""
    base = load_parameters("paper_table1").replace(pressure_lag=0.05)
    for exponent, differ in ((1.0, True), (0.0, False)):
        P = pack_parameters(base.replace(pressure_lag_viscosity_exponent=exponent))
        after = []
        for T_c in (25.0, 85.0):
            U = make_inputs(0.0, 250.0, celsius_to_kelvin(T_c), p_lag0=1.6e6, t_lag=0.0)
            after.append(piston_pressure_at(0.05, U, P))
        if differ:
            assert after[1] < 0.5 * after[0]
        else:
            assert after[1] == after[0]


def test_disengagement_faster_as_the_oil_warms(params):
    """MODEL.md 10: lower viscosity, lower film bearing capacity, faster disengagement."""
    t_d = [_metrics(params, rpm=2488, oil_temp_c=T).disengagement_time_s
           for T in (25.0, 55.0, 85.0)]
    assert all(math.isfinite(t) for t in t_d)
    assert t_d[0] > t_d[1] > t_d[2]
    # not a rounding effect: at least 1 % (27 ms) per step
    assert t_d[0] - t_d[1] > 0.01 * t_d[0] and t_d[1] - t_d[2] > 0.01 * t_d[1]


def test_films_alone_make_the_release_faster_in_warm_oil():
    """MODEL.md 1-8 only (no lag): the films' viscosity alone already orders t_d, so a
    sub-model must not take that response over (issue of the prediction)."""
    p = load_parameters("paper_calibrated")
    t_d = [_metrics(p, rpm=2488, oil_temp_c=T).disengagement_time_s for T in (40.0, 85.0)]
    assert t_d[0] > t_d[1]


def test_metrics_do_not_depend_on_t_end(params):
    """Settling is read on [release, t_s]: a run continued past t_s gives the same metrics."""
    short = _metrics(params, rpm=2488, t_end=4.0)
    long = _metrics(params, rpm=2488, t_end=9.0)
    assert short.settled and long.settled
    for name in ("engagement_time_s", "disengagement_time_s", "gap_deviation_coefficient",
                 "gap_deviation_coefficient_pairs", "settling_time_s"):
        assert getattr(long, name) == pytest.approx(getattr(short, name), abs=1e-9), name


def test_metrics_stable_to_printed_digits_under_tighter_tolerances(params):
    """rtol / 100, or an input changed in its last digit, moves no metric by half a unit of
    its printed digit (metrics.PRINTED_RESOLUTION)."""
    scenario = paper_scenario(rpm=2488)
    ref = compute_metrics(simulate(params, scenario))
    tight = compute_metrics(simulate(params, scenario, SolverOptions().tightened(100.0)))
    nudged = compute_metrics(simulate(params, paper_scenario(rpm=2488, oil_temp_c=40.0 + 1e-13)))
    for name, resolution in PRINTED_RESOLUTION.items():
        for other in (tight, nudged):
            assert abs(getattr(other, name) - getattr(ref, name)) < 0.5 * resolution, name


def test_a_run_that_ends_before_rest_is_not_settled(params):
    m = _metrics(params, rpm=2488, t_end=2.5)
    assert not m.settled and math.isnan(m.settling_time_s)


def test_default_set_base_oil_temperature_is_40_degC_and_not_fitted():
    name = default_parameter_set_name()
    p = load_parameters(name)
    assert p.T_oil_nominal == pytest.approx(313.15)
    meta = parameter_set_meta(name)
    assert "T_oil_nominal" not in meta.get("free_parameters", [])


def test_default_set_fits_few_values_and_explains_every_bound():
    """At most six fitted values; a fitted value at (within 1 % of) a bound carries a
    stated reason in the set's [meta] (``bound_reasons``)."""
    meta = parameter_set_meta(default_parameter_set_name())
    free = meta.get("free_parameters", [])
    assert len(free) <= 6
    p = load_parameters(default_parameter_set_name())
    reasons = meta.get("bound_reasons", {})
    for name, lo, hi in zip(free, meta["bounds_lower"], meta["bounds_upper"], strict=True):
        value = getattr(p, name)
        if min(value - lo, hi - value) <= 0.01 * (hi - lo):
            assert name in reasons, f"{name} = {value:g} sits at a bound, not recorded"
    for name, reason in reasons.items():
        assert not reason.startswith("NOT EXPLAINED"), f"{name}: {reason}"


def test_envelope_trend_and_locking_logic():
    """The trend classifier and the locking check on a hand-made plane."""
    from wetclutch_core.studies.envelope import Plane, locking_check, trend_table

    xs, ys = (1.0, 2.0, 3.0), (10.0, 20.0)
    plane = Plane("speed x pressure", "rpm", xs, "pressure_mpa", ys)
    plane.values = {
        "engagement_time_s": np.array([[1.0, 1.2, 1.4], [0.9, 1.0, 2.5]]),
        "disengagement_time_s": np.array([[2.7, 2.701, 2.7], [2.7, 2.7, 2.7]]),  # < 5 ms
        "gap_deviation_coefficient": np.array([[0.5, 0.6, 0.55], [0.5, 0.6, 0.55]]),
        "gap_deviation_coefficient_pairs": np.array([[0.5, 0.4, 0.3], [0.5, 0.4, 0.3]]),
    }
    plane.capacity = np.array([[1.5, 1.5, 1.5], [0.5, 2.0, 2.0]])
    plane.settled = np.ones((2, 3), dtype=bool)
    trends = {(t.metric, t.axis): t for t in trend_table([plane])}
    assert trends[("engagement_time_s", "rpm")].direction == "rises"
    assert trends[("disengagement_time_s", "rpm")].direction == "flat"
    assert trends[("gap_deviation_coefficient", "rpm")].direction == "not monotone"
    assert trends[("gap_deviation_coefficient_pairs", "rpm")].direction == "falls"
    lock = locking_check([plane], hold_end_s=2.0)
    assert lock.points_with_margin == 5
    assert len(lock.not_locked) == 1 and "rpm=3" in lock.not_locked[0]
    assert lock.locked_without_margin == 1
