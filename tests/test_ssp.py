"""The SSP 1.0 package WetClutchDrivetrain.ssp: generated from the parameter sets, valid against
the SSP schemas, loaded and run with its parameter bindings by the third-party masters libcosim
(libcosimpy), ecos (ecospy) and fmpy.ssp at 1 ms (engage and hold, as the monolithic clutch
FMU), broken packages reported.  The FMUs and the .ssp are built once per session.
"""

from __future__ import annotations

import re
import stat
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from wetclutch_core.cosim import masters, ssp_package  # noqa: E402
from wetclutch_core.cosim.compare import master_metrics  # noqa: E402
from wetclutch_core.cosim.coupling import run_monolithic  # noqa: E402
from wetclutch_core.cosim.system import read_system  # noqa: E402
from wetclutch_core.interface import ShaftMode  # noqa: E402
from wetclutch_core.parameters import FRICTION_LAWS, load_parameters  # noqa: E402

fmpy = pytest.importorskip("fmpy")
from fmpy.ssp.ssd import read_ssd, read_ssv  # noqa: E402

#: Parameter values every master must have applied (bound by the .ssv; the FMU's own start
#: value of the hub's inertia is the whole shaft's, I_f = 0.3 in wetclutch.fmu).
BOUND = {"clutch.I_f": 0.1, "drivetrain.k_shaft": 5e3}
#: the set the system structure binds (the default set of every command)
BOUND_SET = ssp_package.default_parameter_set()
COMPONENT_FILES = tuple(ssp_package.COMPONENT_FMUS.values())


@pytest.fixture(scope="session")
def ssp_path(cosim_dist) -> Path:
    return cosim_dist["WetClutchDrivetrain.ssp"]


@pytest.fixture(scope="session")
def monolithic(ssp_path):
    """The monolithic clutch FMU's run at 1 ms and its report (engagement, locked window)."""
    from wetclutch_core.cosim.compare import compare

    with read_system(ssp_path) as system:
        mono = run_monolithic(system, 1e-3)
        yield system, mono, compare(mono, mono, system)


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
        clutch = {p.name: p for p in read_ssv(str(ROOT / "ssp" / name / "clutch.ssv")).parameters}
        shaft = {p.name: p for p in read_ssv(str(ROOT / "ssp" / name / "drivetrain.ssv"))
                 .parameters}
        assert float(clutch["k_s"].value) == params.k_s and clutch["k_s"].unit == "N/m"
        # an Integer code: libcosim and ecos abort on ssv:Enumeration
        assert clutch["friction_law"].type == "Integer"
        assert int(clutch["friction_law"].value) == FRICTION_LAWS[params.friction_law]
        assert float(clutch["I_f"].value) + float(shaft["I_load"].value) == \
            pytest.approx(params.I_f)
        assert float(shaft["T_r"].value) == params.T_r
        assert clutch["shaft_mode"].type == "Integer"  # the kernel's LOAD_TORQUE
        assert int(clutch["shaft_mode"].value) == int(ShaftMode.LOAD_TORQUE)
        assert float(clutch["omega_in"].value) == params.omega_in_nominal
        prefixed = {p.name for p in read_ssv(str(ROOT / "ssp" / f"{name}.ssv")).parameters}
        assert {"clutch.k_s", "drivetrain.k_shaft", "pressure.p_max"} <= prefixed


def test_unit_strings_resolve_to_the_same_base_units_as_the_fmus(cosim_dist):
    from lxml import etree

    for fmu in COMPONENT_FILES:
        with zipfile.ZipFile(cosim_dist[fmu]) as zf:
            root = etree.fromstring(zf.read("modelDescription.xml"))
        units = root.findall("UnitDefinitions/Unit")
        assert units, fmu
        for unit in units:
            exponents = {k: int(v) for k, v in unit.find("BaseUnit").attrib.items()}
            assert ssp_package.base_unit_exponents(unit.get("name")) == exponents, unit.get("name")
    with pytest.raises(ssp_package.SspError, match="unknown symbol 'furlong'"):
        ssp_package.base_unit_exponents("furlong/s")


def test_package_is_schema_valid_readable_by_fmpy_and_world_readable(ssp_path):
    assert stat.S_IMODE(ssp_path.stat().st_mode) == 0o644
    assert ssp_package.validate_ssp(ssp_path) == []
    system = read_ssd(str(ssp_path)).system  # validates against the SSP 1.0 XSD
    assert [(c.name, c.source) for c in system.elements] == [
        ("pressure", "resources/pressure_profile.fmu"), ("clutch", "resources/wetclutch.fmu"),
        ("drivetrain", "resources/drivetrain_inertia.fmu")]
    assert {(c.startElement, c.startConnector, c.endElement, c.endConnector)
            for c in system.connections} == {
        ("pressure", "p_control", "clutch", "p_control"),
        ("clutch", "omega_out", "drivetrain", "omega_hub"),
        # the hub model and the load torque it gives (docs/COSIMULATION.md, "Coupling")
        ("clutch", "torque", "drivetrain", "hub_torque"),
        ("clutch", "hub_damping", "drivetrain", "hub_damping"),
        ("clutch", "hub_inertia", "drivetrain", "hub_inertia"),
        ("clutch", "slip", "drivetrain", "hub_slip"),
        ("clutch", "hub_time", "drivetrain", "hub_time"),
        ("clutch", "load_torque_held", "drivetrain", "hub_load_torque"),
        ("drivetrain", "torque_coupling", "clutch", "T_load")}
    assert system.parameterBindings == []  # only on components (libcosim, ecos)
    assert [b.source for c in system.elements for b in c.parameterBindings] == [
        f"resources/{BOUND_SET}/{c}.ssv" for c in ("pressure", "clutch", "drivetrain")]


def _check_master(run, monolithic) -> None:
    system, mono, mono_report = monolithic
    result = master_metrics(run, mono, mono_report, system)
    # the energy account and the load at rest (compare.energy_acceptance) are part of a
    # master's acceptance too: the recorded energy terms must close within 1 % of the input
    # work and the load must be at rest after the release
    assert result["acceptance"] == {"engagement_time_within_2pct": True,
                                    "locked_ripple_within_2pct_of_T_r": True,
                                    "energy_account_within_1pct": True,
                                    "load_at_rest": True}, result
    for name, value in BOUND.items():
        assert run.parameters[name] == pytest.approx(value), name
    assert run.times[-1] == pytest.approx(4.0)


@pytest.fixture(scope="session")
def libcosim_run(ssp_path):
    """libcosim's run of the package at 1 ms (it applies the ssd's first binding)."""
    pytest.importorskip("libcosimpy")
    return masters.run_libcosim(ssp_path, 1e-3, 4.0)


def test_libcosim_loads_and_runs_the_package_with_its_bindings(libcosim_run, monolithic):
    _check_master(libcosim_run, monolithic)


def test_the_fmus_in_the_package_start_at_the_bound_values(ssp_path):
    """The package as built is the system as designed: every value the ssd binds is the
    component FMU's start value (the .ssp's clutch is the hub in load-torque mode), so a
    master that applies no binding runs the same system."""
    with zipfile.ZipFile(ssp_path) as zf:
        starts = {}
        for component, fmu in ssp_package.COMPONENT_FMUS.items():
            md_path = ssp_path.parent / f"md_{fmu}"
            md_path.write_bytes(zf.read(f"resources/{fmu}"))
            starts[component] = {v.name: v.start for v in
                                 fmpy.read_model_description(str(md_path)).modelVariables}
    assert float(starts["clutch"]["I_f"]) == BOUND["clutch.I_f"]
    assert int(starts["clutch"]["shaft_mode"]) == int(ShaftMode.LOAD_TORQUE)
    assert float(starts["drivetrain"]["k_shaft"]) == BOUND["drivetrain.k_shaft"]
    assert ssp_package.validate_ssp(ssp_path) == []


def test_a_package_whose_fmus_start_elsewhere_is_reported(ssp_path, tmp_path):
    """validate_ssp catches a bound value that differs from the FMU's start value."""
    edited = rewritten(ssp_path, tmp_path / "edited.ssp",
                       f"resources/{BOUND_SET}/clutch.ssv",
                       r'(name="I_f"[^>]*>\s*<ssv:Real value=")[^"]+', r"\g<1>0.2")
    problems = ssp_package.validate_ssp(edited)
    assert any("I_f = 0.2 but clutch's FMU starts at 0.1" in p for p in problems), problems


def test_masters_with_their_default_arguments_run_the_coupled_system(ssp_path, monolithic,
                                                                     libcosim_run):
    """ecos ``init()`` and ``fmpy.ssp.simulate_ssp`` without ``parameter_set`` apply no
    binding: they run the FMUs' start values, which the package makes the bound set's.  The
    engagement is within 0.5 % of libcosim's (which applies its binding); the rigid clutch (the
    monolithic run: I_f of the whole shaft, shaft_mode own) locks about 1 % later, so the test
    tells the two systems apart (how much later depends on the set: 0.3 % with the default set of
    2026-12-21, so the coupled runs must match libcosim's far closer than that)."""
    masters.load_tbb()
    pytest.importorskip("ecospy")
    system, mono, report = monolithic
    reference = master_metrics(libcosim_run, mono, report, system)["engagement_time_s"]
    rigid = report["monolithic"]["engagement_time_s"]
    assert (rigid - reference) / reference > 0.002
    for run in (masters.run_ecos(ssp_path, 1e-3, 4.0, None),
                masters.run_fmpy_ssp(ssp_path, 1e-3, 4.0, None)):
        t_e = master_metrics(run, mono, report, system)["engagement_time_s"]
        assert abs(t_e - reference) / reference < 0.0005, (run.master, t_e, reference)
        for name, value in BOUND.items():
            assert run.parameters[name] == pytest.approx(value), (run.master, name)


def test_fmpy_simulate_ssp_without_a_parameter_set_equals_the_bound_set(ssp_path):
    """``simulate_ssp`` without ``parameter_set`` gives exactly the run with the bound set
    passed: the FMUs' start values are the system as designed.  Its defaults (10 ms steps,
    stop_time 1 s) run too: the hub-model coupling is stable at every step of a plain master
    (docs/COSIMULATION.md), and they too equal the bound set's run."""
    from fmpy.ssp.simulation import simulate_ssp

    bound_set = read_ssv(str(ssp_path), resource=f"resources/{BOUND_SET}.ssv")
    plain = simulate_ssp(str(ssp_path), stop_time=0.4, step_size=1e-3)
    bound = simulate_ssp(str(ssp_path), stop_time=0.4, step_size=1e-3, parameter_set=bound_set)
    assert plain.dtype.names == bound.dtype.names and plain.size == bound.size == 400
    for name in plain.dtype.names:
        assert plain[name].tolist() == bound[name].tolist(), name
    plain, bound = (simulate_ssp(str(ssp_path), **kwargs)
                    for kwargs in ({}, {"parameter_set": bound_set}))
    assert plain.size == bound.size > 90
    assert np.all(np.isfinite(plain["clutch.torque"]))
    for name in plain.dtype.names:
        assert plain[name].tolist() == bound[name].tolist(), name


def test_ecos_loads_and_runs_the_package_with_its_bindings(ssp_path, monolithic):
    masters.load_tbb()
    pytest.importorskip("ecospy")
    _check_master(masters.run_ecos(ssp_path, 1e-3, 4.0, BOUND_SET), monolithic)


def test_ecos_init_without_a_set_equals_init_with_the_bound_set(ssp_path):
    """ecos applies a binding only when ``init`` names its set; without one the FMUs' start
    values, which are the bound set's: the two runs are identical."""
    masters.load_tbb()
    pytest.importorskip("ecospy")
    plain = masters.run_ecos(ssp_path, 1e-3, 0.5, None)
    bound = masters.run_ecos(ssp_path, 1e-3, 0.5, BOUND_SET)
    for name in masters.RECORDED:
        assert plain[name].tolist() == bound[name].tolist(), name


def test_fmpy_ssp_runs_the_package_with_the_prefixed_parameter_set(ssp_path, monolithic):
    _check_master(masters.run_fmpy_ssp(ssp_path, 1e-3, 4.0, BOUND_SET), monolithic)


def test_validator_reports_what_the_masters_refuse(ssp_path, tmp_path):
    renamed = rewritten(ssp_path, tmp_path / "renamed.ssp", "SystemStructure.ssd",
                        'name="T_load"', 'name="T_loud"')
    problems = ssp_package.validate_ssp(renamed)
    assert any("clutch.T_loud: no such variable" in p for p in problems), problems
    system_end = rewritten(ssp_path, tmp_path / "system.ssp", "SystemStructure.ssd",
                           'startElement="pressure" ', '')
    assert any("libcosim and ecos need both ends on components" in p
               for p in ssp_package.validate_ssp(system_end))
    bad_kind = rewritten(ssp_path, tmp_path / "kind.ssp", "SystemStructure.ssd",
                         'name="angle" kind="output"', 'name="angle" kind="sideways"')
    assert any("SSP 1.0 SystemStructureDescription.xsd" in p
               for p in ssp_package.validate_ssp(bad_kind))
    bad_unit = rewritten(ssp_path, tmp_path / "unit.ssp", f"resources/{BOUND_SET}/"
                         "drivetrain.ssv", r'(name="T_r"[^>]*>\s*<ssv:Real value="[^"]*" '
                         r'unit=)"N\*m"', r'\1"N"')
    assert any("T_r: unit N but the FMU's is N*m" in p for p in ssp_package.validate_ssp(bad_unit))
    enum = rewritten(ssp_path, tmp_path / "enum.ssp", f"resources/{BOUND_SET}/clutch.ssv",
                     r'<ssv:Integer value="8"/>', '<ssv:Enumeration value="8"/>')
    assert any("ssv:Enumeration aborts libcosim and ecos" in p
               for p in ssp_package.validate_ssp(enum))


def test_generation_deletes_the_files_of_a_set_the_package_no_longer_carries(tmp_path):
    ssp_package.generate_sources(tmp_path)
    assert ssp_package.stale_sources(tmp_path) == []
    (tmp_path / "old_set").mkdir()
    (tmp_path / "old_set" / "clutch.ssv").write_text("<old/>", encoding="utf-8")
    (tmp_path / "old_set.ssv").write_text("<old/>", encoding="utf-8")
    assert ssp_package.stale_sources(tmp_path) == ["old_set.ssv", "old_set/clutch.ssv"]
    ssp_package.generate_sources(tmp_path)
    assert ssp_package.stale_sources(tmp_path) == [] and not (tmp_path / "old_set").exists()
