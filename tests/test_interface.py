"""The interface table: inputs, envelope, outputs, shaft modes (wetclutch_core/interface.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wetclutch_core import Stepper, interface, paper_scenario
from wetclutch_core.interface import (
    INPUTS,
    SHAFT_MODES,
    OperatingPointError,
    ShaftMode,
    check_operating_point,
)
from wetclutch_core.model import output_names
from wetclutch_core.parameters import field_names
from wetclutch_core.units import celsius_to_kelvin

NOMINAL = {"p_control": 1.6e6, "omega_in": 250.0, "T_oil": 313.15}


def test_every_nominal_field_is_a_parameter_and_every_bound_has_a_source(params):
    for var in INPUTS:
        assert var.nominal_field is None or var.nominal_field in field_names()
        e = var.envelope
        assert e.lower.value < e.upper.value and e.lower.source and e.upper.source
        for warn in (e.warn_below, e.warn_above):
            assert warn is None or (e.contains(warn.value) and warn.source)
        assert var.problems(var.nominal(params)) == []


def test_inputs_outside_the_envelope_are_refused_with_the_reason():
    with pytest.raises(OperatingPointError) as info:
        check_operating_point({**NOMINAL, "T_oil": celsius_to_kelvin(-73.0), "omega_in": -1.0})
    assert len(info.value.problems) == 2
    text = str(info.value)
    assert "oil temperature T_oil = 200.1" in text and "ln(T in degC)" in text
    assert "input speed omega_in = -1.0" in text


def test_edges_of_the_laws_give_warnings_not_errors():
    assert check_operating_point(NOMINAL) == []
    warnings = check_operating_point({**NOMINAL, "T_oil": celsius_to_kelvin(10.0)})
    assert len(warnings) == 1 and "20-120 degC" in warnings[0]
    assert "0-5 MPa" in check_operating_point({**NOMINAL, "p_control": 8e6})[0]


def test_inputs_unused_by_the_shaft_mode_are_ignored():
    check_operating_point({**NOMINAL, "omega_out_ext": math.nan, "T_load": math.inf})
    with pytest.raises(OperatingPointError, match="omega_out_ext"):
        check_operating_point({**NOMINAL, "omega_out_ext": math.nan}, ShaftMode.IMPOSED_SPEED)
    with pytest.raises(OperatingPointError, match="unknown input 'pressure'"):
        check_operating_point({"pressure": 1.0})


def test_output_table_is_the_models_column_list():
    for n in (1, 8):
        names = interface.output_names(n)
        assert names == output_names(n) and len(set(names)) == len(names)
    fmu = interface.fmu_output_variables(8)
    assert {v["name"] for v in fmu} >= {"torque", "gap[0]", "gap[8]", "contact_ratio[1]"}
    assert all(output_names(8)[v["output_index"]].split("_")[0] in v["name"].replace(
        "pair_", "").replace("[", "_") for v in fmu)


def test_display_values_convert_once_at_the_edge(params):
    shown = interface.nominal_display_values(params)
    scenario = paper_scenario(**shown)
    assert scenario.T_oil == pytest.approx(params.T_oil_nominal, rel=1e-15)
    assert scenario.omega_in == pytest.approx(params.omega_in_nominal, rel=1e-15)
    assert interface.port("torque") == ("torque", "output", "N*m")
    assert "| `T_load` | input | N*m |" in interface.variable_table_markdown()


def test_load_torque_mode_accelerates_the_hub_by_the_load_alone(params):
    """p = 0, w1 = 0, a driving load T_load = -10 N m: I_f w2' = T_v - T_load, with the film
    drag T_v = -k_v w2 tiny over 1 ms, so I_f w2(t) = 10 N m * t."""
    from wetclutch_core.solver import SolverOptions

    # W_res here is ~1.7e-4 J, far below the default atol_energy (1e-3 J): the bookkeeping is
    # checked with an energy tolerance that resolves it
    st = Stepper(params, SolverOptions(atol_energy=1e-9))
    st.set_inputs(0.0, 0.0, 313.15, T_load=-10.0, shaft_mode=ShaftMode.LOAD_TORQUE)
    st.advance(1e-3)
    w2 = st.outputs()["omega_out"]
    assert params.I_f * w2 == pytest.approx(10.0 * 1e-3, rel=1e-3)
    assert st.outputs()["W_res"] == pytest.approx(-0.5 * params.I_f * w2 * w2, rel=1e-2)


def test_load_torque_equal_to_the_resistance_reproduces_the_own_shaft(params):
    """While the shaft coasts down after the release (w2 >> shaft_speed_eps, so that
    T_r sgn(w2) = T_r), a load torque T_load = T_r gives the own shaft's run."""
    sc = paper_scenario()

    def run_to(st, t0, t1, **shaft):
        for k in range(round(t0 * 1e3), round(t1 * 1e3)):
            st.set_inputs(float(sc.pressure(k * 1e-3)), sc.omega_in, sc.T_oil, **shaft)
            st.advance((k + 1) * 1e-3)

    st = Stepper(params)
    run_to(st, 0.0, 2.0)  # engaged, w2 = w1
    saved = st.get_state()
    # the own shaft until it has slipped to 90 % of w1 (released, coasting, w2 still large)
    t_end = 2.0
    while st.outputs()["omega_out"] > 0.9 * sc.omega_in and t_end < 3.0:
        run_to(st, t_end, t_end + 1e-3)
        t_end += 1e-3
    finals = []
    for shaft in ({}, {"T_load": params.T_r, "shaft_mode": ShaftMode.LOAD_TORQUE}):
        st.set_state(saved)
        run_to(st, 2.0, t_end, **shaft)
        finals.append(st.outputs())
    assert finals[0]["omega_out"] < 0.99 * sc.omega_in  # released: coasting
    assert finals[1]["omega_out"] == pytest.approx(finals[0]["omega_out"], rel=1e-6)
    assert np.isfinite(finals[1]["W_res"])


def test_one_shaft_mode_switch_codes_and_refusals(params):
    """One switch (interface.ShaftMode, Integer codes like friction_law); no Boolean spelling."""
    assert SHAFT_MODES == {"own": 0, "imposed_speed": 1, "load_torque": 2}
    st = Stepper(params)
    for bad in (True, 3, -1, 1.0, "own"):
        with pytest.raises(ValueError, match="shaft_mode .* must be one of own = 0"):
            st.set_inputs(1e6, 100.0, 313.15, 10.0, shaft_mode=bad)
    assert st.shaft_mode == ShaftMode.OWN  # refused: the previous inputs are kept
    st.set_inputs(1e6, 100.0, 313.15, 10.0, shaft_mode=1)
    assert st.shaft_mode == ShaftMode.IMPOSED_SPEED
    with pytest.raises(TypeError):
        st.set_inputs(1e6, 100.0, 313.15, 10.0, True)  # the legacy external_shaft flag is gone
