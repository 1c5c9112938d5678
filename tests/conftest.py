"""Shared fixtures: parameter sets and one paper-scenario run per session (reused widely)."""

from __future__ import annotations

import pytest

from wetclutch_core import load_parameters, paper_scenario, simulate

#: fixtures whose set-up takes tens of seconds (building the FMUs, a C host, a Dask
#: cluster, a fitted study): every test that uses one is marked ``slow``
SLOW_FIXTURES = frozenset({
    "cosim_dist", "fmu_path", "fmus", "clutch_fmu", "dask_cluster", "dask_sweep",
    "local_sweep", "reproduced", "tiny_study", "libcosim_run", "ssp_path", "monolithic",
    "portable_dist", "c_host", "fmpy_only_venvs",  # tests/test_fmu_portable.py
})


#: single tests of more than ~10 s each (measured at load 9 on 2 cores, --durations): the
#: processes they start (every command's refusals, worker kills, sweeps in subprocesses)
SLOW_TESTS = frozenset({
    "test_cli.py::test_every_command_refuses_bad_arguments_without_a_traceback",  # 70 s
    "test_cosim_coupling.py::test_hub_model_coupling_is_stable_at_every_step_for_every_master",
    "test_cosim.py::test_drivetrain_step_after_terminate_is_discarded_with_the_reset_hint",
    "test_edges.py::test_item_9_reproduce_exits_1_when_a_published_metric_is_not_reached",
    "test_edges.py::test_item_1_two_sweep_processes_on_one_out_the_second_is_refused",
    "test_sweep.py::test_a_point_that_kills_its_worker_is_recorded_and_the_others_complete",
    "test_sweep.py::test_local_workers_return_each_row_as_its_point_finishes",
    "test_sweep.py::test_cli_grid_sweep_writes_results_figures_and_resumes",
})


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_auto_num_workers(config) -> int:
    """``-n auto`` (pyproject.toml's addopts): two workers at most, fewer on a one-core
    machine.  Each worker builds the session fixtures its files need (the environment-bound
    FMUs once per worker), so more workers would repeat those builds on the 2-core machines
    the suite is sized for."""
    import os

    return max(1, min(2, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                      else os.cpu_count() or 1))


def pytest_collection_modifyitems(config, items) -> None:
    """``pytest -m "not slow"`` is the fast path (under 3 minutes on 2 cores; 432 tests took
    6.6 min at load 9 before the SLOW_TESTS were added): a test is slow when it is marked
    so, is one of :data:`SLOW_TESTS`, or uses one of :data:`SLOW_FIXTURES` (directly or
    through another fixture; pytest's ``fixturenames`` is the closure)."""
    slow = pytest.mark.slow
    for item in items:
        name = f"{item.path.name}::{item.originalname}" if hasattr(item, "path") else ""
        if name in SLOW_TESTS or SLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(slow)


@pytest.fixture(scope="session")
def params():
    """The default parameter set (``parameters.default_parameter_set_name``: paper_reproduction
    while it meets the acceptance)."""
    return load_parameters()


@pytest.fixture(scope="session")
def table1_params():
    return load_parameters("paper_table1")


@pytest.fixture(scope="session")
def paper_run(params):
    """The paper's scenario at 2488 rpm, 1.6 MPa, 40 degC, 4 s, default parameters."""
    return simulate(params, paper_scenario(rpm=2488.0, pressure_mpa=1.6, oil_temp_c=40.0))


@pytest.fixture(scope="session", autouse=True)
def environment_bound_fmus_by_default():
    """The suite's FMU fixtures build the small environment-bound FMUs (fast: no runtime to
    trace and pack); tests/test_fmu_portable.py builds the self-contained ones, the default
    of ``python build_fmu.py``, once per session."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import build_fmu

    saved = build_fmu.BUILD_OPTIONS["self_contained"]
    build_fmu.BUILD_OPTIONS["self_contained"] = False
    yield
    build_fmu.BUILD_OPTIONS["self_contained"] = saved


@pytest.fixture(scope="session")
def cosim_dist(tmp_path_factory):
    """Every build_fmu.py artefact (FMUs and the .ssp), built once per session; name -> path."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import build_fmu

    artefacts, problems = build_fmu.build_all(tmp_path_factory.mktemp("dist"),
                                              report=lambda _: None)
    assert problems == []
    return {a.name: a for a in artefacts}


@pytest.fixture(scope="session")
def reproduced(tmp_path_factory):
    """``wetclutch reproduce`` on the reduced grid (2 points a sweep, figures, the report), run
    from a folder outside the checkout (issue 29 item 21: section 9 must still find the shipped
    study); (out folder, results.csv rows, report path).  Shared by tests/test_reproduce.py
    and tests/test_issue29.py: one run, not two."""
    import csv

    from wetclutch_core.cli import main

    cwd = tmp_path_factory.mktemp("elsewhere")
    out = tmp_path_factory.mktemp("reproduce")
    report = out / "VALIDATION.md"
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(cwd)  # not the checkout: no docs/discrimination here
        status = main(["reproduce", "--out", str(out), "--points-per-sweep", "2",
                       "--no-progress", "--report", str(report)])
    assert status == 0
    with open(out / "results.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    return out, rows, report


@pytest.fixture(scope="session")
def c_host(tmp_path_factory):
    """The project's plain C master (tests/c_host/fmi2_cs_host.c), compiled once per session
    with every warning an error; shared by tests/test_fmu_binary.py and
    tests/test_fmu_portable.py.  Skips without Linux and a C compiler."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    fmpy = pytest.importorskip("fmpy")
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None or sys.platform != "linux":
        pytest.skip("needs Linux and a C compiler")
    source = Path(__file__).resolve().parent / "c_host" / "fmi2_cs_host.c"
    exe = tmp_path_factory.mktemp("c_host") / "fmi2_cs_host"
    subprocess.run([compiler, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror",
                    f"-I{Path(fmpy.__file__).parent / 'c-code'}", "-o", str(exe), str(source),
                    "-ldl", "-lm"], check=True)
    return exe


@pytest.fixture
def local_rows():
    """``local_rows(tasks, workers)``: every row of ``tasks`` run on a started
    :class:`~wetclutch_core.studies.sweep.engine.LocalProcessBackend` of ``workers``
    processes (closed afterwards, also on failure), by ``point``."""
    from wetclutch_core.studies.sweep.engine import LocalProcessBackend

    def run(tasks, workers: int) -> dict:
        backend = LocalProcessBackend(workers)
        backend.start()
        try:
            return {row["point"]: row for row in backend.run(tasks)}
        finally:
            backend.close()

    return run
