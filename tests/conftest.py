"""Shared fixtures: parameter sets and one paper-scenario run per session (reused widely)."""

from __future__ import annotations

import pytest

from wetclutch_core import load_parameters, paper_scenario, simulate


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
