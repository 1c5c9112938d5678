"""Issue 21: nothing lost when two runs meet, every refusal before work, readable results.

Each test is named after the item of the issue it pins (``item_N``)."""

from __future__ import annotations

import errno
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wetclutch_core.cli import main

#: a short sweep point: the pressure has risen and the clutch is slipping (seconds of CPU)
SHORT = ["--t-end", "0.4", "--workers", "0", "--no-progress"]


def _err(capsys) -> str:
    return capsys.readouterr().err


# -- data and resources -----------------------------------------------------------------------
def test_item_1_a_second_sweep_on_the_same_out_is_refused_naming_the_lock(tmp_path, capsys):
    from wetclutch_core.studies.sweep.run import run_sweep
    from wetclutch_core.studies.sweep.store import ResultFileError, ResultLock, lock_path

    out = tmp_path / "c.csv"
    out.write_text("point,status,config_id\n")  # the first sweep's file so far
    first = ResultLock(out)  # another sweep writing c.csv (flock: per open file)
    try:
        assert main(["sweep", "--rpm", "888", "--out", str(out), "--force", *SHORT]) == 2
        err = _err(capsys)
        assert str(lock_path(out)) in err and "another sweep" in err
        with pytest.raises(ResultFileError, match="holds the lock"):
            run_sweep([{"rpm": 888.0}], workers=0, out=out, progress=False, t_end=0.4)
        assert out.read_text() == "point,status,config_id\n"  # the first one's file intact
    finally:
        first.release()
    assert not lock_path(out).exists()
    # once the first sweep is done, the same command runs, and leaves no lock behind
    assert main(["sweep", "--rpm", "888", "--out", str(out), "--force", *SHORT]) == 0
    assert not lock_path(out).exists()


def test_item_2_dry_run_counts_a_huge_hypercube_without_generating_it(monkeypatch, capsys):
    import wetclutch_core.commands.sweep as sweep_command

    def refuse(*_a, **_k):
        raise AssertionError("the design was generated")

    monkeypatch.setattr(sweep_command, "latin_hypercube", refuse)
    monkeypatch.setattr(sweep_command, "grid", refuse)
    assert main(["sweep", "--dry-run", "--json", "--samples", "1000000000", "--rpm",
                 "888:2488", "--max-points", "1000000000"]) == 0
    assert json.loads(capsys.readouterr().out)["points"] == 1_000_000_000
    assert main(["sweep", "--dry-run", "--rpm", "888,1688,2488", "--set",
                 "k_s=1e5,2e5"]) == 0
    assert "6 point(s)" in capsys.readouterr().out


def test_item_3_simulate_refuses_an_existing_out_without_force(tmp_path, capsys):
    out = tmp_path / "exists.csv"
    out.write_text("keep me\n")
    assert main(["simulate", "--t-end", "0.3", "--out", str(out)]) == 2
    assert "add --force" in _err(capsys)
    assert out.read_text() == "keep me\n"
    assert main(["simulate", "--t-end", "0.3", "--out", str(out), "--force"]) == 0
    assert out.read_text().startswith("time [s],")


def _full_disk(monkeypatch):
    """Every atomic write fails as on a full filesystem (ENOSPC from the temporary file)."""
    import wetclutch_core.io as io_module

    def no_space(path, writer):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    import wetclutch_core.studies.sweep.store as store_module

    monkeypatch.setattr(io_module, "write_atomic", no_space)
    monkeypatch.setattr(store_module, "write_atomic", no_space)


def test_item_4_a_full_disk_names_the_file_and_the_metrics_are_still_printed(
        tmp_path, monkeypatch, capsys):
    _full_disk(monkeypatch)
    out = tmp_path / "r.csv"
    assert main(["simulate", "--t-end", "0.4", "--out", str(out), "--json"]) == 1
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert "engagement_time_s" in summary and summary["accepted_steps"] > 0
    assert f"cannot write --out {str(out)!r}: No space left on device" in captured.err
    assert f"--out {str(out)!r}" in summary["write_errors"]["--out"]
    assert main(["simulate", "--t-end", "0.4", "--out", str(out)]) == 1
    captured = capsys.readouterr()
    assert "peak torque" in captured.out and "(NOT written)" in captured.out
    assert str(out) in captured.err and not out.exists()


def test_item_4_a_sweep_figure_on_a_full_disk_is_named_and_the_summary_printed(
        tmp_path, monkeypatch, capsys):
    import wetclutch_core.studies.sweep.plots as plots

    def no_space(fig, path, dpi=130):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(plots, "save_figure_atomic", no_space)
    code = main(["sweep", "--rpm", "888,2488", "--figure7", "--figures", str(tmp_path),
                 *SHORT])
    captured = capsys.readouterr()
    assert code == 1
    assert "2 ok, 0 failed" in captured.out
    assert str(tmp_path / "sweep_figure7.png") in captured.err
    assert "No space left on device" in captured.err


@pytest.mark.parametrize("text", ["just one line\n", "a,b\n1,x\n2,y\n"])
def test_item_5_resume_onto_a_file_that_is_not_a_sweep_result_touches_nothing(
        tmp_path, capsys, text):
    from wetclutch_core.studies.sweep.store import journal_path, lock_path

    out = tmp_path / "notes.csv"
    out.write_text(text)
    assert main(["sweep", "--rpm", "888", "--out", str(out), "--resume", *SHORT]) == 2
    assert "not a sweep result file" in _err(capsys)
    assert out.read_text() == text
    assert not journal_path(out).exists() and not lock_path(out).exists()


def test_item_6_a_journal_left_by_kill_9_is_named_with_the_resume_choice(tmp_path, capsys):
    from wetclutch_core.studies.sweep.store import journal_path

    out = tmp_path / "x.csv"
    journal_path(out).write_text('{"point": 0}\n')
    assert main(["sweep", "--rpm", "888", "--out", str(out), *SHORT]) == 2
    err = _err(capsys)
    assert str(journal_path(out)) in err and "--resume" in err
    assert f"--out {str(out)!r} exists" not in err


#: the console script's start, with a Ctrl-C delivered while numba is being imported (the
#: first 0.3-1 s of every command), deterministically
_CTRL_C_DURING_IMPORT = """
import builtins, os, signal, sys
sys.argv[0] = os.path.join(os.path.dirname(sys.executable), "wetclutch")
real_import = builtins.__import__
def interrupting_import(name, *args, **kwargs):
    if name.startswith("numba") and not getattr(builtins, "_sent", False):
        builtins._sent = True
        os.kill(os.getpid(), signal.SIGINT)
    return real_import(name, *args, **kwargs)
builtins.__import__ = interrupting_import
from wetclutch_core.cli import main
sys.exit(main(["params", "--list"]))
"""


def test_item_7_ctrl_c_while_the_package_loads_prints_no_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-c", _CTRL_C_DURING_IMPORT], capture_output=True,
                          text=True, cwd=tmp_path, timeout=300)
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 130
    assert proc.stderr.strip() == "wetclutch: interrupted"


def test_item_8_progress_does_not_change_the_run_and_reports_within_a_long_segment():
    import numpy as np

    from wetclutch_core import load_parameters, paper_scenario, simulate

    params = load_parameters("paper_table1")
    scenario = paper_scenario(rpm=2488, pressure_mpa=1.6, oil_temp_c=40, t_end=60.0)
    seen: list[float] = []
    with_progress = simulate(params, scenario, progress=seen.append)
    plain = simulate(params, scenario)
    assert np.array_equal(with_progress.states, plain.states)
    assert with_progress.counters == plain.counters
    # the last segment (2.3 .. 60 s) reports on its way, not only at its end
    assert len([t for t in seen if 2.3 < t < 60.0]) >= 2


def test_item_8_output_interval_records_a_fixed_grid_and_bounds_the_memory(tmp_path, capsys):
    import csv

    import numpy as np

    from wetclutch_core import load_parameters, paper_scenario, simulate

    params = load_parameters("paper_table1")
    scenario = paper_scenario(rpm=2488, pressure_mpa=1.6, oil_temp_c=40, t_end=30.0)
    every_step = simulate(params, scenario)
    sampled = simulate(params, scenario, output_interval=0.5)
    # 0, 0.5, ..., 30 and the breakpoints 0.2, 0.35, 2.3 that are not multiples of 0.5
    assert len(sampled.times) == 61 + 3 < len(every_step.times)
    assert np.all(np.diff(sampled.times) > 0)
    out = tmp_path / "s.csv"
    assert main(["simulate", "--t-end", "4", "--output-interval", "0.01", "--out",
                 str(out)]) == 0
    with open(out, newline="") as fh:
        rows = list(csv.reader(fh))
    times = [float(r[0]) for r in rows[1:]]
    assert 401 <= len(times) <= 405 and times[-1] == 4.0  # the grid 0..4 s and breakpoints
    assert all(b > a for a, b in zip(times, times[1:], strict=False))
    # the memory budget counts the samples, not the solver's steps
    from wetclutch_core.commands.args import run_budget_problems
    from wetclutch_core.solver import SolverOptions

    options = SolverOptions(max_steps=10**12)
    assert any("GB" in p for p in run_budget_problems(params, 1e8, options))
    assert not any("GB" in p for p in run_budget_problems(params, 1e8, options,
                                                           output_interval=100.0))


def test_item_8_a_long_run_shows_its_progress_on_a_terminal():
    import io

    from wetclutch_core.commands.simulate import RunProgress

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    screen = Terminal()
    progress = RunProgress(100.0, file=screen)
    progress(1.0)  # the first seconds: quiet
    assert screen.getvalue() == ""
    progress._t0 -= 10.0  # ten seconds into the run
    progress(50.0)
    progress.close()
    assert "simulate: 50 of 100 s (50 %)" in screen.getvalue()
    quiet = RunProgress(100.0, file=io.StringIO())  # not a terminal (a log): nothing
    quiet._t0 -= 10.0
    quiet(50.0)
    assert quiet.file.getvalue() == ""


# -- refusals and messages -------------------------------------------------------------------
def test_item_10_metrics_of_a_run_that_never_engaged_say_not_reached(capsys):
    assert main(["simulate", "--rpm", "0", "--t-end", "2.5"]) == 0
    out = capsys.readouterr().out
    assert "U_gd after separation not reached" in out
    assert "note: the plates were still moving" not in out


def test_item_15_an_excluded_bound_is_said_to_be_excluded(capsys):
    assert main(["simulate", "--oil-temp-c", "0"]) == 2
    assert "within 0 (excluded)..246 degC" in _err(capsys)


def test_item_21_simulate_help_shows_the_envelope(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "accepted 0 (excluded)..246 degC" in text
    assert "accepted 0..20 MPa" in text


def test_units_and_fmu_names_in_the_simulate_csv_and_parquet(tmp_path, capsys):
    import csv

    out = tmp_path / "r.csv"
    assert main(["simulate", "--t-end", "0.3", "--out", str(out)]) == 0
    with open(out, newline="") as fh:
        header = next(csv.reader(fh))
    assert header[:3] == ["time [s]", "p_control [Pa]", "omega_in [rad/s]"]
    assert "gap[1] [m]" in header and "pair_torque_friction[1] [N*m]" in header
    pq = pytest.importorskip("pyarrow.parquet")
    out = tmp_path / "r.parquet"
    assert main(["simulate", "--t-end", "0.3", "--out", str(out)]) == 0
    schema = pq.read_schema(out)
    assert schema.field("gap[1]").metadata[b"unit"] == b"m"
    assert schema.field("torque").metadata[b"unit"] == b"N*m"
    assert math.isfinite(pq.read_table(out).column("time").to_pylist()[-1])


def test_item_9_cosim_refuses_a_step_the_fmu_does_not_support(capsys):
    from wetclutch_core.commands.cosim import failed_acceptance

    assert main(["cosim", "--step", "1"]) == 2
    assert "from 1e-05 s to 0.5 s" in _err(capsys)
    assert main(["cosim", "--step", "1e-6"]) == 2
    # an acceptance check both runs measured and failed makes the exit status 1; one they
    # could not measure (a metric not reached) does not
    report = {"acceptance": {"engagement_time_within_2pct": False,
                             "disengagement_time_within_2pct": False},
              "difference": {"engagement_time_rel": 0.05,
                             "disengagement_time_rel": math.nan}}
    assert failed_acceptance(report) == ["engagement_time_within_2pct"]


def test_item_9_reproduce_refuses_a_t_end_before_the_disengagement(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--t-end", "0.1"]) == 2
    assert "release ramp ends at 2.3 s" in _err(capsys)
    assert not (tmp_path / "r").exists()


def test_item_9_reproduce_exits_1_when_a_published_metric_is_not_reached(tmp_path, capsys):
    out = tmp_path / "r"  # item 22: the report may go into the --out folder it creates
    code = main(["reproduce", "--out", str(out), "--report", str(out / "VALIDATION.md"),
                 "--t-end", "2.4", "--sweeps", "rotation_speed", "--points-per-sweep", "2",
                 "--no-figures", "--no-progress"])
    assert code == 1
    assert "not reached" in _err(capsys)
    assert (out / "VALIDATION.md").is_file() and (out / "results.csv").is_file()


def _toml(path: Path, text: str) -> str:
    path.write_text(text, encoding="utf-8")
    return str(path)


def test_item_11_an_unknown_top_level_key_is_named(tmp_path, capsys):
    mine = _toml(tmp_path / "mine.toml", 'bsae = "paper_table1"\n[parameters]\nk_s = 2e5\n')
    assert main(["simulate", "--params", mine]) == 2
    err = _err(capsys)
    assert "unknown top-level key 'bsae'" in err
    assert "missing parameter" not in err


@pytest.mark.parametrize("base_text, needle", [
    (None, "not valid TOML"),  # base = "/etc/passwd"-like: not TOML at all
    ("[parameters\n", "not valid TOML"),
    ('base = "paper_table1"\n[parameters]\nk_ss = 1.0\n', "unknown parameter 'k_ss'"),
])
def test_item_12_a_failing_base_file_is_named(tmp_path, capsys, base_text, needle):
    base = tmp_path / "base.toml"
    base.write_text(base_text if base_text is not None else "root:x:0:0:root:/root:/bin/sh\n")
    mine = _toml(tmp_path / "mine.toml", f'base = "{base}"\n[parameters]\nk_s = 2e5\n')
    assert main(["simulate", "--params", mine]) == 2
    err = _err(capsys)
    assert f"{base}: " in err and needle in err


def test_item_13_a_huge_list_of_problems_is_capped(tmp_path, capsys):
    lines = "\n".join(f"x{i} = 1" for i in range(5000))
    mine = _toml(tmp_path / "big.toml", f'base = "paper_table1"\n[parameters]\n{lines}\n')
    assert main(["simulate", "--params", mine]) == 2
    err = _err(capsys)
    assert "and 4980 more unknown parameters" in err
    assert len(err.splitlines()) < 40


@pytest.mark.parametrize("argv, needle", [
    (["simulate", "--rpm", "888", "--rpm", "999"], "--rpm given more than once"),
    (["simulate", "--set", "k_s=2e5", "--set", "k_s=3e5"], "--set k_s: given more than once"),
    (["sweep", "--rpm", "888", "--rpm", "999", "--dry-run"], "--rpm given more than once"),
    (["sweep", "--set", "k_s=2e5", "--set", "k_s=3e5", "--dry-run"], "--set k_s: given twice"),
    (["params", "--set", "k_s=2e5", "--set", "k_s=3e5"], "given more than once"),
])
def test_item_14_a_repeated_flag_is_refused(capsys, argv, needle):
    assert main(argv) == 2
    assert needle in _err(capsys)


def test_item_17_the_api_and_the_command_give_the_same_run(capsys):
    from wetclutch_core import compute_metrics, load_parameters, paper_scenario, simulate

    params = load_parameters()
    api = compute_metrics(simulate(params, paper_scenario(rpm=2488, pressure_mpa=1.6)))
    assert main(["simulate", "--rpm", "2488", "--pressure-mpa", "1.6", "--t-end", "4",
                 "--json"]) == 0
    command = json.loads(capsys.readouterr().out)
    assert api.engagement_time_s == command["engagement_time_s"]
    assert api.gap_deviation_coefficient == command["gap_deviation_coefficient"]
    assert paper_scenario().T_oil == params.T_oil_nominal


def test_item_18_a_sweep_of_one_default_point_is_bit_identical_to_simulate(capsys):
    assert main(["sweep", "--workers", "0", "--json", "--rpm", "2488", "--t-end", "4",
                 "--no-progress"]) == 0
    swept = json.loads(capsys.readouterr().out)["metrics"]
    assert main(["simulate", "--rpm", "2488", "--t-end", "4", "--json"]) == 0
    single = json.loads(capsys.readouterr().out)
    for metric in ("engagement_time_s", "disengagement_time_s", "gap_deviation_coefficient"):
        assert swept[metric]["min"] == single[metric], metric


def test_item_19_sweep_figure_titles_come_from_the_runs():
    from wetclutch_core.studies.paper_targets import PointResult
    from wetclutch_core.studies.reproduce import study_points, sweep_title

    rows = [PointResult(p, 1.0, 2.5, 0.7, 0.6, True, oil_temperature_C=63.5)
            for p in study_points(("rotation_speed",))]
    assert sweep_title("rotation_speed", rows) == "rotation speed (1.6 MPa, 63.5 degC)"


def test_item_20_an_exported_set_keeps_where_each_value_came_from(tmp_path, capsys):
    mine = tmp_path / "mine.toml"
    assert main(["params", "--params", "paper_calibrated", "--set", "k_s=2e5"]) == 0
    original = capsys.readouterr().out
    assert main(["params", "--params", "paper_calibrated", "--set", "k_s=2e5", "--export",
                 str(mine)]) == 0
    capsys.readouterr()
    assert main(["params", "--params", str(mine)]) == 0
    again = capsys.readouterr().out
    count = original.splitlines()[0].split("values, ")[1]
    assert again.splitlines()[0].endswith(count)
    marked = [line.split()[1] for line in original.splitlines()[1:] if line.startswith("*")]
    assert marked and marked == [line.split()[1] for line in again.splitlines()[1:]
                                 if line.startswith("*")]
    assert "[--set k_s=200000.0]" in again


def test_item_21_sweep_and_sensitivity_help_name_the_default_set(capsys):
    from wetclutch_core.parameters import default_parameter_set_name

    for command in ("sweep", "sensitivity", "simulate"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert f"(default: {default_parameter_set_name()})" in text, command


def test_item_22_the_report_may_go_into_the_out_folder_reproduce_creates(tmp_path, capsys):
    from wetclutch_core.commands.reproduce import report_problems

    out = tmp_path / "repro"
    assert report_problems(str(out / "VALIDATION.md"), str(out)) == []
    assert report_problems(str(out / "VALIDATION.png"), str(out))
    assert report_problems(str(tmp_path / "elsewhere" / "V.md"), str(out))


def test_sweep_files_name_the_parameter_set(tmp_path, capsys):
    import csv

    out = tmp_path / "s.csv"
    assert main(["sweep", "--rpm", "888", "--params", "paper_table1", "--out", str(out),
                 *SHORT]) == 0
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows[0]["parameter_set"] == "paper_table1"


def test_plot_draws_an_existing_result(tmp_path, capsys):
    result = tmp_path / "r.csv"
    assert main(["simulate", "--t-end", "0.5", "--out", str(result)]) == 0
    assert main(["plot", str(result)]) == 0
    assert (tmp_path / "r.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["plot", str(result), "--columns", "torque,gap[1]", "--out",
                 str(tmp_path / "c.svg")]) == 0
    assert (tmp_path / "c.svg").stat().st_size > 0
    capsys.readouterr()
    assert main(["plot", str(result), "--columns", "nope"]) == 2  # r.png exists, nope unknown
    err = _err(capsys)
    assert "exists" in err


def test_item_4_a_sweep_result_on_a_full_disk_keeps_its_rows_and_prints_them(
        tmp_path, monkeypatch, capsys):
    from wetclutch_core.studies.sweep.store import journal_path

    _full_disk(monkeypatch)
    out = tmp_path / "s.csv"
    assert main(["sweep", "--rpm", "888,2488", "--out", str(out), "--json", *SHORT]) == 1
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert summary["ok"] == 2 and summary["metrics"]["peak_torque_Nm"]["finite"] == 2
    assert f"cannot write {str(out)!r}: No space left on device" in captured.err
    assert str(journal_path(out)) in captured.err and "--resume" in captured.err
    assert journal_path(out).exists()  # the rows survive for --resume


def test_item_1_two_sweep_processes_on_one_out_the_second_is_refused(tmp_path):
    import signal

    from wetclutch_core.studies.sweep.store import lock_path

    out = tmp_path / "c.csv"
    base = [sys.executable, "-m", "wetclutch_core.cli", "sweep", "--out", str(out),
            "--force", "--t-end", "0.4", "--workers", "0", "--no-progress"]
    first = subprocess.Popen(base + ["--rpm", "888:2488:60"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    paused = False
    try:
        for _ in range(1200):  # until the first one holds the lock
            if lock_path(out).exists() or first.poll() is not None:
                break
            time.sleep(0.01)
        # hold the first sweep still while the second starts: the overlap does not depend on
        # how fast this machine runs 60 points against how fast it starts a Python process
        first.send_signal(signal.SIGSTOP)
        paused = True
        overlapped = first.poll() is None and lock_path(out).exists()
        second = subprocess.run(base + ["--rpm", "1000,1100"], capture_output=True,
                                text=True, cwd=tmp_path, timeout=120)
    finally:
        if paused:
            first.send_signal(signal.SIGCONT)
        first_out, first_err = first.communicate(timeout=300)
    assert overlapped, "the first sweep ended before it held the lock: no overlap tested"
    assert first.returncode == 0, first_err
    assert second.returncode == 2 and str(lock_path(out)) in second.stderr
    import csv

    with open(out, newline="") as fh:
        assert len(list(csv.DictReader(fh))) == 60  # the first sweep's rows, all of them


def test_units_in_the_sweep_csv_header_and_the_file_still_resumes(tmp_path, capsys):
    import csv

    out = tmp_path / "s.csv"
    assert main(["sweep", "--rpm", "888", "--set", "k_s=1e5,2e5", "--out", str(out),
                 *SHORT]) == 0
    with open(out, newline="") as fh:
        header = next(csv.reader(fh))
    assert "k_s [N/m]" in header and "engagement_time_s" in header and "rpm" in header
    capsys.readouterr()
    assert main(["sweep", "--rpm", "888,1688", "--set", "k_s=1e5,2e5", "--out", str(out),
                 "--resume", "--json", *SHORT]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["computed"], summary["skipped_existing"]) == (2, 2)
