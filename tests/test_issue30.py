"""Issue 30's remaining items: the optimize/sweep scheduler checks shared (args.py), the
pressure-profile FMU's table, the .ssv that `optimize` writes, the docs' rendered numbers."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from wetclutch_core.cli import main


# ---------------------------------------------------------------------------------------------
# one scheduler check for sweep and optimize (commands/args.py)
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("flags, message", [
    (["--scheduler", "no address", "--workers", "2"],
     "--workers and --scheduler exclude each other (a cluster has its own workers)"),
    (["--scheduler", "no address"], "--scheduler 'no address': not a scheduler address"),
])
def test_sweep_and_optimize_refuse_a_bad_scheduler_with_one_message(tmp_path, capsys, flags,
                                                                   message):
    from wetclutch_core.commands.args import scheduler_problems

    assert message in " ".join(scheduler_problems(argparse.Namespace(
        scheduler=flags[1], workers=2 if "--workers" in flags else None)))
    assert main(["sweep", "--rpm", "888,2488", "--out", str(tmp_path / "s.csv"), *flags]) == 2
    sweep_err = capsys.readouterr().err
    assert main(["optimize", "--rpm", "2488", "--out", str(tmp_path / "o"), *flags]) == 2
    optimize_err = capsys.readouterr().err
    assert message in sweep_err and message in optimize_err
    assert not (tmp_path / "o").exists() and not (tmp_path / "s.csv").exists()


def test_a_good_scheduler_address_is_not_refused_for_its_form():
    from wetclutch_core.commands.args import SCHEDULER_ADDRESS

    for good in ("tcp://10.0.0.5:8786", "localhost:8786", "tcp://[::1]:8786"):
        assert SCHEDULER_ADDRESS.match(good), good
    for bad in ("10.0.0.5", "tcp://host:port", "host:123456"):
        assert not SCHEDULER_ADDRESS.match(bad), bad


# ---------------------------------------------------------------------------------------------
# the pressure-profile FMU's table (fmu_src/pressure_profile_slave.py, fmi2_native.c builtin 1)
# ---------------------------------------------------------------------------------------------
def _fill_profile():
    from wetclutch_core.profiles import make_profile, paper_values

    return make_profile(dict(paper_values(1.6e6), fill_pressure=3.0e6, fill_duration=0.5,
                             ramp_start_pressure=1.3e6, ramp_duration=0.3))


@pytest.fixture(scope="module")
def profile_fmu(cosim_dist, tmp_path_factory):
    pytest.importorskip("fmpy")
    from pathlib import Path

    from fmpy import extract, read_model_description

    fmu = cosim_dist["pressure_profile.fmu"]
    return (Path(extract(str(fmu), str(tmp_path_factory.mktemp("profile")))),
            read_model_description(str(fmu)))


def _table_values(profile) -> dict:
    from wetclutch_core.profiles import profile_ssv_values

    return {name: value for name, _, value, _, _ in profile_ssv_values(profile, "")}


def _fmi_call_exception():
    from fmpy.fmi1 import FMICallException

    return FMICallException


def _run_table(profile_fmu, values: dict, instance: str, steps: int, h: float = 1e-3):
    """(p_control at every communication point, (compiled steps, Python steps), log)."""
    from test_fmu_native import Run

    run = Run({"pressure_profile": profile_fmu}, "pressure_profile", instance)
    run.fmu.setupExperiment(startTime=0.0)
    run.fmu.enterInitializationMode()
    run.fmu.setInteger([run.vr["profile_n"]], [values["profile_n"]])
    run.set(**{k: v for k, v in values.items() if k != "profile_n"})
    run.fmu.exitInitializationMode()
    rows = [run.get_all()[0]]
    for _ in range(steps):
        assert run.step(h) == 0, run.messages[-3:]
        rows.append(run.get_all()[0])
    messages = list(run.messages)
    return np.array(rows), run.close(), messages


def test_the_fmu_runs_a_profile_table_as_the_profile_reads_it(profile_fmu, monkeypatch):
    """An optimize-style table with jumps (a fill pulse) comes out of the FMU as
    Profile.pressure gives it, at every communication point, from the compiled step and
    from Python alike (the same doubles)."""
    profile = _fill_profile()
    values = _table_values(profile)
    monkeypatch.delenv("WETCLUTCH_FMU_PYTHON_STEP", raising=False)
    compiled, counts, _ = _run_table(profile_fmu, values, "table_c", 2500)
    monkeypatch.setenv("WETCLUTCH_FMU_PYTHON_STEP", "1")
    python, counts_py, _ = _run_table(profile_fmu, values, "table_py", 2500)
    assert counts[0] >= 2490 and counts_py[0] == 0  # the compiled step took them
    assert np.array_equal(compiled, python)
    t = np.arange(2501) * 1e-3
    expected = profile.pressure(t)
    assert np.allclose(compiled, expected, rtol=1e-12, atol=1e-6)
    assert compiled[np.searchsorted(t, 0.25)] == 3.0e6  # inside the pulse: no trapezoid
    assert compiled.max() == pytest.approx(3.0e6) and compiled[-1] == 0.0


@pytest.mark.parametrize("name, value, message", [
    ("profile_p_3", 25e6, "above the p_control envelope"),
    ("profile_p_2", -1.0, "must be a finite number >= 0"),
    ("profile_t_2", float("nan"), "must be a finite number >= 0"),
])
def test_a_knot_outside_the_envelope_is_refused_when_set(profile_fmu, name, value, message):
    from test_fmu_native import Run

    FMICallException = _fmi_call_exception()
    run = Run({"pressure_profile": profile_fmu}, "pressure_profile", "bad_knot")
    with pytest.raises(FMICallException):
        run.set(**{name: value})
    assert any(message in m for _, m in run.messages), run.messages


def test_a_bad_count_and_unsorted_knots_are_refused_with_a_message(profile_fmu):
    from test_fmu_native import Run

    FMICallException = _fmi_call_exception()
    run = Run({"pressure_profile": profile_fmu}, "pressure_profile", "unsorted")
    with pytest.raises(FMICallException):
        run.fmu.setInteger([run.vr["profile_n"]], [25])
    assert any("profile_n = 25 rejected: must be a whole number 0..24" in m
               for _, m in run.messages)
    run.fmu.setupExperiment(startTime=0.0)
    run.fmu.enterInitializationMode()
    run.fmu.setInteger([run.vr["profile_n"]], [3])
    run.set(profile_t_1=0.0, profile_p_1=0.0, profile_t_2=0.5, profile_p_2=1e6,
            profile_t_3=0.3, profile_p_3=2e6)
    with pytest.raises(FMICallException):
        run.fmu.exitInitializationMode()
    text = " ".join(m for _, m in run.messages)
    assert "profile_t_3 = 0.3 s is before profile_t_2 = 0.5 s" in text
    assert "fmi2ExitInitializationMode: the table of profile_n = 3 knots is not a profile" in text
    run.set(profile_t_3=0.7)  # corrected: the instance goes on
    run.fmu.exitInitializationMode()
    assert run.step() == 0
    run.fmu.terminate()
    run.fmu.freeInstance()


def test_the_model_description_declares_the_table(profile_fmu):
    from wetclutch_core.profiles import FMU_TABLE_KNOTS

    _, md = profile_fmu
    by_name = {v.name: v for v in md.modelVariables}
    count = by_name["profile_n"]
    assert (count.type, count.causality, count.variability) == ("Integer", "parameter", "fixed")
    assert (int(count.start), int(count.min), int(count.max)) == (0, 0, FMU_TABLE_KNOTS)
    for k in (1, FMU_TABLE_KNOTS):
        t, p = by_name[f"profile_t_{k}"], by_name[f"profile_p_{k}"]
        assert (t.unit, p.unit) == ("s", "Pa") and t.description and p.description
        assert float(p.max) == 20e6 and float(p.min) == 0.0
    assert f"profile_t_{FMU_TABLE_KNOTS + 1}" not in by_name
    for name in ("p_max", "t_onset", "t_full", "t_release", "t_off"):  # the trapezoid stays
        assert name in by_name


# ---------------------------------------------------------------------------------------------
# the .ssv of a profile
# ---------------------------------------------------------------------------------------------
def test_a_profile_ssv_is_a_valid_parameter_set_of_the_table(tmp_path):
    pytest.importorskip("fmpy")
    from fmpy.ssp.ssd import read_ssv

    from wetclutch_core.profiles import Profile, ProfileError, write_profile_ssv

    profile = _fill_profile()
    path = tmp_path / "p.ssv"
    write_profile_ssv(profile, path)
    values = {p.name: p for p in read_ssv(str(path)).parameters}  # validates the XSD
    n = int(values["pressure.profile_n"].value)
    assert n == len(profile.times)
    assert [float(values[f"pressure.profile_t_{k}"].value) for k in range(1, n + 1)] \
        == list(profile.times)
    assert [float(values[f"pressure.profile_p_{k}"].value) for k in range(1, n + 1)] \
        == list(profile.pressures)
    long = Profile(tuple(np.linspace(0, 2, 30)), tuple([1e6] * 30), 0.0, float("inf"))
    with pytest.raises(ProfileError, match="at most 24 knots"):
        write_profile_ssv(long, tmp_path / "long.ssv")
    assert not (tmp_path / "long.ssv").exists()


def test_the_fmu_and_the_profiles_agree_on_the_table_size():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "fmu_src"))
    import pressure_profile_slave

    from wetclutch_core import profiles

    assert pressure_profile_slave.MAX_TABLE_KNOTS == profiles.FMU_TABLE_KNOTS
    assert pressure_profile_slave.PRESSURE_ENVELOPE == profiles.PRESSURE_ENVELOPE


# ---------------------------------------------------------------------------------------------
# the .ssp runs the .ssv: libcosim (--ssp-check) and wetclutch cosim --ssv
# ---------------------------------------------------------------------------------------------
def test_the_ssp_check_runs_the_profile_through_the_package_without_an_override(cosim_dist,
                                                                                tmp_path):
    pytest.importorskip("libcosimpy")
    from wetclutch_core import load_parameters
    from wetclutch_core.profiles import write_profile_ssv
    from wetclutch_core.studies.optimize.ssp_check import check_profile, run_profile_in_libcosim

    profile = _fill_profile()
    ssv = tmp_path / "best_profile.ssv"
    write_profile_ssv(profile, ssv)
    ssp = cosim_dist["WetClutchDrivetrain.ssp"]
    series = run_profile_in_libcosim(ssp, ssv, 260.0, 313.15, 0.3, step=1e-3)
    # the clutch's p_control is what the pressure component sends, the table at the start of
    # each step (libcosim's observer records at t_k the input the clutch held over the step
    # before, p(t_k-1): the fill pulse's 3 MPa from the step that starts at the jump, 0.2 s)
    t = series["time"]
    assert np.allclose(series["clutch.p_control"][1:], profile.pressure(t[:-1]), rtol=0,
                       atol=1e-3)
    assert series["clutch.p_control"][np.searchsorted(t, 0.201)] == 3.0e6
    check = check_profile(profile, {"rpm": 2488.0, "oil_temp_c": 40.0}, load_parameters(),
                          ssp.parent, 2.1, ssv)
    assert check["ssv"] == str(ssv)
    for key in ("engagement_time_s", "energy_dissipated_J"):
        assert abs(check["rigid"]["difference_rel"][key]) <= 0.01, check
    assert check["within_1pct"]
    # the shipped compliant shaft engages sooner and heats less than the rigid model
    shipped = check["shipped"]["difference_rel"]
    assert shipped["engagement_time_s"] < 0 and shipped["energy_dissipated_J"] < 0
    assert abs(check["rigid"]["difference_rel"]["energy_dissipated_J"]) \
        < abs(shipped["energy_dissipated_J"])


def test_cosim_takes_the_ssv_and_runs_the_table(cosim_dist, tmp_path, capsys):
    import json

    from wetclutch_core.profiles import write_profile_ssv

    ssv = tmp_path / "best_profile.ssv"
    write_profile_ssv(_fill_profile(), ssv)
    ssp = str(cosim_dist["WetClutchDrivetrain.ssp"])
    args = ["cosim", "--ssp", ssp, "--t-end", "2.5", "--json"]
    main(args)
    paper = json.loads(capsys.readouterr().out)
    main([*args, "--ssv", str(ssv)])
    table = json.loads(capsys.readouterr().out)
    for run in ("coupled", "monolithic"):  # the fill pulse engages far sooner in both
        assert table[run]["engagement_time_s"] < paper[run]["engagement_time_s"] - 0.15
    assert abs(table["difference"]["engagement_time_rel"]) <= 0.02
    assert main([*args, "--ssv", str(tmp_path / "missing.ssv")]) == 2
    assert "missing.ssv': no such file" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------
# the optimize numbers of the docs come from the reports (studies/optimize/docs_figures.py)
# ---------------------------------------------------------------------------------------------
def test_the_optimize_numbers_are_rendered_from_the_reports(tmp_path):
    import json
    import shutil
    from pathlib import Path

    from wetclutch_core.studies import docs_figures
    from wetclutch_core.studies.optimize import docs_figures as optimize_figures

    root = Path(__file__).resolve().parents[1]
    pages = (root / "docs/OPTIMIZE.md").read_text(encoding="utf-8") \
        + (root / "README.md").read_text(encoding="utf-8")
    for key in optimize_figures.FIGURES:  # every figure is used, and is the renderer's
        assert f"<!-- fig {key} -->" in pages, key
        assert docs_figures.FIGURES[key] is optimize_figures.FIGURES[key]
    assert "docs/OPTIMIZE.md" in docs_figures.PAGES
    # a changed report changes the figure: the numbers are read, not written
    shutil.copytree(root / "docs/optimize", tmp_path / "docs/optimize")
    example = json.loads((tmp_path / "docs/optimize/example.json").read_text())
    t_b = example["baseline"]["engagement_time_s"]
    t_o = example["optimum"]["engagement_time_s"]
    text = "<!-- fig optimize_example_summary -->old<!-- /fig -->"
    rendered, _ = docs_figures.render(text, tmp_path)
    assert f"engages at {t_o:.3f} s instead of {t_b:.3f} s" in rendered
    assert f"{100 * (1 - t_o / t_b):.1f} % sooner" in rendered
    example["optimum"]["engagement_time_s"] = 0.5 * t_b
    (tmp_path / "docs/optimize/example.json").write_text(json.dumps(example))
    again, _ = docs_figures.render(text, tmp_path, {})
    assert f"engages at {0.5 * t_b:.3f} s" in again and "50.0 % sooner" in again
    robust = json.loads((root / "docs/optimize/robust.json").read_text())
    table, _ = docs_figures.render("<!-- fig optimize_robust_table -->x<!-- /fig -->", root)
    assert table.count("rpm, ") == len(robust["points"])
    (tmp_path / "docs/optimize/pareto.json").unlink()
    with pytest.raises(docs_figures.FigureError, match="pareto.json is missing"):
        docs_figures.render("<!-- fig optimize_pareto_summary -->x<!-- /fig -->", tmp_path)


def test_the_robust_reports_meet_their_bounds_at_every_point():
    """docs/optimize/robust*.json (the documented robust runs), each against that point's own
    baseline at each of the six points: with the default bounds only the paper's profile
    (its near miss below the overshoot's 1 % resolution); with the bounds at that resolution
    one profile that engages sooner in the worst case."""
    import json
    from pathlib import Path

    from wetclutch_core.metrics import RELATIVE_RESOLUTION

    root = Path(__file__).resolve().parents[1]
    for name in ("robust_strict", "robust"):
        report = json.loads((root / f"docs/optimize/{name}.json").read_text())
        assert report["feasible"] and len(report["points"]) == 6
        assert report["problem"]["points"] == [{"rpm": r, "oil_temp_c": c} for r in
                                               (888.0, 1688.0, 2488.0) for c in (25.0, 85.0)]
        for point in report["points"]:
            assert all(margin >= 0 for margin in point["margins"].values()), point
            base, opt = point["baseline"], point["optimum"]
            assert opt["energy_dissipated_J"] <= base["energy_dissipated_J"] * (
                1 + RELATIVE_RESOLUTION["energy_dissipated_J"])
            assert opt["lockup_overshoot_Nm"] <= base["lockup_overshoot_Nm"] * (
                1 + RELATIVE_RESOLUTION["lockup_overshoot_Nm"])
    strict = json.loads((root / "docs/optimize/robust_strict.json").read_text())
    # never worse than the paper's own profile, which is feasible at every point
    assert strict["objective"]["change_rel"] <= 0.0
    if strict["objective"]["change_rel"] == 0.0:  # only the paper's: its near miss is noise
        assert -strict["near_miss"]["overshoot_margin_rel"] < RELATIVE_RESOLUTION[
            "lockup_overshoot_Nm"]
    else:  # a profile meets the strict bounds everywhere and engages sooner in the worst case
        assert strict["objective"]["worst_case_optimum"] < strict["objective"][
            "worst_case_baseline"]
    robust = json.loads((root / "docs/optimize/robust.json").read_text())
    assert "lockup_overshoot_Nm<=baseline*1.01" in robust["problem"]["constraints"]
    obj = robust["objective"]
    assert obj["worst_case_optimum"] < obj["worst_case_baseline"]


def test_bounds_that_leave_out_the_papers_profile_are_named():
    """The robust run of an earlier session's box (ramp_start_pressure >= 1.4 MPa) could not
    start from the paper's profile and found nothing feasible; the problem now says so."""
    from wetclutch_core.studies.optimize.run import make_problem

    points = [{"rpm": 2488.0, "oil_temp_c": 40.0}]
    inside, bad = make_problem(points=points, budget=5)
    assert bad == [] and inside.baseline_outside() == []
    outside, bad = make_problem(points=points, budget=5,
                                bounds={"ramp_start_pressure": (1.4e6, 3.5e6)})
    assert bad == []
    assert outside.baseline_outside() == ["ramp_start_pressure = 0 outside 1.4e+06..3.5e+06"]
    assert outside.to_dict()["baseline_outside_bounds"] == outside.baseline_outside()


def test_a_package_without_the_table_is_refused_before_any_work(tmp_path, capsys):
    """--ssp-check with a package built before the table knots: refused, exit 2, nothing run."""
    import io
    import zipfile

    fmu = io.BytesIO()
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("modelDescription.xml", '<fmiModelDescription><ModelVariables>'
                    '<ScalarVariable name="p_max"/></ModelVariables></fmiModelDescription>')
    dist = tmp_path / "dist"
    dist.mkdir()
    with zipfile.ZipFile(dist / "WetClutchDrivetrain.ssp", "w") as zf:
        zf.writestr("resources/pressure_profile.fmu", fmu.getvalue())
    out = tmp_path / "run"
    assert main(["optimize", "--rpm", "2488", "--out", str(out), "--ssp-check", str(dist)]) == 2
    assert "its pressure-profile FMU has no table (profile_n)" in capsys.readouterr().err
    assert not out.exists()


def test_fmpy_ssp_takes_the_profile_ssv_as_its_parameter_set(cosim_dist, tmp_path):
    pytest.importorskip("fmpy")
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssv

    from wetclutch_core.profiles import write_profile_ssv

    profile = _fill_profile()
    ssv = tmp_path / "best_profile.ssv"
    write_profile_ssv(profile, ssv)
    result = simulate_ssp(str(cosim_dist["WetClutchDrivetrain.ssp"]), stop_time=0.3,
                          step_size=1e-3, parameter_set=read_ssv(str(ssv)))
    t, p = result["time"], result["pressure.p_control"]
    # the table, not the trapezoid; fmpy.ssp records each step's outputs with its own clock
    # (the jump at 0.2 s shows one sample early), so only a sample next to the jump may differ
    off = np.nonzero(np.abs(p - profile.pressure(t)) > 1e-3)[0]
    assert len(off) <= 1 and all(abs(t[k] - 0.2) <= 1e-3 + 1e-9 for k in off), t[off]
    assert p[np.searchsorted(t, 0.25)] == 3.0e6


def test_the_profile_description_reads_every_shape():
    from wetclutch_core.studies.optimize.docs_figures import describe_profile

    pulse = describe_profile({"fill_pressure": 3.0e6, "fill_duration": 0.3,
                              "ramp_start_pressure": 1.0e6, "ramp_duration": 0.2,
                              "hold_pressure": 1.5e6})
    assert pulse.startswith("a fill pulse of 3") and ", then 1" in pulse
    rise = describe_profile({"fill_pressure": 0.0, "fill_duration": 0.5,
                             "ramp_start_pressure": 3.9e6, "ramp_duration": 0.15,
                             "hold_pressure": 1.1e6})
    assert rise.startswith("a linear rise to 3.9") and "then to a 1.1" in rise
    paper = describe_profile({"fill_pressure": 0.0, "fill_duration": 0.0,
                              "ramp_start_pressure": 0.0, "ramp_duration": 0.15,
                              "hold_pressure": 1.6e6})
    assert not paper.startswith("then") and "hold over 0.150 s" in paper
