"""The project's co-simulation master on the shipped .ssp: the compliant-driveline coupling at
1 ms against the monolithic clutch FMU, the linear stability analysis against the runs, the
memory and time budget, the interface solver, the drivetrain FMU, the kernel's load torque.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from wetclutch_core import cli
from wetclutch_core.cosim import coupling, stability
from wetclutch_core.cosim.compare import compare, scenario_of
from wetclutch_core.cosim.instance import FmuInstance
from wetclutch_core.cosim.ssp_package import default_parameter_set, parameter_set_names
from wetclutch_core.cosim.system import CosimError, ParameterValue, read_system
from wetclutch_core.metrics import compute_metrics
from wetclutch_core.parameters import FRICTION_LAWS, load_parameters
from wetclutch_core.scenarios import nominal_scenario
from wetclutch_core.solver import Stepper, simulate

ROOT = Path(__file__).resolve().parents[1]
pytest.importorskip("fmpy")


@pytest.fixture(scope="session")
def system(cosim_dist):
    with read_system(cosim_dist["WetClutchDrivetrain.ssp"]) as description:
        yield description


@pytest.fixture(scope="session")
def mono_1ms(system):
    return coupling.run_monolithic(system, 1e-3)


def engaged_by(step: float, margin: float = 0.3) -> float:
    """A stop time ``margin`` after the default set's engagement on its nominal scenario
    (the run the package's input table describes), a whole number of ``step``s."""
    params = load_parameters()
    t_e = compute_metrics(simulate(params, nominal_scenario(params))).engagement_time_s
    return math.ceil((t_e + margin) / step) * step


@pytest.mark.parametrize("method", ["jacobi", "gauss-seidel"])
def test_plain_masters_at_1ms_engage_and_hold_like_the_monolithic_clutch(system, mono_1ms,
                                                                         method):
    run = coupling.run_coupled(system, coupling.CouplingOptions(method, 1e-3))
    report = compare(run, mono_1ms, system)
    assert all(report["acceptance"].values()), report["difference"]
    assert run.counters["rollbacks"] == 0
    assert report["coupled"]["engagement_time_s"] > 0.35  # engaged after the pressure rise
    # the hub follows the input drum while locked: the clutch holds
    locked = (run.times > report["locked_window_s"][0]) & (run.times < 2.0)
    w1 = float(run["clutch.omega_in"][0])
    assert np.all(np.abs(run["clutch.slip"][locked]) < 1e-3 * w1)
    torque = run["clutch.torque"][locked]
    assert abs(np.mean(torque) - report["T_r_Nm"]) < 0.01 * report["T_r_Nm"]


def test_cosim_reads_t_e_and_the_peak_torque_from_the_clutch_fmus_own_outputs(system):
    """The report's engagement time and peak torque are the clutch FMU's lockup_time and
    peak_torque (read at its own solver steps): the peak is simulate's within 1 % at 1 ms and
    at 10 ms, where the largest recorded torque misses the lock-up spike by more; an FMU
    without those outputs still gets the metrics of its recorded series."""
    params = load_parameters(system.parameter_set)
    t_end = 1.5
    reference = compute_metrics(simulate(params, scenario_of(system, params, t_end)))
    runs = {h: coupling.run_monolithic(system, h, t_end) for h in (1e-3, 1e-2)}
    coupled = coupling.run_coupled(system, coupling.CouplingOptions("gauss-seidel", 1e-2, t_end))
    report = compare(coupled, runs[1e-2], system)
    read = ["engagement_time_s", "lockup_overshoot_Nm", "peak_torque_Nm"]
    assert report["metrics_from_fmu_outputs"] == {"coupled": read, "monolithic": read}
    for label, run in (("coupled", coupled), ("monolithic", runs[1e-2])):
        assert report[label]["engagement_time_s"] == run["clutch.lockup_time"][-1] > 0.35
        assert report[label]["peak_torque_Nm"] == run["clutch.peak_torque"][-1]
        # the release (2 s) is not reached: the FMU's -1 is "not reached"
        assert run["clutch.lockup_overshoot"][-1] == -1.0
        assert math.isnan(report[label]["lockup_overshoot_Nm"])
    for h, run in runs.items():
        peak = run["clutch.peak_torque"][-1]
        assert peak == pytest.approx(reference.peak_torque_Nm, rel=0.01), h
        assert np.max(np.abs(run["clutch.torque"])) <= peak
    assert np.max(np.abs(runs[1e-2]["clutch.torque"])) < 0.99 * reference.peak_torque_Nm
    older = dataclasses.replace(coupled, series={
        k: v for k, v in coupled.series.items()
        if k not in ("clutch.lockup_time", "clutch.peak_torque", "clutch.lockup_overshoot")})
    fallback = compare(older, runs[1e-2], system)
    assert fallback["metrics_from_fmu_outputs"]["coupled"] == []
    assert fallback["coupled"]["peak_torque_Nm"] == np.max(np.abs(older["clutch.torque"]))


def test_implicit_reference_agrees_with_gauss_seidel_and_the_driveline_conserves_energy(
        system, mono_1ms):
    implicit = coupling.run_coupled(system, coupling.CouplingOptions("implicit", 1e-3, 1.0))
    gs = coupling.run_coupled(system, coupling.CouplingOptions("gauss-seidel", 1e-3, 1.0))
    assert implicit.counters["rollbacks"] > 0
    assert np.max(np.abs(implicit.shaft_speed - gs.shaft_speed)) < 0.02 * 250.0
    d = implicit.series
    stored = d["drivetrain.kinetic_energy"] + d["drivetrain.spring_energy"]
    balance = d["drivetrain.W_drive"] - d["drivetrain.W_res"] - d["drivetrain.W_damp"]
    np.testing.assert_allclose(balance, stored, atol=1e-4 * np.max(d["drivetrain.W_drive"]))


def test_stability_analysis_of_the_shipped_and_the_previous_exchange(system):
    lin = stability.linearisation_of(system)
    assert lin.hub_inertia + lin.load_inertia == pytest.approx(load_parameters().I_f)
    assert lin.hub_model  # the ssd connects drivetrain.torque_coupling and the hub model
    for method in stability.MASTERS:
        assert stability.worst_radius(method, lin, 1e-2) <= 1.0 + 1e-9
    # the previous exchange (hub speed, step-mean torque): Jacobi chatters past ~1.3 ms
    old = dataclasses.replace(lin, hub_model=False)
    assert stability.worst_radius("jacobi", old, 1e-3) <= 1.0 + 1e-9
    assert stability.worst_radius("jacobi", old, 5e-3) > 1.4
    assert stability.worst_radius("gauss-seidel", old, 3e-3) <= 1.0 + 1e-9
    assert 1e-3 < stability.largest_stable_step("jacobi", old) < 5e-3
    # the step mean delays the exchange by half a step more than the end-of-step torque
    end = dataclasses.replace(old, mean_torque=False)
    for method in ("jacobi", "gauss-seidel"):
        assert stability.largest_stable_step(method, old) \
            < stability.largest_stable_step(method, end)
    assert 1.6e-3 < stability.largest_stable_step("jacobi", end) < 1.7e-3
    # the old interface (the whole shaft behind a speed input) needed h below ~15 us
    assert stability.rigid_coupling_bound(0.3, 4e4) < 2e-5
    # the analysis holds for the nonlinear FMUs: Jacobi at 5 ms engages and holds
    t_end = engaged_by(5e-3)
    mono = coupling.run_monolithic(system, 5e-3, t_end)
    jacobi = coupling.run_coupled(system, coupling.CouplingOptions("jacobi", 5e-3, t_end))
    assert compare(jacobi, mono, system)["difference"][
        "locked_torque_peak_to_peak_per_T_r"] < 0.02


def test_absurd_stop_time_is_refused_before_work_and_long_runs_are_decimated(system,
                                                                              monkeypatch):
    with pytest.raises(CosimError, match="budget is 2e\\+06"):
        coupling.run_coupled(system, coupling.CouplingOptions("jacobi", 1e-3, 1e5))
    monkeypatch.setattr(coupling, "MAX_SAMPLES", 50)
    run = coupling.run_coupled(system, coupling.CouplingOptions("jacobi", 1e-3, 0.3))
    assert run.counters["record_stride"] == 7 and run.times.size <= 50
    assert run.times[-1] == pytest.approx(0.294) and np.all(np.diff(run.times) > 0)


def test_interface_solver_finds_the_root_of_a_steep_decreasing_residual():
    calls = []

    def shaft_torque_after_step(x: float) -> float:  # steep near the locked state
        calls.append(x)
        return 460.0 + 300.0 * math.tanh((500.0 - x) / 2.0)

    x, iterations, converged, slope = coupling.solve_interface(shaft_torque_after_step, 0.0,
                                                               -1.0, 1e-9, 60)
    assert converged and calls[-1] == x
    assert abs(shaft_torque_after_step(x) - x) <= 1e-9
    assert slope <= -1.0 and iterations <= 40


def test_parameter_sets_of_the_package_reach_every_fmu(cosim_dist):
    # a set other than the bound default (its values then differ from the FMUs' start
    # values), one with another friction law where the package carries one (an Integer code
    # in the .ssv); the hub's I_f = 0.1 is the system's own binding
    default = default_parameter_set()
    others = [n for n in parameter_set_names() if n != default] or [default]
    law = load_parameters(default).friction_law
    chosen = next((n for n in others if load_parameters(n).friction_law != law), others[0])
    table1 = load_parameters(chosen)
    ssp = cosim_dist["WetClutchDrivetrain.ssp"]
    with read_system(ssp, chosen) as description:
        assert description.parameter_set == chosen
        assert description.bound_parameter_set == default  # what libcosim and ecos apply
        clutch = coupling._instantiate(description, "clutch")
        shaft = coupling._instantiate(description, "drivetrain")
        try:
            assert clutch.fmu.getReal([clutch.vr("k_s"), clutch.vr("A_p"), clutch.vr("I_f")]) \
                == [table1.k_s, table1.A_p, 0.1]
            assert shaft.fmu.getReal([shaft.vr("I_load"), shaft.vr("T_r")]) == \
                [table1.I_f - 0.1, table1.T_r]
            assert clutch.fmu.getInteger([clutch.vr("friction_law")]) == \
                [FRICTION_LAWS[table1.friction_law]]
        finally:
            clutch.close()
            shaft.close()
    # the sets an SSP can carry (cosim.ssp_package.parameter_set_names), not a typed list
    with pytest.raises(CosimError, match="available: " + ", ".join(parameter_set_names())):
        read_system(ssp, "paper_table9")


def test_a_parameter_the_fmu_refuses_is_a_cosim_error_naming_it(cosim_dist, tmp_path, capsys):
    """fmpy raises FMICallException from setReal when the FMU returns fmi2Error (k_s = -1 in
    the bound .ssv); the master reports the component, the parameter, the value and the
    FMU's reason, as a CosimError (the CLI: exit 2, no traceback)."""
    import re
    import zipfile

    from wetclutch_core.cosim.ssp_package import binding_source, default_parameter_set

    ssp = cosim_dist["WetClutchDrivetrain.ssp"]
    bad = tmp_path / "bad_k_s.ssp"
    member = binding_source(default_parameter_set(), "clutch")
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(bad, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == member:
                data, count = re.subn(rb'(name="k_s"[^>]*>\s*<ssv:Real value=")[^"]+',
                                      rb"\g<1>-1.0", data)
                assert count == 1
            dst.writestr(info, data)
    with read_system(bad) as description:
        with pytest.raises(CosimError, match=r"clutch: the FMU refused the parameter "
                                             r"k_s = -1\.0 N/m \(status 3\): k_s = -1\.0 "
                                             r"rejected"):
            coupling._instantiate(description, "clutch")
    assert cli.main(["cosim", "--ssp", str(bad), "--t-end", "0.01"]) == 2
    err = capsys.readouterr().err
    assert "k_s = -1.0" in err and "Traceback" not in err


def test_drivetrain_fmu_replays_a_restored_state_and_discards_a_nan_hub_speed(cosim_dist,
                                                                             tmp_path):
    from fmpy.fmi1 import FMICallException

    values = {"viscous_damping": ParameterValue("Real", "2.0")}
    shaft = FmuInstance("shaft", cosim_dist["drivetrain_inertia.fmu"], tmp_path, values)
    vr_u, vr_t = shaft.vr("omega_hub"), [shaft.vr("torque"), shaft.vr("torque_mean")]
    try:
        def steps(k0, k1):
            out = []
            for k in range(k0, k1):
                shaft.fmu.setReal([vr_u], [0.5 * k])
                shaft.do_step(k * 1e-3, 1e-3)
                out.append(shaft.fmu.getReal(vr_t)[1])
            return out

        steps(0, 50)
        saved = shaft.fmu.serializeFMUstate(shaft.fmu.getFMUstate())
        ahead = steps(50, 80)
        shaft.fmu.setFMUstate(shaft.fmu.deSerializeFMUstate(saved))
        assert steps(50, 80) == ahead and ahead[-1] > 0.0
        shaft.fmu.setReal([vr_u], [math.nan])
        with pytest.raises(FMICallException):
            shaft.fmu.doStep(currentCommunicationPoint=0.08, communicationStepSize=1e-3)
        assert "omega_hub = nan" in shaft.messages[-1][1]
    finally:
        shaft.close()


def test_drivetrain_fmu_hands_over_the_impulse_of_its_step(cosim_dist, tmp_path):
    # the load spinning fast (tanh(w / eps) = 1) without bearing damping: its momentum
    # balance over a step is I_load (w+ - w) = h (torque_mean - T_r), whatever the shaft does
    values = {"omega_start": ParameterValue("Real", "200.0"),
              "solver_rtol": ParameterValue("Real", "1e-9")}
    shaft = FmuInstance("shaft", cosim_dist["drivetrain_inertia.fmu"], tmp_path, values)
    names = ("torque", "torque_mean", "omega", "I_load", "T_r")
    vrs = [shaft.vr(n) for n in names]
    try:
        read = dict(zip(names, shaft.fmu.getReal(vrs), strict=True))
        assert read["torque_mean"] == read["torque"]  # before the first step
        h, gaps = 1e-3, []
        for k in range(40):
            shaft.fmu.setReal([shaft.vr("omega_hub")], [230.0 + 3.0 * k])  # a hub speeding up
            shaft.do_step(k * h, h)
            now = dict(zip(names, shaft.fmu.getReal(vrs), strict=True))
            impulse = h * (now["torque_mean"] - now["T_r"])
            assert now["I_load"] * (now["omega"] - read["omega"]) \
                == pytest.approx(impulse, rel=1e-6, abs=1e-9)
            gaps.append(abs(now["torque_mean"] - now["torque"]))
            read = now
        assert max(gaps) > 1.0  # the end value would hand over a different impulse
    finally:
        shaft.close()


def test_one_ms_coupling_is_close_to_the_converged_co_simulation(system):
    # the driveline's compliance is physics (the converged run differs from the rigid
    # monolithic clutch by it); the coupling error at 1 ms is what the exchange adds
    t_end = engaged_by(1e-3)
    reference = coupling.run_coupled(system, coupling.CouplingOptions("implicit", 2e-4, t_end))
    mono = coupling.run_monolithic(system, 1e-3, t_end)
    t_ref = compare(reference, mono, system)["coupled"]["engagement_time_s"]
    for method in ("jacobi", "gauss-seidel"):
        run = coupling.run_coupled(system, coupling.CouplingOptions(method, 1e-3, t_end))
        t_e = compare(run, mono, system)["coupled"]["engagement_time_s"]
        assert abs(t_e / t_ref - 1.0) < 5e-3, (method, t_e, t_ref)


def test_hub_mode_of_the_kernel_takes_the_load_torque_the_coupled_clutch_is_given():
    from wetclutch_core.interface import ShaftMode

    params = load_parameters().replace(I_f=0.1)  # the hub of wetclutch_core.cosim.driveline
    light, heavy = Stepper(params), Stepper(params)
    light.set_inputs(1.6e6, 250.0, 313.15, T_load=100.0, shaft_mode=ShaftMode.LOAD_TORQUE)
    heavy.set_inputs(1.6e6, 250.0, 313.15, T_load=200.0, shaft_mode=ShaftMode.LOAD_TORQUE)
    for s in (light, heavy):
        s.advance(0.3)
    assert heavy.outputs()["omega_out"] < light.outputs()["omega_out"]


def test_cosim_command_prints_json_and_refuses_bad_runs(cosim_dist, capsys, tmp_path):
    ssp = str(cosim_dist["WetClutchDrivetrain.ssp"])
    t_end = f"{engaged_by(2e-3, 0.15):.3f}"
    assert cli.main(["cosim", "--ssp", ssp, "--t-end", t_end, "--step", "2e-3", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["method"] == "gauss-seidel" and report["step_s"] == 2e-3
    assert report["acceptance"]["engagement_time_within_2pct"]
    assert cli.main(["cosim", "--ssp", str(Path(ssp).with_name("missing.ssp"))]) == 2
    assert "no SSP file" in capsys.readouterr().err
    assert cli.main(["cosim", "--ssp", ssp, "--t-end", "0.0105", "--step", "1e-3"]) == 2
    assert "not a whole number of steps" in capsys.readouterr().err
    assert cli.main(["cosim", "--ssp", ssp, "--t-end", "1e5"]) == 2
    assert "budget" in capsys.readouterr().err
    # a run that ends before the engagement says so instead of printing NaN
    assert cli.main(["cosim", "--ssp", ssp, "--t-end", "0.2"]) == 0
    out = capsys.readouterr().out
    assert "not reached" in out and "does not engage by 0.2 s" in out
    assert "nan" not in out.lower()
    blocker = tmp_path / "a_file"
    blocker.write_text("", encoding="utf-8")
    # refused before the study's minutes of runs
    assert cli.main(["cosim", "--ssp", ssp, "--study", str(blocker / "docs")]) == 2
    assert "a file" in capsys.readouterr().err


def test_drivetrain_fmu_carries_the_cores_step_control_and_its_shaft_declarations(cosim_dist):
    import zipfile

    from wetclutch_core.cosim.driveline import DRIVETRAIN_FIELDS, drivetrain_declarations

    with zipfile.ZipFile(cosim_dist["drivetrain_inertia.fmu"]) as zf:
        shipped = zf.read("resources/wetclutch_step_control.py")
        defaults = json.loads(zf.read("resources/drivetrain_inertia_defaults.json"))
    assert shipped == (ROOT / "wetclutch_core" / "step_control.py").read_bytes()
    assert defaults == drivetrain_declarations(load_parameters())
    assert list(defaults) == list(DRIVETRAIN_FIELDS)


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


def test_committed_study_page_is_the_template_filled_with_the_committed_numbers(system):
    # docs/COSIMULATION.md is generated (`wetclutch cosim --study docs`): the template and the
    # renderer, applied to docs/cosim_study.json, give it back, so a template edit without a
    # regeneration, or a renderer that cannot fill the template, fails here
    from wetclutch_core.cosim.study import study_report

    data = json.loads((ROOT / "docs" / "cosim_study.json").read_text(encoding="utf-8"))
    page = (ROOT / "docs" / "COSIMULATION.md").read_text(encoding="utf-8")
    assert study_report(data, system) == page
    assert data["parameter_set"] == default_parameter_set()
    assert "`drivetrain.torque_coupling -> clutch.T_load`" in page


def test_study_does_not_run_a_master_on_a_set_it_would_not_apply(cosim_dist, monkeypatch):
    # libcosim and ecos apply only the set the ssd binds: with another set chosen they would
    # run the default one and be compared as if not; fmpy.ssp takes the chosen set's file
    from wetclutch_core.cosim import masters, study

    default = default_parameter_set()
    other = next((n for n in parameter_set_names() if n != default), None)
    if other is None:
        pytest.skip("the package carries one set only")

    def not_here(*args, **kwargs):
        raise ImportError("stubbed out by the test")

    monkeypatch.setattr(masters, "run_fmpy_ssp", not_here)
    converged = {"coupled": {"engagement_time_s": 1.0}}
    rows = [{"step_s": 1e-3, "monolithic": {}}]
    with read_system(cosim_dist["WetClutchDrivetrain.ssp"], other) as description:
        out = study.run_masters(description, {("monolithic", 1e-3): None}, rows, converged,
                                0.01, progress=lambda *a: None, steps=(1e-3,))
    by_name = {m["master"]: m for m in out}
    for name in ("libcosim", "ecos"):
        assert by_name[name]["error"].startswith("not run: it applies only the set the ssd "
                                                 f"binds ({default}), not {other}")
    assert "not installed" in by_name["fmpy.ssp"]["error"]


def test_a_third_party_masters_engagement_and_peak_come_from_the_clutch_fmus_outputs():
    """master_metrics takes t_e and the peak torque from the recorded lockup_time and
    peak_torque (the last point), not from the recorded slip's first point in the band; a run
    that did not record them (an older FMU) keeps the recorded-points rule."""
    from wetclutch_core.cosim.compare import master_metrics
    from wetclutch_core.cosim.masters import RECORDED, MasterRun

    assert {"clutch.lockup_time", "clutch.peak_torque"} <= set(RECORDED)

    class System:  # what master_metrics reads of a SystemDescription
        @staticmethod
        def real(component, name):
            return {("pressure", "t_onset"): 0.2, ("clutch", "omega_in"): 100.0}[
                (component, name)]

    times = np.arange(0.0, 1.01, 0.1)
    slip = np.where(times < 0.65, 100.0, 0.0)  # in the band from the point at 0.7 s
    torque = np.where(times < 0.65, 300.0, 250.0)
    series = {"clutch.slip": slip, "clutch.torque": torque,
              "clutch.lockup_time": np.where(times < 0.65, -1.0, 0.6312),
              "clutch.peak_torque": np.full(times.size, 812.5)}
    report = {"monolithic": {"engagement_time_s": 0.63}, "locked_window_s": [0.8, 1.0],
              "T_r_Nm": 250.0}
    run = MasterRun("libcosim", 0.1, times, series, {}, 0.0)
    m = master_metrics(run, None, report, System())
    assert m["engagement_time_s"] == 0.6312 and m["peak_torque_Nm"] == 812.5
    assert m["metrics_from_fmu_outputs"] == ["engagement_time_s", "peak_torque_Nm"]
    older = MasterRun("libcosim", 0.1, times, {k: series[k] for k in
                                               ("clutch.slip", "clutch.torque")}, {}, 0.0)
    m = master_metrics(older, None, report, System())
    assert m["engagement_time_s"] == pytest.approx(0.7) and m["peak_torque_Nm"] == 300.0
    assert m["metrics_from_fmu_outputs"] == []
