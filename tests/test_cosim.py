"""The co-simulation master and the drivetrain inertia FMU: coupled runs against the monolithic
clutch FMU, the instability of naive coupling at lock-up, the interface solver, the CLI.

The FMUs and the .ssp are built once per session into a temporary folder.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import build_fmu  # noqa: E402
from wetclutch_core import cli  # noqa: E402
from wetclutch_core.cosim import study as cosim  # noqa: E402
from wetclutch_core.parameters import load_parameters  # noqa: E402

fmpy = pytest.importorskip("fmpy")
from fmpy import read_model_description  # noqa: E402


@pytest.fixture(scope="session")
def built(tmp_path_factory) -> dict[str, Path]:
    artefacts, problems = build_fmu.build_all(tmp_path_factory.mktemp("cosim_dist"),
                                              report=lambda _: None)
    assert problems == []
    return {a.name: a for a in artefacts}


@pytest.fixture(scope="session")
def system(built):
    with cosim.read_system(built["WetClutchDrivetrain.ssp"]) as description:
        yield description


@pytest.fixture(scope="session")
def implicit_1ms(system):
    """The paper scenario (4 s) coupled implicitly at 1 ms, and the monolithic run."""
    coupled = cosim.run_coupled(system, cosim.CouplingOptions(method="implicit", step=1e-3))
    mono = cosim.run_monolithic(system, 1e-3)
    return coupled, mono, cosim.compare(coupled, mono, system)


def test_implicit_coupling_at_1ms_meets_the_acceptance_against_the_monolithic_run(implicit_1ms):
    coupled, _, report = implicit_1ms
    assert report["acceptance"] == {"engagement_time_within_1pct": True,
                                    "disengagement_time_within_2pct": True,
                                    "locked_ripple_below_2pct_of_T_r": True}, report["difference"]
    assert coupled.counters["unconverged_steps"] == 0
    assert abs(report["difference"]["gap_deviation_coefficient_rel"]) < 0.01
    assert report["coupled"]["engagement_time_s"] > 0.2  # it did engage, after the onset


def test_coupled_shaft_follows_the_monolithic_shaft_and_conserves_energy(implicit_1ms):
    coupled, mono, _ = implicit_1ms
    w1 = float(mono["clutch.omega_in"][0])
    assert np.max(np.abs(coupled.shaft_speed - mono.shaft_speed)) < 0.02 * w1
    # the drivetrain's energy balance: work received - work lost = kinetic energy (starts at 0)
    balance = coupled["drivetrain.W_drive"] - coupled["drivetrain.W_res"]
    np.testing.assert_allclose(balance, coupled["drivetrain.kinetic_energy"],
                               atol=1e-6 * np.max(coupled["drivetrain.W_drive"]))
    assert coupled.shaft_speed[-1] < 1e-3 * w1  # coasted down to rest, never reversed
    assert np.min(coupled.shaft_speed) >= 0.0


@pytest.mark.parametrize("method", ["jacobi", "gauss-seidel"])
def test_naive_coupling_chatters_at_lock_up_where_implicit_coupling_does_not(system, method):
    h, t_end = 1e-2, 1.0  # the locked window ends at t_end: no release needed for this check
    mono = cosim.run_monolithic(system, h, t_end)
    naive = cosim.compare(cosim.run_coupled(system, cosim.CouplingOptions(method, h, t_end)),
                          mono, system)
    implicit = cosim.compare(cosim.run_coupled(system, cosim.CouplingOptions("implicit", h,
                                                                             t_end)),
                             mono, system)
    window = naive["locked_window_s"]
    assert window[0] < window[1] <= t_end
    # limit cycle: the torque reverses (negative) inside the locked phase, p-p several T_r
    assert naive["difference"]["locked_torque_peak_to_peak_per_T_r"] > 2.0
    assert implicit["difference"]["locked_torque_peak_to_peak_per_T_r"] < 0.02
    assert abs(implicit["difference"]["engagement_time_rel"]) < \
        abs(naive["difference"]["engagement_time_rel"])


def test_parameter_set_from_the_package_is_applied_to_both_fmus(built):
    table1 = load_parameters("paper_table1")
    with cosim.read_system(built["WetClutchDrivetrain.ssp"], "paper_table1") as description:
        assert description.parameter_set == "paper_table1"
        clutch = cosim._instantiate(description, "clutch")
        shaft = cosim._instantiate(description, "drivetrain")
        try:
            assert clutch.fmu.getReal([clutch.vr("k_s"), clutch.vr("A_p")]) == \
                [table1.k_s, table1.A_p]
            assert clutch.fmu.getBoolean([clutch.vr("external_output_shaft")]) == [True]
            assert shaft.fmu.getReal([shaft.vr("I_f"), shaft.vr("T_r")]) == \
                [table1.I_f, table1.T_r]
        finally:
            clutch.close()
            shaft.close()
        with pytest.raises(cosim.CosimError, match="available: paper_calibrated, paper_table1"):
            cosim.read_system(built["WetClutchDrivetrain.ssp"], "paper_table9")


def test_interface_solver_finds_the_locked_speed_on_a_smoothed_torque_step():
    # shaft after one backward-Euler step, driven by a tanh clutch (the lock-up situation)
    w_n, w1, h, inertia, t_max, t_r, eps = 249.95, 250.0, 1e-3, 0.3, 730.0, 460.0, 0.01
    calls = []

    def shaft_speed_after_step(x: float) -> float:
        calls.append(x)
        return w_n + h / inertia * (t_max * math.tanh((w1 - x) / eps) - t_r)

    x, iterations, converged, slope = cosim.solve_interface(shaft_speed_after_step, w_n, -1.0,
                                                            1e-9, 60, 0.0)
    assert converged and calls[-1] == x
    assert abs(shaft_speed_after_step(x) - x) <= 1e-9
    assert 0.0 < w1 - x < 5 * eps  # locked: slip of the order of slip_eps
    assert slope < -100.0  # the interface Jacobian 1 + h/I dT/dslip, learnt by secants
    assert iterations <= 40


def test_drivetrain_fmu_declares_units_and_the_clutch_sets_shaft_values(built):
    md = read_model_description(str(built["drivetrain_inertia.fmu"]))
    variables = {v.name: v for v in md.modelVariables}
    params = load_parameters()
    assert float(variables["I_f"].start) == params.I_f
    assert float(variables["T_r"].start) == params.T_r
    assert float(variables["shaft_speed_eps"].start) == params.shaft_speed_eps
    assert float(variables["viscous_damping"].start) == 0.0
    assert {n: variables[n].unit for n in ("torque", "omega", "angle", "I_f",
                                           "viscous_damping")} == {
        "torque": "N*m", "omega": "rad/s", "angle": "rad", "I_f": "kg*m2",
        "viscous_damping": "N*m*s/rad"}
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert fmpy.validation.validate_fmu(str(built["drivetrain_inertia.fmu"])) == []


def test_drivetrain_fmu_replays_a_restored_state_and_discards_a_nan_torque(built, tmp_path):
    from fmpy.fmi1 import FMICallException

    values = {"viscous_damping": cosim.ParameterValue("Real", "2.0")}
    shaft = cosim.FmuInstance("shaft", built["drivetrain_inertia.fmu"], tmp_path, values)
    vr_t, vr_w = shaft.vr("torque"), shaft.vr("omega")
    try:
        shaft.fmu.setReal([vr_t], [600.0])
        for k in range(50):
            shaft.do_step(k * 1e-3, 1e-3)
        saved = shaft.fmu.serializeFMUstate(shaft.fmu.getFMUstate())
        ahead = []
        for k in range(50, 80):
            shaft.fmu.setReal([vr_t], [600.0 - 10.0 * k])
            shaft.do_step(k * 1e-3, 1e-3)
            ahead.append(shaft.fmu.getReal([vr_w])[0])
        shaft.fmu.setFMUstate(shaft.fmu.deSerializeFMUstate(saved))
        replay = []
        for k in range(50, 80):
            shaft.fmu.setReal([vr_t], [600.0 - 10.0 * k])
            shaft.do_step(k * 1e-3, 1e-3)
            replay.append(shaft.fmu.getReal([vr_w])[0])
        assert replay == ahead
        with pytest.raises(FMICallException):  # refused at once: fmi2Error (held, logged)
            shaft.fmu.setReal([vr_t], [math.nan])
        with pytest.raises(FMICallException):
            shaft.fmu.doStep(currentCommunicationPoint=0.08, communicationStepSize=1e-3)
        assert "torque = nan" in shaft.messages[-1][1]
        assert shaft.fmu.getReal([vr_w])[0] == replay[-1]  # state kept at the step's start
    finally:
        shaft.close()


def test_cosim_command_prints_json_metrics_and_differences(built, capsys):
    ssp = str(built["WetClutchDrivetrain.ssp"])
    assert cli.main(["cosim", "--ssp", ssp, "--t-end", "0.7", "--step", "2e-3", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["method"] == "implicit" and report["step_s"] == 2e-3
    assert set(report["coupled"]) >= {"engagement_time_s", "disengagement_time_s",
                                      "gap_deviation_coefficient",
                                      "locked_torque_peak_to_peak_Nm"}
    assert report["acceptance"]["engagement_time_within_1pct"]
    assert cli.main(["cosim", "--ssp", str(Path(ssp).with_name("missing.ssp"))]) == 2
    assert "no SSP file" in capsys.readouterr().err
    assert cli.main(["cosim", "--ssp", ssp, "--t-end", "0.0105", "--step", "1e-3"]) == 2
    assert "not a whole number of steps" in capsys.readouterr().err


def test_drivetrain_step_after_terminate_is_discarded_with_the_reset_hint():
    sys.path.insert(0, str(ROOT / "fmu_src"))
    from drivetrain_inertia_slave import DrivetrainInertiaSlave

    slave = DrivetrainInertiaSlave(instance_name="terminated")
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    assert slave.do_step(0.0, 1e-3)
    slave.terminate()
    assert slave.do_step(1e-3, 1e-3) is False  # fmi2Discard
    assert "call fmi2Reset first" in slave.log_queue[-1].msg
