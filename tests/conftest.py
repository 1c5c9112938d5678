"""Shared fixtures: parameter sets and one paper-scenario run per session (reused widely)."""

from __future__ import annotations

import pytest

from wetclutch_core import load_parameters, paper_scenario, simulate

#: fixtures whose set-up takes tens of seconds (building the FMUs, a C host, a Dask
#: cluster, a fitted study): every test that uses one is marked ``slow``
SLOW_FIXTURES = frozenset({
    "cosim_dist", "fmu_path", "fmus", "host", "clutch_fmu", "dask_cluster", "dask_sweep",
    "local_sweep", "reproduced", "tiny_study", "libcosim_run", "ssp_path", "monolithic",
})


def pytest_collection_modifyitems(config, items) -> None:
    """``pytest -m "not slow"`` is the fast path (about 3 minutes on 2 cores): a test is slow
    when it is marked so or uses one of :data:`SLOW_FIXTURES` (directly or through another
    fixture; pytest's ``fixturenames`` is the closure)."""
    slow = pytest.mark.slow
    for item in items:
        if SLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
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
