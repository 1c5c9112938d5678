"""The SSP 1.0 package WetClutchDrivetrain.ssp: generated from the parameter sets, valid against
the SSP schemas, read back and simulated by fmpy.ssp, broken packages reported.

The FMUs and the .ssp are built once per session into a temporary folder.
"""

from __future__ import annotations

import re
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import build_fmu  # noqa: E402
from wetclutch_core.cosim import ssp_package  # noqa: E402
from wetclutch_core.parameters import load_parameters  # noqa: E402

fmpy = pytest.importorskip("fmpy")
from fmpy.ssp.simulation import simulate_ssp  # noqa: E402
from fmpy.ssp.ssd import ParameterSet, read_ssd, read_ssv  # noqa: E402


@pytest.fixture(scope="session")
def ssp_path(tmp_path_factory) -> Path:
    artefacts, problems = build_fmu.build_all(tmp_path_factory.mktemp("ssp_dist"),
                                              report=lambda _: None)
    assert problems == []
    return next(a for a in artefacts if a.suffix == ".ssp")


def rewritten(ssp: Path, target: Path, member: str, pattern: str, replacement: str) -> Path:
    """A copy of the package with one regular-expression replacement in one member."""
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(target, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == member:
                data, count = re.subn(pattern.encode(), replacement.encode(), data, count=1)
                assert count == 1, pattern
            dst.writestr(info, data)
    return target


def test_committed_ssp_sources_are_generated_from_the_parameter_sets():
    assert ssp_package.stale_sources(ROOT / "ssp") == [], \
        "run: python -m wetclutch_core.cosim.ssp_package generate"
    for name in ssp_package.parameter_set_names():
        params = load_parameters(name)
        pset = read_ssv(str(ROOT / "ssp" / f"{name}.ssv"))
        values = {p.name: p for p in pset.parameters}
        assert float(values["clutch.k_s"].value) == params.k_s
        assert values["clutch.k_s"].unit == "N/m"
        assert values["clutch.friction_law"].value == params.friction_law
        assert values["clutch.external_output_shaft"].value == "true"
        for field in ("I_f", "T_r", "shaft_speed_eps"):
            assert float(values[f"drivetrain.{field}"].value) == getattr(params, field)
            assert float(values[f"clutch.{field}"].value) == getattr(params, field)
        assert float(values["clutch.omega_in"].value) == params.omega_in_nominal


def test_unit_strings_resolve_to_the_same_base_units_as_the_fmus():
    for unit, exponents in build_fmu.UNIT_DEFINITIONS.items():
        assert ssp_package.base_unit_exponents(unit) == exponents, unit
    assert ssp_package.base_unit_exponents("N*m*s/rad") == {"kg": 1, "m": 2, "s": -1, "rad": -1}
    with pytest.raises(ssp_package.SspError, match="unknown symbol 'furlong'"):
        ssp_package.base_unit_exponents("furlong/s")


def test_package_passes_the_ssp_1_0_schemas_and_the_interface_checks(ssp_path):
    with zipfile.ZipFile(ssp_path) as zf:
        names = set(zf.namelist())
        assert {"SystemStructure.ssd", "resources/wetclutch.fmu",
                "resources/drivetrain_inertia.fmu", "resources/paper_table1.ssv",
                "resources/paper_calibrated.ssv", "resources/paper_scenario.csv"} <= names
        assert ssp_package.schema_problems(zf.read("SystemStructure.ssd"),
                                           "SystemStructureDescription.xsd", "ssd") == []
        for member in ("resources/paper_table1.ssv", "resources/paper_calibrated.ssv"):
            assert ssp_package.schema_problems(zf.read(member),
                                               "SystemStructureParameterValues.xsd",
                                               member) == []
    assert ssp_package.validate_ssp(ssp_path) == []


def test_fmpy_reads_the_system_structure_back(ssp_path):
    ssd = read_ssd(str(ssp_path))  # validates against SystemStructureDescription.xsd
    system = ssd.system
    assert system.name == "WetClutchDrivetrain"
    assert {(c.name, c.source) for c in system.elements} == {
        ("clutch", "resources/wetclutch.fmu"), ("drivetrain", "resources/drivetrain_inertia.fmu")}
    links = {(c.startElement, c.startConnector, c.endElement, c.endConnector)
             for c in system.connections}
    assert ("clutch", "torque", "drivetrain", "torque") in links
    assert ("drivetrain", "omega", "clutch", "omega_out_ext") in links
    assert (None, "p_control", "clutch", "p_control") in links
    assert [b.source for b in system.parameterBindings] == ["resources/paper_calibrated.ssv"]
    units = {u.name: u for u in ssd.units}
    assert (units["N*m"].kg, units["N*m"].m, units["N*m"].s) == (1, 2, -2)
    assert units["rad/s"].rad == 1 and units["rad/s"].s == -1


def test_fmpy_simulates_the_ssp_and_its_jacobi_master_chatters_at_lock_up(ssp_path):
    ssd = read_ssd(str(ssp_path))
    bound = ssd.system.parameterBindings[0].parameterValues[0]
    # fmpy 0.3 sets Enumerations by int(name): leave friction_law at the FMU's start value
    usable = ParameterSet(name=bound.name,
                          parameters=[p for p in bound.parameters if p.type != "Enumeration"])
    profile = np.loadtxt(ROOT / "ssp" / "inputs" / "paper_scenario.csv", delimiter=",",
                         skiprows=1)
    result = simulate_ssp(str(ssp_path), stop_time=0.7, step_size=1e-3, parameter_set=usable,
                          input={"p_control": lambda t: np.interp(t, profile[:, 0],
                                                                  profile[:, 1])})
    w1 = profile[0, 2]
    t = result["time"]
    assert np.all(np.isfinite(result["torque"]))
    assert result["torque"][t < 0.2].max() < 50.0 < result["torque"].max()
    locked = t > 0.62
    assert np.all(np.abs(result["omega_out"][locked] - w1) < 0.05 * w1)  # the shaft follows
    assert result["torque"][locked].min() < 0.0 < result["torque"][locked].max()  # chatter


def test_validator_reports_a_wrong_connector_and_a_schema_violation(ssp_path, tmp_path):
    renamed = rewritten(ssp_path, tmp_path / "renamed.ssp", "SystemStructure.ssd",
                        'name="omega_out_ext"', 'name="omega_ext"')
    problems = ssp_package.validate_ssp(renamed)
    assert any("clutch.omega_ext: no such variable" in p for p in problems), problems
    assert any("no connector ('clutch', 'omega_out_ext')" in p for p in problems), problems
    bad_kind = rewritten(ssp_path, tmp_path / "kind.ssp", "SystemStructure.ssd",
                         'name="angle" kind="output"', 'name="angle" kind="sideways"')
    assert any("SSP 1.0 SystemStructureDescription.xsd" in p
               for p in ssp_package.validate_ssp(bad_kind))
    bad_unit = rewritten(ssp_path, tmp_path / "unit.ssp", "resources/paper_calibrated.ssv",
                         r'(name="drivetrain\.T_r"[^>]*>\s*<ssv:Real value="[^"]*" unit=)"N\*m"',
                         r'\1"N"')
    assert any("drivetrain.T_r: unit N but the FMU's is N*m" in p
               for p in ssp_package.validate_ssp(bad_unit))
