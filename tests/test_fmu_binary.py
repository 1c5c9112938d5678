"""The project's FMU binary (fmu_src/c) in a plain C master and from fmpy's command line.

Both FMUs are built once; ``tests/c_host/fmi2_cs_host.c`` is compiled and runs each of them
20 times with stdout/stderr going to files and LD_PRELOAD, PYTHONHOME and PYTHONPATH removed
from its environment: every exit must be clean and every run give the fmpy (Python host)
results, a bit-identical replay of a restored state, fmi2Error for a refused value and a wrong
communication point (after which the FMU is in the error state: the next doStep is refused
too, until fmi2SetFMUstate restores the state saved before it), fmi2Discard for a NaN input
with fmi2LastSuccessfulTime at the step's start (the NaN set itself: fmi2Warning, the value
held), and every refusal logged although debug logging is off.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "fmu_src"))


fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
RUNS = 20
#: Variables that a caller of a drop-in FMU must not need.
SCRUBBED = ("LD_PRELOAD", "PYTHONHOME", "PYTHONPATH", "WETCLUTCH_PYTHON_LIBRARY",
            "WETCLUTCH_PYTHON_EXECUTABLE", "WETCLUTCH_PYTHON_HOME", "WETCLUTCH_PYTHON_PATH")
#: Per FMU: steps, reported outputs, start values, a refused set, the input set to NaN.
CASES = {
    "wetclutch": {"steps": 60, "outputs": ("torque", "omega_out", "gap[1]"), "start": {},
                  "refused": ("k_s", -1.0), "nan_input": "p_control"},
    "drivetrain_inertia": {"steps": 100, "outputs": ("torque", "omega", "twist"),
                           "start": {"omega_hub": 50.0}, "refused": ("I_load", -1.0),
                           "nan_input": "omega_hub"},
}


@pytest.fixture(scope="module")
def fmus(cosim_dist, tmp_path_factory) -> dict[str, tuple[Path, object]]:
    """Every FMU of the session's build (tests/conftest.py), extracted; stem -> (folder, model
    description)."""
    result = {}
    for fmu in (a for name, a in cosim_dist.items() if name.endswith(".fmu")):
        unzipped = Path(extract(str(fmu), str(tmp_path_factory.mktemp(fmu.stem))))
        result[fmu.stem] = (unzipped, read_model_description(str(fmu)))
    return result


def scrubbed_environment() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k not in SCRUBBED}


def host_command(c_host: Path, unzipped: Path, md, case: dict) -> list[str]:
    vr = {v.name: v.valueReference for v in md.modelVariables}
    command = [str(c_host), "-n", str(case["steps"]), "-r"]
    for name in case["outputs"]:
        command += ["-o", str(vr[name])]
    for name, value in case["start"].items():
        command += ["-s", f"{vr[name]}={value!r}"]
    name, value = case["refused"]
    command += ["-e", f"{vr[name]}={value!r}", "-d", str(vr[case["nan_input"]])]
    binary = unzipped / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    return command + [str(binary), (unzipped / "resources").as_uri(), md.guid]


def run_to_files(command: list[str], folder: Path, k: int) -> tuple[int, str, str]:
    out, err = folder / f"run{k}.out", folder / f"run{k}.err"
    with out.open("w") as stdout, err.open("w") as stderr:
        code = subprocess.run(command, stdout=stdout, stderr=stderr, env=scrubbed_environment(),
                              timeout=300).returncode
    return code, out.read_text(), err.read_text()


def fields(text: str, tag: str) -> dict[str, float]:
    found = {}
    for line in text.splitlines():
        if line.startswith(tag + " "):
            found.update((k, float(v)) for k, v in re.findall(r"(\w+)=(\S+)", line))
    return found


def python_host_outputs(unzipped: Path, md, case: dict) -> list[float]:
    """The same steps through fmpy in this (Python) process."""
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipped),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="python_host")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    for name, value in case["start"].items():
        fmu.setReal([vr[name]], [value])
    fmu.exitInitializationMode()
    for k in range(case["steps"]):
        fmu.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
    values = fmu.getReal([vr[n] for n in case["outputs"]])
    fmu.terminate()
    fmu.freeInstance()
    return values


def test_both_fmus_carry_the_project_binary_and_their_environment(fmus):
    for unzipped, md in fmus.values():
        assert "fmu_src/c built with" in md.generationTool
        assert md.coSimulation.needsExecutionTool is False
        record = (unzipped / "resources" / "python_environment.txt").read_text()
        assert f"executable={sys.executable}" in record and "library=" in record
        # only the platform built and tested here: pythonfmu's win64/darwin64 binaries removed
        assert [p.name for p in (unzipped / "binaries").iterdir()] == ["linux64"]
        readelf = shutil.which("readelf")
        if readelf:
            binary = unzipped / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
            dynamic = subprocess.run([readelf, "-d", str(binary)], capture_output=True,
                                     text=True, check=True).stdout
            assert "libpython" not in dynamic  # loaded at run time, never linked


@pytest.mark.parametrize("name", sorted(CASES))
def test_c_host_runs_the_fmu_20_times_with_clean_exits(fmus, c_host, tmp_path, name):
    unzipped, md = fmus[name]
    case = CASES[name]
    command = host_command(c_host, unzipped, md, case)
    with ThreadPoolExecutor(max_workers=2) as pool:
        runs = list(pool.map(lambda k: run_to_files(command, tmp_path, k), range(RUNS)))
    codes = [code for code, _, _ in runs]
    assert codes == [0] * RUNS, runs[next(i for i, c in enumerate(codes) if c)][2][-2000:]
    results = {out.split("CHECK logged")[0] for _, out, _ in runs}
    assert len(results) == 1  # every run the same numbers
    _, out, err = runs[0]
    got = fields(out, "RESULT")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    values = [got[f"vr{vr[n]}"] for n in case["outputs"]]
    np.testing.assert_allclose(values, python_host_outputs(unzipped, md, case), rtol=1e-12)
    check = fields(out, "CHECK")
    t_end = case["steps"] * 1e-3
    assert check["replay_identical"] == 1
    assert check["wrong_point_status"] == ERROR and check["wrong_point_logged"] == 1
    assert check["last_time_after_wrong_point"] == pytest.approx(t_end, rel=1e-12)
    # that fmi2Error put the FMU into the error state: a doStep at the right point is refused
    # too (and logged) until the host restores the state it saved before (fmi2SetFMUstate),
    # from which the discard check below steps
    assert check["error_state_status"] == ERROR and check["error_state_logged"] == 1
    assert check["restore_status"] == OK
    assert check["refused_status"] == ERROR and check["refused_logged"] == 1
    assert check["nan_set_status"] == WARNING  # held: the next doStep is discarded
    assert check["discard_status"] == DISCARD and check["discard_logged"] == 1
    assert check["last_time_after_discard"] == pytest.approx(t_end, rel=1e-12)
    assert check["terminated"] == 1
    refused_name = case["refused"][0]
    assert f"|{ERROR}|logStatusError] {refused_name} " in err  # debug logging was off
    assert f"|{DISCARD}|logStatusDiscard] step at t = " in err
    assert f"|{OK}|" not in err  # fmi2OK messages only with debug logging on


def test_fmpy_simulate_reports_an_invalid_parameter_and_a_nan_input(fmus, tmp_path):
    """`fmpy simulate ... --start-values k_s -1` (no --debug-logging) must fail visibly; a NaN
    or out-of-envelope input start value is printed as a warning, the first step is discarded
    and the run ends at t = 0 (fmi2Terminated), with the reason printed."""
    unzipped, _ = fmus["wetclutch"]
    fmu = tmp_path / "wetclutch.fmu"
    shutil.make_archive(str(fmu.with_suffix("")), "zip", unzipped)
    fmu.with_suffix(".zip").rename(fmu)

    def simulate(name: str, value: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "fmpy", "simulate", str(fmu),
                               "--stop-time", "0.01", "--start-values", name, value,
                               "--output-file", str(tmp_path / "out.csv")],
                              capture_output=True, text=True, timeout=300, cwd=tmp_path)

    done = simulate("k_s", "-1")
    assert done.returncode != 0
    assert "[ERROR] k_s = -1.0 rejected" in done.stdout + done.stderr
    for value, text in (("nan", "T_oil = nan K: not a finite number"),
                        ("100", "T_oil = 100.0 K is outside the envelope")):
        done = simulate("T_oil", value)
        printed = done.stdout + done.stderr
        assert f"[WARNING] {text}" in printed
        assert "[DISCARD] step at t = 0.0 s not taken, invalid input" in printed
        rows = (tmp_path / "out.csv").read_text().splitlines()
        assert len(rows) <= 3  # header and t = 0: nothing was simulated


def test_without_a_compiler_the_build_keeps_pythonfmus_binary(tmp_path, monkeypatch, capsys):
    import zipfile

    import fmu_binary

    fmu = tmp_path / "model.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("binaries/linux64/model.so", b"pythonfmu prebuilt")
        zf.writestr("resources/slavemodule.txt", "model_slave")
    monkeypatch.setattr(fmu_binary, "find_c_compiler", lambda: None)
    note = fmu_binary.install_binary(fmu, "model", exclude=[ROOT])
    assert note.startswith("pythonfmu prebuilt binary") and "no C compiler" in note
    assert "no C compiler found" in capsys.readouterr().err
    with zipfile.ZipFile(fmu) as zf:
        assert zf.read("binaries/linux64/model.so") == b"pythonfmu prebuilt"
        record = zf.read("resources/python_environment.txt").decode()
    assert f"executable={sys.executable}" in record
    assert f"path={ROOT}" not in record.splitlines()  # the checkout is not recorded


def test_an_unloadable_python_is_reported_by_instantiate(fmus, c_host, tmp_path):
    """fmi2Instantiate returns NULL and logs what it tried: the file, dlerror, the variable."""
    unzipped, md = fmus["drivetrain_inertia"]
    env = dict(scrubbed_environment(), WETCLUTCH_PYTHON_LIBRARY="/nonexistent/libpython3.so")
    binary = unzipped / "binaries" / "linux64" / "drivetrain_inertia.so"
    done = subprocess.run([str(c_host), "-n", "1", str(binary), (unzipped / "resources").as_uri(),
                           md.guid], capture_output=True, text=True, env=env, timeout=60)
    assert done.returncode == 1
    assert "cannot load libpython /nonexistent/libpython3.so" in done.stderr
    assert "WETCLUTCH_PYTHON_LIBRARY" in done.stderr
    assert "fmi2Instantiate returned NULL" in done.stderr


def instantiate_in_c_host(fmus, c_host, name: str, env: dict, guid: str | None = None,
                          resources: str | None = None, steps: int = 1):
    """One short run of FMU ``name`` in the C host with ``env`` added to a scrubbed environment."""
    unzipped, md = fmus[name]
    binary = unzipped / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    return subprocess.run([str(c_host), "-n", str(steps), str(binary),
                           resources or (unzipped / "resources").as_uri(), guid or md.guid],
                          capture_output=True, text=True, env={**scrubbed_environment(), **env},
                          timeout=300)


def other_python() -> Path | None:
    """Prefix of an installed Python of another minor version with a shared libpython."""
    sys.path.insert(0, str(ROOT / "bench"))
    from bench_exits import other_python_home

    return other_python_home()


@pytest.mark.parametrize("home", ["/nonexistent", "other"])
def test_a_foreign_pythonhome_neither_ends_the_host_nor_stops_the_fmu(fmus, c_host, home):
    """The interpreter starts isolated: the host's PYTHONHOME (a missing folder, another
    Python's prefix) is ignored with a warning; before, CPython ended the host with
    'Fatal Python error: init_fs_encoding'."""
    if home == "other":
        found = other_python()
        if found is None:
            pytest.skip("no Python of another minor version installed")
        home = str(found)
    done = instantiate_in_c_host(fmus, c_host, "drivetrain_inertia", {"PYTHONHOME": home},
                                 steps=3)
    assert done.returncode == 0, done.stderr[-2000:]
    assert f"PYTHONHOME={home} is ignored" in done.stderr
    assert "Fatal Python error" not in done.stderr


def test_a_home_that_cannot_start_is_a_message_and_null(fmus, c_host):
    """WETCLUTCH_PYTHON_HOME=/nonexistent: CPython's status comes back as a message naming
    the variable that fixes it; fmi2Instantiate returns NULL, the host exits normally."""
    done = instantiate_in_c_host(fmus, c_host, "drivetrain_inertia",
                                 {"WETCLUTCH_PYTHON_HOME": "/nonexistent"})
    assert done.returncode == 1  # the host's own verdict, not a signal
    assert "did not start: init_fs_encoding" in done.stderr
    assert "Unset WETCLUTCH_PYTHON_HOME" in done.stderr
    assert "fmi2Instantiate returned NULL" in done.stderr


def test_a_library_of_another_python_version_is_refused_before_it_starts(fmus, c_host):
    found = other_python()
    if found is None:
        pytest.skip("no Python of another minor version installed")
    library = sorted((found / "lib").glob("libpython3*.so*"))[0]
    done = instantiate_in_c_host(fmus, c_host, "drivetrain_inertia",
                                 {"WETCLUTCH_PYTHON_LIBRARY": str(library)})
    assert done.returncode == 1
    assert "but the FMU's environment is Python" in done.stderr
    assert "WETCLUTCH_PYTHON_EXECUTABLE" in done.stderr
    assert "fmi2Instantiate returned NULL" in done.stderr


def test_a_deleted_build_environment_names_the_recorded_path_and_the_fix(fmus, c_host, tmp_path):
    """The venv the FMU was built with is gone: the import failure says so and names
    WETCLUTCH_PYTHON_EXECUTABLE; the traceback's '#' reach the FMI log doubled ('##')."""
    unzipped, md = fmus["wetclutch"]
    copy = tmp_path / "wetclutch"
    shutil.copytree(unzipped, copy)
    record = copy / "resources" / "python_environment.txt"
    gone = "/nonexistent/deleted-venv"
    lines = [line.replace(sys.prefix, gone) for line in record.read_text().splitlines()
             if not (line.startswith("path=") and sys.prefix in line)]
    record.write_text("\n".join(lines) + "\n")
    env = {"XDG_CACHE_HOME": str(tmp_path / "cache"), "WETCLUTCH_FMU_CORE": "bundled"}
    done = subprocess.run([str(c_host), "-n", "1", str(copy / "binaries" / "linux64" /
                                                         "wetclutch.so"),
                           (copy / "resources").as_uri(), md.guid], capture_output=True,
                          text=True, env={**scrubbed_environment(), **env}, timeout=300)
    if "No module named" not in done.stderr:
        pytest.skip("the recorded home has the FMU's packages itself")
    assert done.returncode == 1
    assert f"built with {gone}/bin/python" in done.stderr and "no longer exists" in done.stderr
    assert "Set WETCLUTCH_PYTHON_EXECUTABLE" in done.stderr
    logged = [line for line in done.stderr.splitlines() if line.startswith("[c_host|")]
    assert logged and "fmi2Instantiate returned NULL" in done.stderr
    assert "## noqa" in done.stderr  # the FMI log's copy: '#' escaped
    assert "  # noqa" in done.stderr  # the plain stderr copy


def test_a_wrong_guid_is_refused_with_a_message(fmus, c_host):
    done = instantiate_in_c_host(fmus, c_host, "drivetrain_inertia", {},
                                 guid="{00000000-0000-0000-0000-000000000000}")
    assert done.returncode == 1
    assert "fmuGUID '{00000000-0000-0000-0000-000000000000}' is not this FMU's" in done.stderr
    assert "fmi2Instantiate returned NULL" in done.stderr


def test_a_resources_path_too_long_for_the_binary_is_reported_not_truncated(fmus, c_host):
    unzipped, _ = fmus["drivetrain_inertia"]
    uri = (unzipped / "resources").as_uri() + "/" + "x/" * 2100
    done = instantiate_in_c_host(fmus, c_host, "drivetrain_inertia", {}, resources=uri)
    assert done.returncode == 1
    assert "is longer than 4095 bytes" in done.stderr
    assert "fmi2Instantiate returned NULL" in done.stderr


def test_a_non_ascii_resources_path_works_in_a_c_locale_host(fmus, c_host, tmp_path):
    """The isolated start leaves the host's locale alone; UTF-8 mode keeps the file system
    encoding UTF-8 in a host running with the C locale (ASCII otherwise: the import failed)."""
    unzipped, md = fmus["drivetrain_inertia"]
    copy = tmp_path / "modèle ü"
    shutil.copytree(unzipped, copy)
    env = {k: v for k, v in scrubbed_environment().items() if not k.startswith("LC_")}
    env.update(LC_ALL="C", LANG="C")
    done = subprocess.run([str(c_host), "-n", "3", str(copy / "binaries" / "linux64" /
                                                         "drivetrain_inertia.so"),
                           (copy / "resources").as_uri(), md.guid], capture_output=True,
                          text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "RESULT" in done.stdout


def test_the_profiling_build_counts_the_calls_and_its_null_step_does_no_work(fmus, c_host,
                                                                              tmp_path):
    """bench_cosim.py --profile's binary (the same sources with -DWETCLUTCH_PROFILE): one JSON
    line per instance at fmi2FreeInstance with every doStep, getReal and setReal counted; its
    null step answers without work (the output does not move); the shipped binary writes
    nothing with the same environment."""
    sys.path.insert(0, str(ROOT / "fmu_src"))
    import fmu_binary

    unzipped, md = fmus["pressure_profile"]
    vr = {v.name: v.valueReference for v in md.modelVariables}
    copy = tmp_path / "profiled"
    shutil.copytree(unzipped, copy)
    binaries = copy / "binaries" / "linux64"
    build = fmu_binary.compile_binary(md.coSimulation.modelIdentifier, binaries,
                                      ("WETCLUTCH_PROFILE",))
    assert build.path is not None, build.note
    log = tmp_path / "profile.jsonl"

    def run(folder: Path, **env: str) -> str:
        binary = folder / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
        done = subprocess.run(
            [str(c_host), "-n", "400", "-o", str(vr["p_control"]), str(binary),
             (folder / "resources").as_uri(), md.guid], capture_output=True, text=True,
            env={**scrubbed_environment(), "WETCLUTCH_PROFILE_FILE": str(log), **env},
            timeout=300)
        assert done.returncode == 0, done.stderr[-2000:]
        return done.stdout

    run(unzipped)
    assert not log.exists()  # the shipped binary: no profiling at all
    stepped = run(copy)
    counted = json.loads(log.read_text())
    assert counted["null_step"] == 0
    assert counted["doStep_compiled"]["calls"] == 399
    # the first step, the host's doStep at a wrong communication point after the run, and
    # the doStep after it, refused for FMI 2.0's error state (tests/c_host: all in Python)
    assert counted["doStep_python"]["calls"] == 3
    assert counted["getReal_buffer"]["calls"] >= 400
    assert counted["doStep_compiled"]["seconds"] > 0.0
    log.unlink()
    frozen = run(copy, WETCLUTCH_PROFILE_NULL_STEP="1")
    counted = json.loads(log.read_text())
    assert counted["null_step"] == 1 and counted["doStep_compiled"]["calls"] == 0

    def final_pressure(stdout: str) -> float:
        return fields(stdout, "RESULT")[f"vr{vr['p_control']}"]

    # 0.4 s: the profile has risen from 0 (t_onset 0.3 s) when stepped, not when frozen
    assert final_pressure(stepped) > 0.0 and final_pressure(frozen) == 0.0
