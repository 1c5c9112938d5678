"""`wetclutch simulate` and `wetclutch params` as a user runs them."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest

from wetclutch_core.cli import main
from wetclutch_core.parameters import load_parameters
from wetclutch_core.units import kelvin_to_celsius

REQUIRED_JSON_KEYS = {
    "engagement_time_s", "disengagement_time_s", "gap_deviation_coefficient",
    "gap_deviation_coefficient_pairs", "simulated_time_s", "wall_time_s", "rhs_evaluations",
}


def test_simulate_json_has_the_promised_keys(capsys):
    assert main(["simulate", "--rpm", "888", "--pressure-mpa", "1.3", "--t-end", "2.5",
                 "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert REQUIRED_JSON_KEYS <= set(data)
    assert data["simulated_time_s"] == pytest.approx(2.5)
    # not given: the oil temperature is the default set's nominal one
    nominal_c = kelvin_to_celsius(load_parameters().T_oil_nominal)
    assert data["rpm"] == 888 and data["pressure_mpa"] == 1.3
    assert data["oil_temp_c"] == pytest.approx(nominal_c)
    assert data["rhs_evaluations"] > 0


def test_simulate_writes_csv_and_figure(tmp_path, capsys):
    out, fig = tmp_path / "r.csv", tmp_path / "fig.png"
    assert main(["simulate", "--t-end", "1.0", "--out", str(out), "--plot", str(fig)]) == 0
    text = capsys.readouterr().out
    assert "engagement time" in text
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    # FMU variable names, the SI unit in brackets (issue 21)
    assert {"time [s]", "torque [N*m]", "omega_out [rad/s]", "gap[0] [m]", "gap[8] [m]",
            "U_gd [1]"} <= set(rows[0])
    assert float(rows[-1]["time [s]"]) == pytest.approx(1.0)
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp leftovers


@pytest.mark.parametrize("argv, needle", [
    (["--rpm", "-1"], "--rpm"), (["--rpm", "nan"], "--rpm"),
    (["--pressure-mpa", "-0.5"], "--pressure-mpa"), (["--oil-temp-c", "-300"], "--oil-temp-c"),
    (["--t-end", "0"], "--t-end"), (["--rtol", "abc"], "--rtol"),
])
def test_bad_flags_are_refused_with_a_reason(argv, needle, capsys):
    assert main(["simulate", *argv]) == 2
    assert needle in capsys.readouterr().err


def test_bad_parameter_overrides_list_every_problem(capsys):
    assert main(["simulate", "--set", "k_s=-1", "--set", "nope=3"]) == 2
    err = capsys.readouterr().err
    assert "k_s" in err and "nope" in err and "2 problem" in err
    assert main(["simulate", "--params", "no_such_set"]) == 2
    assert "shipped sets" in capsys.readouterr().err


@pytest.mark.parametrize("flag, target, needle", [
    ("--out", "{tmp}", "is a folder"),
    ("--plot", "{tmp}", "is a folder"),
    ("--plot", "{tmp}/figure.txt", "unsupported format '.txt'"),
    ("--out", "{tmp}/a_file/results.csv", "is a file, not a folder"),
])
def test_unwritable_result_paths_are_refused_before_simulating(flag, target, needle, tmp_path,
                                                               capsys):
    (tmp_path / "a_file").write_text("not a folder")
    assert main(["simulate", flag, target.format(tmp=tmp_path)]) == 2
    captured = capsys.readouterr()
    assert needle in captured.err and flag in captured.err
    assert "engagement time" not in captured.out  # refused before the run
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]  # nothing written


def test_a_figure_folder_that_is_a_file_is_refused_before_the_sweep(tmp_path, capsys):
    blocker = tmp_path / "figures"
    blocker.write_text("not a folder")
    assert main(["sweep", "--rpm", "888,2488", "--t-end", "0.3", "--workers", "0", "--no-progress",
                 "--out", str(tmp_path / "s.csv"), "--figure7", "--figures", str(blocker)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert not (tmp_path / "s.csv").exists()  # refused before any point ran


def test_params_lists_values_units_and_sources(capsys):
    assert main(["params", "--params", "paper_table1"]) == 0
    out = capsys.readouterr().out
    assert "k_r" in out and "N/m" in out and "paper Table 1" in out and "[assumed]" in out


def test_console_script_help_explains_commands():
    proc = subprocess.run([sys.executable, "-m", "wetclutch_core.cli", "--help"],
                          capture_output=True, text=True, check=True)
    assert "simulate" in proc.stdout and "params" in proc.stdout


def test_messages_name_the_problem_plainly(tmp_path, capsys):
    assert main(["simulate", "--set", "n_pairs=0"]) == 2
    assert "n_pairs = 0: must be >= 1" in capsys.readouterr().err
    assert main(["simulate", "--params", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert main(["simulate", "--rtol", "0.5"]) == 2
    assert "rtol" in capsys.readouterr().err
    assert main(["simulate", "--t-end", "0.5"]) == 0
    assert "no release yet" in capsys.readouterr().out


def test_every_bad_flag_is_named_in_one_message(tmp_path, capsys):
    assert main(["simulate", "--set", "k_s=nan", "--rpm", "1e9", "--out", str(tmp_path),
                 "--plot", "fig.xyz", "--rtol", "abc", "--t-end", "1e6"]) == 2
    err = capsys.readouterr().err
    for needle in ("k_s", "--rpm", "is a folder", ".xyz", "--rtol", "--t-end"):
        assert needle in err, needle
    assert not list(tmp_path.iterdir())


def test_simulate_writes_parquet_by_extension_and_refuses_others(tmp_path, capsys):
    pq = pytest.importorskip("pyarrow.parquet")
    out = tmp_path / "run.parquet"
    assert main(["simulate", "--t-end", "0.3", "--out", str(out)]) == 0
    table = pq.read_table(out)
    assert table.num_rows > 10 and "gap[0]" in table.column_names
    assert main(["simulate", "--t-end", "0.3", "--out", str(tmp_path / "run.txt")]) == 2
    assert "use one of .csv, .parquet" in capsys.readouterr().err


@pytest.mark.parametrize("argv, needle", [
    (["--out", ""], "empty file name"),
    (["--out", "{tmp}/same.png", "--plot", "{tmp}/same.png"], "name the same file"),
    (["--out", "{tmp}/a/b/c.csv"], "does not exist (create it first)"),
    (["--t-end", "1e6"], "step budget"),
])
def test_simulate_refuses_outputs_and_budgets_before_the_run(argv, needle, tmp_path, capsys):
    assert main(["simulate", *[a.format(tmp=tmp_path) for a in argv]]) == 2
    assert needle in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_simulate_json_reports_the_real_time_factor(capsys):
    assert main(["simulate", "--t-end", "0.5", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["real_time_factor"] == pytest.approx(data["simulated_time_s"]
                                                     / data["wall_time_s"])


def test_params_names_the_set_marks_overrides_and_credits_the_calibration(capsys):
    assert main(["params", "--params", "paper_calibrated", "--set", "T_r=700"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("# parameter set paper_calibrated with T_r=700")
    by_name = {line[2:].split()[0]: line for line in lines[1:]}
    assert by_name["T_r"].startswith("*") and "[--set T_r=700.0]" in by_name["T_r"]
    assert by_name["A_p"].startswith("*") and "fitted by" in by_name["A_p"]
    assert by_name["R_o"].startswith(" ") and "paper Table 1" in by_name["R_o"]


def test_a_parameter_file_inherits_and_export_writes_a_complete_set(tmp_path, capsys):
    from wetclutch_core.parameters import load_parameters

    mine = tmp_path / "mine.toml"
    mine.write_text('base = "paper_table1"\n[parameters]\nk_s = 3e5\n')
    table1 = load_parameters("paper_table1")
    assert load_parameters(mine) == table1.replace(k_s=3e5)
    assert main(["params", "--params", str(mine)]) == 0
    assert f"set in {mine}" in capsys.readouterr().out
    full = tmp_path / "full.toml"
    assert main(["params", "--params", str(mine), "--set", "T_r=700", "--export",
                 str(full)]) == 0
    assert load_parameters(full) == table1.replace(k_s=3e5, T_r=700.0)
    assert main(["params", "--export", str(full)]) == 2  # exists, no --force
    assert "exists" in capsys.readouterr().err


def test_params_into_a_closed_pipe_ends_quietly():
    proc = subprocess.run(f"{sys.executable} -m wetclutch_core.cli params | head -1",
                          shell=True, capture_output=True, text=True, timeout=60)
    assert proc.stdout.startswith("# parameter set")
    assert proc.stderr == ""


# ---------------------------------------------------------------------------------------
# every command with bad arguments: exit 2, a message, never a traceback, fast
# ---------------------------------------------------------------------------------------
BAD_INVOCATIONS = [
    ["simulate", "--set", "k_s=nan", "--rpm", "1e9", "--out", "{dir}", "--plot", "fig.xyz"],
    ["simulate", "--params", "nosuch", "--set", "k_s=nan", "--rpm", "-inf"],
    ["simulate", "--out", "/proc/run.csv"],
    ["simulate", "--t-end", "1e6"],
    ["simulate", "--bogus", "3", "--rtol", "0.5"],
    ["params", "--params", "{file}", "--export", "/proc/x.toml"],
    ["calibrate", "--out", "{dir}", "--maxiter", "1e3", "--base", "nosuch"],
    ["reproduce", "--out", "{file}", "--report", "{dir}", "--points-per-sweep", "1.5"],
    ["reproduce", "--out", "/proc/docs"],
    ["sweep", "--workers", "-1", "--rpm", "888:2488:1e9"],
    ["sweep", "--samples", "1e9", "--rpm", "888:2488"],
    ["sweep", "--samples", "1000000", "--rpm", "888:2488"],
    ["sweep", "--rtol", "0.5", "--scheduler", "bogus", "--rpm", "888,1e9"],
    ["sweep", "--rpm", "888,2488", "--out", "{file}.xyz", "--figures", "/proc/figs",
     "--figure7"],
    ["sweep", "--rpm", "-inf", "--pressure-mpa", "nan", "--oil-temp-c", "-80"],
    ["sensitivity", "--samples", "4", "--plot", "bars.xyz", "--out", "/proc/x.csv"],
    ["sensitivity", "--samples", "3", "--plot", "{dir}", "--rpm", "nan:1000"],
    ["cosim", "--step", "-1", "--t-end", "nan", "--bogus"],
    ["sweep", "--samples", "2", "--rpm", "888:2488", "--seed", "-1", "--dry-run"],
    ["sensitivity", "--samples", "2", "--seed", "-1", "--rpm", "888:2488"],
    ["calibrate", "--seed", "99999999999", "--maxiter", "1", "--popsize", "1"],
    ["discriminate", "--seed", "-1", "--variant", "specified", "--maxiter", "1",
     "--out", "{dir}/study"],
    ["discriminate", "--records-only", "--write-set", "{file}.csv", "--out", "{file}"],
    ["nosuchcommand"],
]


def _run_bad(argv: list[str], folder) -> tuple[list[str], subprocess.CompletedProcess, float]:
    import time

    file = folder / "a_file"
    file.write_text("x")
    argv = [a.format(dir=folder, file=file) for a in argv]
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "wetclutch_core.cli", *argv],
                          capture_output=True, text=True, timeout=60, cwd=folder)
    return argv, proc, time.monotonic() - t0


def test_every_command_refuses_bad_arguments_without_a_traceback(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    folders = []
    for i in range(len(BAD_INVOCATIONS)):
        folders.append(tmp_path / f"case{i}")
        folders[-1].mkdir()
    with ThreadPoolExecutor(2) as pool:
        runs = list(pool.map(_run_bad, BAD_INVOCATIONS, folders))
    for argv, proc, _seconds in runs:
        text = proc.stdout + proc.stderr
        assert "Traceback" not in text, (argv, text)
        assert proc.returncode == 2, (argv, proc.returncode, text)
        assert "error" in proc.stderr, (argv, text)
    # refused before any work: nothing written (no timed assertion: a loaded machine is slow;
    # a command that started working would hang past the 60 s timeout or write its output)
    for folder in folders:
        assert sorted(p.name for p in folder.iterdir()) == ["a_file"], folder


def test_build_fmu_refuses_an_output_that_cannot_be_a_folder(tmp_path):
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "build_fmu.py"
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    for out in (str(blocker), "/proc/x"):
        proc = subprocess.run([sys.executable, str(script), "--out", out],
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2 and "Traceback" not in proc.stderr
        assert "--out" in proc.stderr
