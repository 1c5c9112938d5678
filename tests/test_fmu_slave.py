"""The FMU slave class in-process (no C wrapper): failure paths that a real FMU cannot provoke
on demand, the exact state serialization, and the bundled-core fallback."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "fmu_src"))
sys.path.insert(0, str(ROOT))

import wetclutch_fmu_slave as slave_module  # noqa: E402

from wetclutch_core.solver import SolverError  # noqa: E402


def started_slave() -> slave_module.WetClutchSlave:
    slave = slave_module.WetClutchSlave(instance_name="unit")
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    return slave


def vr_of(slave, name: str) -> int:
    return next(v.value_reference for v in slave.catalogue if v.name == name)


def messages(slave) -> list[tuple[int, str]]:
    return [(int(m.status), m.msg) for m in slave.log_queue]


def test_solver_failure_is_a_discard_at_the_last_successful_time(monkeypatch):
    slave = started_slave()
    assert slave.do_step(0.0, 0.01)
    before = slave.get_real([vr_of(slave, "gap[1]"), vr_of(slave, "x[0]")])

    def failing_advance(stepper, t_next, *tracking):
        stepper.state.t = 0.013  # the core leaves its state at the last accepted step
        stepper.state.y[:] = np.nan
        raise SolverError("step size fell below h_min", 0.013)

    # the slave advances through fmu_metrics.advance_stepper (stepper.advance with the metric
    # trackers folded in)
    monkeypatch.setattr(slave_module, "advance_stepper", failing_advance)
    assert slave.do_step(0.01, 0.01) is False  # pythonfmu answers fmi2Discard
    status, text = messages(slave)[-1]
    assert status == 2 and "last successful time 0.01" in text and "h_min" in text
    assert slave._stepper.t == 0.01
    assert slave.get_real([vr_of(slave, "gap[1]"), vr_of(slave, "x[0]")]) == before


def test_unexpected_exceptions_never_escape(monkeypatch):
    slave = started_slave()
    monkeypatch.setattr(slave_module, "advance_stepper", lambda *args: 1 / 0)
    assert slave.do_step(0.0, 0.01) is False
    assert "ZeroDivisionError" in messages(slave)[-1][1]
    assert math.isnan(slave.get_real([10_000])[0])  # unknown value reference: logged, NaN
    assert "not a variable of type Real" in messages(slave)[-1][1]
    slave.set_real([vr_of(slave, "p_control")], ["not a number"])
    assert messages(slave)[-1][0] == 3


def test_serialized_state_round_trips_exactly_even_with_nan_inputs():
    slave = started_slave()
    for k in range(20):
        assert slave.do_step(k * 1e-3, 1e-3)
    slave.set_real([vr_of(slave, "omega_out_ext")], [math.nan])
    state = slave._get_fmu_state()
    data = slave_module.WetClutchSlave._fmu_state_to_bytes(state)
    back = slave_module.WetClutchSlave._fmu_state_from_bytes(data)
    assert back["stepper"].t == state["stepper"].t and back["stepper"].h == state["stepper"].h
    assert np.array_equal(back["stepper"].y, state["stepper"].y)
    assert np.array_equal(back["stepper"].counters, state["stepper"].counters)
    assert math.isnan(back["values"]["omega_out_ext"])
    assert {k: v for k, v in back["values"].items() if k != "omega_out_ext"} == \
        {k: v for k, v in state["values"].items() if k != "omega_out_ext"}


def test_the_metric_trackers_are_in_the_serialized_state_and_validated():
    """The metric outputs' trackers (wetclutch_core.fmu_metrics) round-trip exactly; a state
    whose trackers cannot be (not finite, a lock-up time below -1..0, a wrong count) is
    refused at deserialization with the reason."""
    import json

    slave = started_slave()
    peak = vr_of(slave, "peak_torque")
    for k in range(20):
        slave.set_real([vr_of(slave, "p_control")], [1.6e6])
        assert slave.do_step(k * 1e-3, 1e-3)
    assert slave.get_real([peak])[0] > 0.0
    state = slave._get_fmu_state()
    data = slave_module.WetClutchSlave._fmu_state_to_bytes(state)
    back = slave_module.WetClutchSlave._fmu_state_from_bytes(data)
    from wetclutch_core.fmu_metrics import N_TRACK, TR_LOCKUP_TIME, TR_PEAK_TORQUE

    assert back["metrics"] == state["metrics"] and len(state["metrics"]) == N_TRACK
    for slot, value, says in ((TR_PEAK_TORQUE, float("nan"), "not finite"),
                              (TR_LOCKUP_TIME, -0.5, "lockup_time"),
                              (None, 0.0, "values, not")):
        doc = json.loads(data)
        if slot is None:
            doc["metrics"].append(float(value).hex())
        else:
            doc["metrics"][slot] = float(value).hex()
        bad = slave_module.WetClutchSlave._fmu_state_from_bytes(json.dumps(doc).encode())
        assert bad["format"] == "invalid" and says in bad["reason"], bad
    # restored, the outputs are the saved trackers'
    other = started_slave()
    other._set_fmu_state(back)
    assert other.get_real([peak]) == slave.get_real([peak])


def test_parameters_are_validated_by_the_core():
    slave = slave_module.WetClutchSlave(instance_name="unit")
    slave.enter_initialization_mode()  # gets are allowed from here on (FMI 2.0 sec. 4.2.4)
    slave.set_real([vr_of(slave, "R_i")], [0.5])  # larger than R_o
    status, text = messages(slave)[-1]
    assert status == 3 and "R_i" in text and "smaller than R_o" in text
    assert slave.get_real([vr_of(slave, "R_i")]) != [0.5]


def test_catalogue_inputs_and_outputs_come_from_the_interface_table():
    from wetclutch_core import interface

    params = slave_module.default_parameters()
    catalogue = slave_module.build_catalogue(params)
    inputs = [v for v in catalogue if v.causality == "input"]
    assert [(v.name, v.unit, v.display_unit, v.start, v.min, v.max) for v in inputs] == [
        (d["name"], d["unit"], d["display_unit"], d["start"], d["min"], d["max"])
        for d in interface.fmu_input_variables(params)]
    core_outputs = [v for v in catalogue if v.output_index is not None]
    assert [(v.name, v.unit, v.output_index) for v in core_outputs] == [
        (d["name"], d["unit"], d["output_index"])
        for d in interface.fmu_output_variables(params.n_pairs)]
    names = interface.output_names(params.n_pairs)
    assert names[core_outputs[0].output_index] == "omega_out"
    assert names[next(v.output_index for v in catalogue if v.name == "gap[8]")] == "gap_8"
    coded = {v.name: (v.kind, v.declared_type.name) for v in catalogue if v.declared_type}
    assert coded == {"friction_law": ("Integer", "FrictionLaw")}


def test_docs_variable_table_is_generated_from_the_catalogue():
    import build_fmu

    assert not build_fmu.docs_are_stale(), "run: python build_fmu.py --update-docs"
    table = build_fmu.current_variable_table()
    for name in ("T_load", "shaft_mode", "friction_law", "power_loss", "engaged"):
        assert f"| `{name}` |" in table, name
    assert "`gap[0..8]`" in table and "`contact_ratio[1..8]`" in table
    text = (ROOT / "docs" / "FMU.md").read_text(encoding="utf-8")
    edited = text.replace("| `T_load` | input |", "| `T_load` | output |")
    assert build_fmu.docs_with_variable_table(edited, table) == text


def test_instantiation_loads_the_python_paths_kernels_and_leaves_no_trace(monkeypatch):
    """The kernels a first get or step would load are loaded by the constructor (numba loads
    cached code at a function's first call), without a message of failure, and the instance
    then runs as one that did not load them: the same outputs after the same steps."""
    from wetclutch_core.fmu_metrics import advance_tracked  # integrate with the trackers
    from wetclutch_core.model import output_row_damping

    loaded = started_slave()
    assert advance_tracked.signatures and output_row_damping.signatures
    assert not [m for _, m in messages(loaded) if "kernels not loaded" in m]
    monkeypatch.setattr(slave_module.WetClutchSlave, "_load_kernels", lambda self: None)
    plain = started_slave()
    outputs = [v.value_reference for v in plain.catalogue if v.causality == "output"
               and v.kind == "Real"]
    p = vr_of(plain, "p_control")
    for k in range(5):
        for s in (loaded, plain):
            s.set_real([p], [3e5 * (k + 1)])
            assert s.do_step(k * 1e-3, 1e-3)
        assert loaded.get_real(outputs) == plain.get_real(outputs)


def test_a_kernel_that_cannot_be_loaded_at_instantiation_is_an_event_not_a_failure(
        monkeypatch):
    def broken(*_args, **_kwargs):
        raise RuntimeError("no stepper today")

    monkeypatch.setattr(slave_module, "Stepper", broken)
    slave = slave_module.WetClutchSlave(instance_name="unit")
    assert [m for _, m in messages(slave) if "kernels not loaded at instantiation" in m]


def test_a_value_refused_after_others_were_applied_undoes_the_whole_call():
    """Each value is checked first against the set as it is: R_o = 0.07 passes (R_i = 0.06),
    R_i = 0.08 passes against R_o = 0.094, but not after R_o = 0.07 was applied: the call is
    undone, R_o and the held input included."""
    slave = slave_module.WetClutchSlave(instance_name="unit")
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    names = ("R_o", "p_control", "R_i")
    before = slave.get_real([vr_of(slave, n) for n in names])
    slave.log_queue.clear()
    slave.set_real([vr_of(slave, n) for n in names], [0.07, 1.0e6, 0.08])
    texts = [text for status, text in messages(slave) if status == 3]
    assert any("R_i" in t and "smaller than R_o" in t for t in texts), texts
    assert "none of the 3 values applied" in texts[-1]
    assert slave.get_real([vr_of(slave, n) for n in names]) == before
    assert slave._params.R_o == before[0]
    slave.exit_initialization_mode()
    assert slave.do_step(0.0, 1e-3)


def test_a_refused_input_set_leaves_the_steppers_inputs_as_they_were():
    slave = started_slave()
    assert slave.do_step(0.0, 1e-3)
    inputs = slave._stepper.inputs.copy()
    slave.set_real([vr_of(slave, "p_control"), vr_of(slave, "k_s")], [1.0e6, -1.0])
    assert messages(slave)[-1][0] == 3
    assert np.array_equal(slave._stepper.inputs, inputs)
    assert slave.do_step(1e-3, 1e-3)


def test_a_fitted_start_value_is_described_as_fitted_not_as_its_fields_assumption():
    """Issue 29 item 23: the modelDescription said "[assumed]" of the values the default set
    fits; each parameter's description names where its start value comes from."""
    from wetclutch_core.parameters import parameter_sources

    sources = parameter_sources(None)
    fitted = [name for name, text in sources.items() if text.startswith("fitted")]
    assert fitted  # the default set fits some values
    slave = slave_module.WetClutchSlave(instance_name="unit")
    by_name = {v.name: v for v in slave.catalogue}
    for name in fitted:
        assert f"[{sources[name]}]" in by_name[name].description, name
        assert "[assumed]" not in by_name[name].description, by_name[name].description
