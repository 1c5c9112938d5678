"""The SSP 1.0 description of the coupled system: pressure profile, clutch, compliant driveline.

    python -m wetclutch_core.cosim.ssp_package generate [--dir ssp]  # write ssp/ from TOML
    python -m wetclutch_core.cosim.ssp_package check [--dir ssp]     # exit 1 if stale
    python -m wetclutch_core.cosim.ssp_package validate FILE.ssp     # exit = problems

Sources (``ssp/``, generated here, committed):

- ``SystemStructure.ssd``: system ``WetClutchDrivetrain`` with the components ``pressure``
  (``resources/pressure_profile.fmu``, the paper's control-pressure trapezoid), ``clutch``
  (``resources/wetclutch.fmu``, its own output shaft = the hub) and ``drivetrain``
  (``resources/drivetrain_inertia.fmu``: compliant shaft + load, wetclutch_core.cosim.driveline);
  the connections ``pressure.p_control -> clutch.p_control``, ``clutch.omega_out ->
  drivetrain.omega_hub``, the clutch's hub model (``torque``, ``hub_damping``, ``hub_inertia``,
  ``slip``, ``hub_time``, ``load_torque_held`` -> ``drivetrain.hub_*``) and
  ``drivetrain.torque_coupling -> clutch.T_load`` (the load torque solving the linearly
  implicit interface equation: stable at any step of a plain master, docs/COSIMULATION.md,
  "Coupling"); one ParameterBinding on each
  component to ``resources/<default set>/<component>.ssv``; the DefaultExperiment of the paper's
  scenario with libcosim's FixedStepAlgorithm annotation (1 ms); an annotation for this project's
  master (coupling method, step, the implicit method's tear variable ``clutch.T_load``).
- ``<set>/<component>.ssv`` for every TOML in ``wetclutch_core/parameter_sets``, names without
  the component prefix; ``<set>.ssv`` the same values with ``component.`` prefixes (not bound;
  the form ``fmpy.ssp.simulation.simulate_ssp(parameter_set=...)`` takes).
- ``inputs/paper_scenario.csv``: the paper's scenario (``scenarios.nominal_scenario``: at the
  default set's operating point) as an input table of the clutch FMU, a column per input of
  ``interface.INPUTS`` (``fmpy simulate --input-file``, the FMU's reference result).

What the common masters' SSP readers need, and this layout gives (docs/COSIMULATION.md):
libcosim (``ssp_parser.cpp``) and ecos (``ssp.cpp``) accept only connections with both ends on
components and read ParameterBindings only on components; both abort on an ``ssv:Enumeration``
value and neither exposes an FMI Enumeration variable, so the FMU declares ``friction_law`` an
Integer code and the sets write it as ``ssv:Integer``; libcosim reads the step from
``osp:FixedStepAlgorithm``.  No system inputs: the profile is a component, so every master
drives the clutch with the same pressure.

The packed ``dist/WetClutchDrivetrain.ssp`` (``build_fmu.py``) holds the ssd, the three FMUs and
the ``.ssv`` files.  :func:`validate_ssp` checks it against the SSP 1.0 schemas shipped with
fmpy, reads it back with ``fmpy.ssp.ssd.read_ssd`` and checks every connector, connection and
parameter against the FMUs' model descriptions.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from wetclutch_core import interface, units
from wetclutch_core.interface import INPUTS, SHAFT_MODES, ShaftMode, nominal_fields
from wetclutch_core.parameters import (
    FRICTION_LAWS,
    PARAMETER_SET_DIR,
    ClutchParameters,
    code_list,
    fields_info,
    load_parameters,
)
from wetclutch_core.scenarios import PAPER_T_END, nominal_scenario

NS = {
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
#: Namespace of this project's master configuration inside an ssc:Annotation.
COSIM_NS = "urn:wetclutch:cosimulation:1"
COSIM_ANNOTATION_TYPE = "org.wetclutch.cosimulation"

SYSTEM_NAME = "WetClutchDrivetrain"
PRESSURE, CLUTCH, DRIVETRAIN = "pressure", "clutch", "drivetrain"
#: Components in Gauss-Seidel order, with their FMU file names.
COMPONENT_FMUS = {PRESSURE: "pressure_profile.fmu", CLUTCH: "wetclutch.fmu",
                  DRIVETRAIN: "drivetrain_inertia.fmu"}
CLUTCH_FMU = COMPONENT_FMUS[CLUTCH]
SSP_FILE = f"{SYSTEM_NAME}.ssp"
SSD_FILE = "SystemStructure.ssd"
#: The paper scenario as an input table of the clutch FMU (relative to ssp/).
SCENARIO_INPUT_FILE = "inputs/paper_scenario.csv"
#: libcosim's annotation namespace (OSPAnnotations.xsd) for its default algorithm and step.
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
#: OMSimulator's annotation (type ``org.openmodelica``, its namespace with the prefix ``oms``:
#: its importer matches the prefixed names) carrying the system type: its SSP importer reads
#: the type only from the *first* ssc:Annotation of the System (OMSimulator Model.cpp,
#: getSystemType), so it comes first; ``oms-ma`` is its fixed-step master.
OMS_ANNOTATION_TYPE = "org.openmodelica"
OMS_NS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
OMS_FIXED_STEP_MASTER = "oms-ma"


def _repo_ssp_dir() -> Path:
    """The checkout's ssp/ folder: beside the package in a source tree (editable install),
    else ./ssp (a non-editable install has no sources of its own to regenerate)."""
    beside = Path(__file__).resolve().parents[2] / "ssp"
    return beside if beside.is_dir() else Path.cwd() / "ssp"


REPO_SSP_DIR = _repo_ssp_dir()
#: The master's defaults written into the ssd annotation (docs/COSIMULATION.md says why).
DEFAULT_METHOD = "gauss-seidel"
DEFAULT_STEP_S = 1e-3
STOP_TIME_S = PAPER_T_END  # MODEL.md 8: long enough for the plates to settle
#: The implicit method's tear input (its source is drivetrain.torque_mean).
TEAR_VARIABLE = f"{CLUTCH}.T_load"

#: Start values of clutch inputs taken from the parameter set (the operating point), from the
#: interface table.
OPERATING_POINT_INPUTS = {name: field for name, field in nominal_fields().items()
                          if name in ("omega_in", "T_oil")}
#: The clutch FMU's own parameters in the coupled system (besides the hub inertia of
#: ``driveline.clutch_hub_values``): its shaft is the hub, loaded by T_load.  Bound by every
#: set's clutch.ssv and, for the default set, the start values of the .ssp's clutch FMU
#: (build_fmu.build_system_clutch_fmu).
SYSTEM_CLUTCH_FMU_PARAMETERS = {"shaft_mode": int(ShaftMode.LOAD_TORQUE)}
#: Choice fields, written as their Integer code (the clutch FMU's friction_law is an Integer:
#: libcosim and ecos abort on ssv:Enumeration and cannot set an Enumeration variable).
CODED_FIELDS = {"friction_law": FRICTION_LAWS}


@dataclass(frozen=True)
class Port:
    """A connector: element, name, kind, SI unit."""

    element: str
    name: str
    kind: str
    unit: str


#: The clutch's connectors in the ssd; their causality and unit come from interface.port()
CLUTCH_CONNECTORS = ("p_control", "T_load", "omega_out", "torque", "slip", "U_gd")
#: The interface used by the ssd (checked against the FMUs by validate_ssp).
COMPONENT_PORTS = (
    Port(PRESSURE, "p_control", "output", "Pa"),
    *(Port(CLUTCH, *interface.port(name)) for name in CLUTCH_CONNECTORS),
    # the clutch FMU's coupling outputs (its hub model, docs/COSIMULATION.md "Coupling")
    Port(CLUTCH, "hub_damping", "output", "N*m*s/rad"),
    Port(CLUTCH, "hub_inertia", "output", "kg*m2"),
    Port(CLUTCH, "hub_time", "output", "s"),
    Port(CLUTCH, "load_torque_held", "output", "N*m"),
    # the system's energy account (docs/COSIMULATION.md): not connected, recorded by masters
    # that record connectors only (fmpy.ssp)
    Port(CLUTCH, "W_in", "output", "J"),
    Port(CLUTCH, "energy_dissipated", "output", "J"),
    Port(CLUTCH, "hub_kinetic_energy", "output", "J"),
    # the metrics the clutch reads at its own solver steps (docs/FMU.md, "Metric outputs"):
    # not connected, recorded by masters that record connectors only (fmpy.ssp)
    Port(CLUTCH, "lockup_time", "output", "s"),
    Port(CLUTCH, "peak_torque", "output", "N*m"),
    Port(CLUTCH, "lockup_overshoot", "output", "N*m"),
    Port(DRIVETRAIN, "omega_hub", "input", "rad/s"),
    Port(DRIVETRAIN, "hub_torque", "input", "N*m"),
    Port(DRIVETRAIN, "hub_damping", "input", "N*m*s/rad"),
    Port(DRIVETRAIN, "hub_inertia", "input", "kg*m2"),
    Port(DRIVETRAIN, "hub_slip", "input", "rad/s"),
    Port(DRIVETRAIN, "hub_time", "input", "s"),
    Port(DRIVETRAIN, "hub_load_torque", "input", "N*m"),
    Port(DRIVETRAIN, "torque", "output", "N*m"),
    Port(DRIVETRAIN, "torque_mean", "output", "N*m"),
    Port(DRIVETRAIN, "torque_coupling", "output", "N*m"),
    Port(DRIVETRAIN, "omega", "output", "rad/s"),
    Port(DRIVETRAIN, "angle", "output", "rad"),
    Port(DRIVETRAIN, "W_res", "output", "J"),
    Port(DRIVETRAIN, "W_damp", "output", "J"),
    Port(DRIVETRAIN, "kinetic_energy", "output", "J"),
    Port(DRIVETRAIN, "spring_energy", "output", "J"),
)
#: (start element, start connector, end element, end connector): components only.
CONNECTIONS = (
    (PRESSURE, "p_control", CLUTCH, "p_control"),
    (CLUTCH, "omega_out", DRIVETRAIN, "omega_hub"),
    # the hub model (docs/COSIMULATION.md, "Coupling"): stable at any step of a plain master
    (CLUTCH, "torque", DRIVETRAIN, "hub_torque"),
    (CLUTCH, "hub_damping", DRIVETRAIN, "hub_damping"),
    (CLUTCH, "hub_inertia", DRIVETRAIN, "hub_inertia"),
    (CLUTCH, "slip", DRIVETRAIN, "hub_slip"),
    (CLUTCH, "hub_time", DRIVETRAIN, "hub_time"),
    (CLUTCH, "load_torque_held", DRIVETRAIN, "hub_load_torque"),
    (DRIVETRAIN, "torque_coupling", CLUTCH, "T_load"),
)

class SspError(ValueError):
    """An SSP file or source that cannot be used (the message says what and where)."""


def base_unit_exponents(unit: str) -> dict[str, int]:
    """SI base-unit exponents of a unit string (:func:`wetclutch_core.units.base_unit_exponents`);
    an unreadable unit is an :class:`SspError`."""
    try:
        return units.base_unit_exponents(unit)
    except units.UnitError as exc:
        raise SspError(str(exc)) from None


def _fmt(value: float) -> str:
    return repr(float(value))


def _units_element(etree, parent_tag: str, units: Iterable[str]):
    element = etree.Element(parent_tag)
    for name in sorted(set(units)):
        unit = etree.SubElement(element, f"{{{NS['ssc']}}}Unit", name=name)
        etree.SubElement(unit, f"{{{NS['ssc']}}}BaseUnit",
                         {k: str(v) for k, v in base_unit_exponents(name).items()})
    return element


def _tool() -> str:
    from wetclutch_core import __version__

    return f"wetclutch_core.cosim.ssp_package (wetclutch {__version__})"


# ---------------------------------------------------------------------------------------------
# Parameter values (.ssv)
# ---------------------------------------------------------------------------------------------
Entry = tuple[str, str, object, str, str]  # (name, SSP type, value, unit, description)


def component_parameters(params: ClutchParameters) -> dict[str, list[Entry]]:
    """Component -> (name, SSP type, value, unit, description) of every parameter it gets.

    The clutch gets every ClutchParameters field (the friction law as its Integer code), with
    its shaft replaced by the hub
    (:func:`~wetclutch_core.cosim.driveline.clutch_hub_values`, ``shaft_mode`` = the code of
    the kernel's LOAD_TORQUE shaft mode) and the operating point as start values of its
    inputs; the drivetrain the shaft and load of
    :func:`~wetclutch_core.cosim.driveline.drivetrain_values`; the profile p_max of the set.
    """
    from wetclutch_core.cosim.driveline import (
        DRIVETRAIN_FIELDS,
        clutch_hub_values,
        drivetrain_values,
        paper_profile,
    )

    hub = clutch_hub_values()
    clutch: list[Entry] = []
    for f in fields_info():
        md = f.metadata
        value = getattr(params, f.name)
        text = f"{md['description']} [{md['source']}]"
        if f.name in CODED_FIELDS:
            codes = CODED_FIELDS[f.name]
            clutch.append((f.name, "Integer", codes[value], "",
                           f"{text} (code: {code_list(codes)}; {value})"))
            continue
        if md.get("integer"):
            clutch.append((f.name, "Integer", int(value), "", text))
        elif f.name in hub:
            clutch.append((f.name, "Real", float(hub[f.name]), md["unit"],
                           f"{text}; coupled: the clutch's shaft is the hub only "
                           "(wetclutch_core.cosim.driveline)"))
        else:
            clutch.append((f.name, "Real", float(value), md["unit"], text))
    units = {f.name: f.metadata.get("unit", "") for f in fields_info()}
    for inp, field in OPERATING_POINT_INPUTS.items():
        clutch.append((inp, "Real", float(getattr(params, field)), units[field],
                       f"start value of the input {inp}: the set's {field} (operating point)"))
    clutch.append(("shaft_mode", "Integer", SYSTEM_CLUTCH_FMU_PARAMETERS["shaft_mode"], "",
                   "the own output shaft is the hub, loaded by T_load from the drivetrain "
                   f"(code: {code_list(SHAFT_MODES)}; load_torque)"))
    drivetrain = [(name, "Real", value, DRIVETRAIN_FIELDS[name].unit,
                   DRIVETRAIN_FIELDS[name].description)
                  for name, value in drivetrain_values(params).items()]
    profile = dict(paper_profile(), p_max=float(params.p_max_nominal))
    pressure = [(name, "Real", value, "Pa" if name == "p_max" else "s",
                 f"pressure profile {name} (MODEL.md 8)") for name, value in profile.items()]
    return {PRESSURE: pressure, CLUTCH: clutch, DRIVETRAIN: drivetrain}


def parameter_set_xml(name: str, entries: list[Entry], description: str) -> bytes:
    """The .ssv document of one parameter set (SSP 1.0 SystemStructureParameterValues)."""
    from lxml import etree

    ssv = NS["ssv"]
    root = etree.Element(f"{{{ssv}}}ParameterSet", nsmap={"ssv": ssv, "ssc": NS["ssc"]},
                         version="1.0", name=name, description=description,
                         generationTool=_tool())
    parameters = etree.SubElement(root, f"{{{ssv}}}Parameters")
    used_units = []
    for pname, kind, value, unit, text in entries:
        p = etree.SubElement(parameters, f"{{{ssv}}}Parameter", name=pname, description=text)
        if kind == "Real":
            attrs = {"value": _fmt(value)}
            if unit:
                attrs["unit"] = unit
                used_units.append(unit)
            etree.SubElement(p, f"{{{ssv}}}Real", attrs)
        elif kind == "Integer":
            etree.SubElement(p, f"{{{ssv}}}Integer", value=str(value))
        else:
            etree.SubElement(p, f"{{{ssv}}}Boolean", value="true" if value else "false")
    root.append(_units_element(etree, f"{{{ssv}}}Units", used_units))
    etree.indent(root, space="  ")
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def binding_source(parameter_set: str, component: str) -> str:
    """Package member of a component's parameter set."""
    return f"resources/{parameter_set}/{component}.ssv"


# ---------------------------------------------------------------------------------------------
# System structure (.ssd)
# ---------------------------------------------------------------------------------------------
def system_structure_xml(parameter_set: str, stop_time: float = STOP_TIME_S,
                         method: str = DEFAULT_METHOD, step: float = DEFAULT_STEP_S) -> bytes:
    """The SystemStructure.ssd document (SSP 1.0), each component bound to its
    ``resources/<parameter_set>/<component>.ssv``."""
    from lxml import etree

    ssd, ssc = NS["ssd"], NS["ssc"]
    root = etree.Element(f"{{{ssd}}}SystemStructureDescription",
                         nsmap={"ssd": ssd, "ssc": ssc, "ssv": NS["ssv"], "osp": OSP_NS,
                                "oms": OMS_NS},
                         version="1.0", name=SYSTEM_NAME, generationTool=_tool(),
                         description="wet multi-disc clutch FMU driving a compliant driveline "
                                     "FMU (Li et al., Appl. Sci. 2024, 14, 7751)")
    system = etree.SubElement(root, f"{{{ssd}}}System", name=SYSTEM_NAME,
                              description="the pressure profile drives the clutch; the clutch "
                                          "hub drives the shaft, whose torque loads the hub")
    elements = etree.SubElement(system, f"{{{ssd}}}Elements")
    texts = {PRESSURE: "control-pressure profile (MODEL.md 8)",
             CLUTCH: "wet clutch; its own output shaft is the hub",
             DRIVETRAIN: "compliant shaft and load inertia"}
    for name, fmu in COMPONENT_FMUS.items():
        comp = etree.SubElement(elements, f"{{{ssd}}}Component", name=name,
                                type="application/x-fmu-sharedlibrary",
                                source=f"resources/{fmu}", description=texts[name])
        box = etree.SubElement(comp, f"{{{ssd}}}Connectors")
        for port in (p for p in COMPONENT_PORTS if p.element == name):
            c = etree.SubElement(box, f"{{{ssd}}}Connector", name=port.name, kind=port.kind)
            etree.SubElement(c, f"{{{ssc}}}Real", unit=port.unit)
        bindings = etree.SubElement(comp, f"{{{ssd}}}ParameterBindings")
        etree.SubElement(bindings, f"{{{ssd}}}ParameterBinding",
                         source=binding_source(parameter_set, name),
                         description=f"parameter set {parameter_set}")
    links = etree.SubElement(system, f"{{{ssd}}}Connections")
    for start_el, start_c, end_el, end_c in CONNECTIONS:
        etree.SubElement(links, f"{{{ssd}}}Connection", startElement=start_el,
                         startConnector=start_c, endElement=end_el, endConnector=end_c)
    notes = etree.SubElement(system, f"{{{ssd}}}Annotations")
    oms = etree.SubElement(notes, f"{{{ssc}}}Annotation", type=OMS_ANNOTATION_TYPE)
    info = etree.SubElement(etree.SubElement(oms, f"{{{OMS_NS}}}Annotations"),
                            f"{{{OMS_NS}}}SimulationInformation")
    etree.SubElement(info, f"{{{OMS_NS}}}FixedStepMaster", description=OMS_FIXED_STEP_MASTER,
                     stepSize=_fmt(step), absoluteTolerance="0.0001",
                     relativeTolerance="0.0001")
    note = etree.SubElement(notes, f"{{{ssc}}}Annotation", type=COSIM_ANNOTATION_TYPE)
    etree.SubElement(note, f"{{{COSIM_NS}}}CoSimulation", nsmap={"wc": COSIM_NS},
                     method=method, stepSize=_fmt(step), tearVariable=TEAR_VARIABLE)
    root.append(_units_element(etree, f"{{{ssd}}}Units", [p.unit for p in COMPONENT_PORTS]))
    experiment = etree.SubElement(root, f"{{{ssd}}}DefaultExperiment", startTime="0.0",
                                  stopTime=_fmt(stop_time))
    osp_notes = etree.SubElement(experiment, f"{{{ssd}}}Annotations")
    osp_note = etree.SubElement(osp_notes, f"{{{ssc}}}Annotation",
                                type="com.opensimulationplatform")
    # libcosim walks every child of osp:Algorithm as an algorithm: no attribute on it (the
    # namespace is declared on the root)
    algorithm = etree.SubElement(osp_note, f"{{{OSP_NS}}}Algorithm")
    etree.SubElement(algorithm, f"{{{OSP_NS}}}FixedStepAlgorithm", baseStepSize=_fmt(step))
    etree.indent(root, space="  ")
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def parameter_set_names() -> list[str]:
    """The shipped TOML parameter sets the SSP carries (one .ssv per component each): all of
    them (their friction laws as Integer codes, :data:`CODED_FIELDS`)."""
    return sorted(path.stem for path in PARAMETER_SET_DIR.glob("*.toml"))


def default_parameter_set() -> str:
    """Name of the set ``load_parameters()`` uses: the one the ssd binds."""
    from wetclutch_core.parameters import default_parameter_set_name

    return default_parameter_set_name()


def scenario_input_table(params: ClutchParameters) -> bytes:
    """The paper's scenario (MODEL.md 8) at the set's nominal operating point as a CSV input
    table of the clutch FMU: ``time`` and one column per input of ``interface.INPUTS`` (SI), a
    row at every breakpoint of the pressure schedule and at the stop time (fmpy interpolates
    linearly between rows); inputs the scenario does not set keep their start value."""
    scenario = nominal_scenario(params)
    times = sorted({float(t) for t in scenario.pressure_times if t < scenario.t_end}
                   | {scenario.t_end})
    held = {"omega_in": scenario.omega_in, "T_oil": scenario.T_oil}
    lines = [",".join(["time", *(v.name for v in INPUTS)])]
    for t in times:
        row = {v.name: held.get(v.name, v.nominal(params)) for v in INPUTS}
        row["p_control"] = float(scenario.pressure(t))
        lines.append(",".join(_fmt(x) for x in (t, *row.values())))
    return ("\n".join(lines) + "\n").encode("utf-8")


def source_documents() -> dict[str, bytes]:
    """Path (relative to ssp/) -> content of every generated SSP source."""
    docs = {SSD_FILE: system_structure_xml(default_parameter_set()),
            SCENARIO_INPUT_FILE: scenario_input_table(load_parameters())}
    for name in parameter_set_names():
        per_component = component_parameters(load_parameters(name))
        origin = f"wetclutch_core/parameter_sets/{name}.toml (generated, do not edit)"
        for component, entries in per_component.items():
            docs[f"{name}/{component}.ssv"] = parameter_set_xml(
                name, entries, f"{component} of parameter set {name}: {origin}")
        prefixed = [(f"{component}.{n}", *rest) for component, entries in per_component.items()
                    for n, *rest in entries]
        docs[f"{name}.ssv"] = parameter_set_xml(
            name, prefixed, f"parameter set {name}, every component (fmpy.ssp form): {origin}")
    return docs


def generate_sources(ssp_dir: Path = REPO_SSP_DIR) -> list[Path]:
    """Write the ssd, the .ssv files and the input table into ``ssp_dir`` (atomically each)."""
    from wetclutch_core.io import write_text_atomic

    docs = source_documents()
    written = []
    for name, data in docs.items():
        path = Path(ssp_dir) / name
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(path, data.decode("utf-8"))
        written.append(path)
    for name in orphan_sources(ssp_dir, docs):  # a set the package no longer carries
        path = Path(ssp_dir) / name
        path.unlink()
        if path.parent != Path(ssp_dir) and not any(path.parent.iterdir()):
            path.parent.rmdir()
    return written


def orphan_sources(ssp_dir: Path, docs: dict[str, bytes] | None = None) -> list[str]:
    """Parameter-set files (``*.ssv``, ``<set>/*.ssv``) in ``ssp_dir`` that a generation no
    longer writes: left over from a set that was removed or renamed
    (:func:`parameter_set_names`)."""
    docs = source_documents() if docs is None else docs
    root = Path(ssp_dir)
    found = sorted(root.glob("*.ssv")) + sorted(root.glob("*/*.ssv"))
    return [p.relative_to(root).as_posix() for p in found
            if p.relative_to(root).as_posix() not in docs]


def stale_sources(ssp_dir: Path = REPO_SSP_DIR) -> list[str]:
    """Names of the generated sources in ``ssp_dir`` that differ from a fresh generation, and
    the orphans a generation would delete."""
    docs = source_documents()
    stale = []
    for name, data in docs.items():
        path = Path(ssp_dir) / name
        if not path.is_file() or path.read_bytes() != data:
            stale.append(name)
    return stale + orphan_sources(ssp_dir, docs)


# ---------------------------------------------------------------------------------------------
# Packing and validation
# ---------------------------------------------------------------------------------------------
def pack_ssp(out_path: Path, fmus: dict[str, Path]) -> Path:
    """Write the .ssp (zip, mode 0644): the ssd, the FMUs of :data:`COMPONENT_FMUS` (``fmus``:
    component -> built file), every .ssv (atomically).

    The ssd and .ssv are generated from the TOML sets at packing time, so the package always
    carries the current parameter values (the committed ssp/ copies are checked by the tests).
    """
    out_path = Path(out_path)
    missing = [c for c in COMPONENT_FMUS if c not in fmus or not Path(fmus[c]).is_file()]
    if missing:
        raise SspError(f"cannot pack {out_path.name}: no built FMU for {', '.join(missing)} "
                       "(build the FMUs first: python build_fmu.py)")
    out_path.parent.mkdir(parents=True, exist_ok=True)
    docs = source_documents()
    with tempfile.NamedTemporaryFile(dir=out_path.parent, suffix=".ssp.tmp",
                                     delete=False) as tmp:
        tmp_path = Path(tmp.name)
    try:
        with zipfile.ZipFile(tmp_path, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr(SSD_FILE, docs.pop(SSD_FILE))
            for component, fmu in COMPONENT_FMUS.items():
                # stored: an FMU is a zip already (deflating it again gains nothing)
                zf.write(fmus[component], f"resources/{fmu}", compress_type=zipfile.ZIP_STORED)
            for name, data in docs.items():
                zf.writestr(f"resources/{name}", data)
        tmp_path.chmod(0o644)  # NamedTemporaryFile creates 0600
        tmp_path.replace(out_path)
    finally:
        tmp_path.unlink(missing_ok=True)
    return out_path


def _schema(name: str):
    import fmpy
    from lxml import etree

    return etree.XMLSchema(etree.parse(str(Path(fmpy.__file__).parent / "ssp" / "schema" / name)))


def schema_problems(xml: bytes, schema_file: str, label: str) -> list[str]:
    """Problems of one document against an SSP 1.0 schema shipped with fmpy."""
    from lxml import etree

    schema = _schema(schema_file)
    if schema.validate(etree.fromstring(xml)):
        return []
    return [f"{label} line {e.line}: {e.message} (SSP 1.0 {schema_file})"
            for e in schema.error_log]


def _fmu_variables(zf: zipfile.ZipFile, member: str) -> dict:
    """name -> fmpy ScalarVariable of an FMU inside the package."""
    from fmpy import read_model_description

    with tempfile.TemporaryDirectory(prefix="wetclutch_ssp_") as tmp:
        path = Path(tmp) / Path(member).name
        path.write_bytes(zf.read(member))
        md = read_model_description(str(path), validate=False)
    return {v.name: v for v in md.modelVariables}


def validate_ssp(path: Path) -> list[str]:
    """Every problem of a packed .ssp: schemas, fmpy read-back, interface against the FMUs."""
    path = Path(path)
    problems: list[str] = []
    try:
        zf = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as exc:
        return [f"{path}: not a zip file ({exc})"]
    with zf:
        names = set(zf.namelist())
        if SSD_FILE not in names:
            return [f"{path}: no {SSD_FILE} at the top level (SSP 1.0 sec. 4)"]
        problems += schema_problems(zf.read(SSD_FILE), "SystemStructureDescription.xsd",
                                    SSD_FILE)
        for name in sorted(n for n in names if n.endswith(".ssv")):
            problems += schema_problems(zf.read(name), "SystemStructureParameterValues.xsd",
                                        name)
        if problems:
            return problems
        from fmpy.ssp.ssd import read_ssd

        try:
            ssd = read_ssd(str(path))
        except Exception as exc:  # fmpy raises plain Exception on schema problems
            return [f"fmpy.ssp.read_ssd: {exc}"]
        variables = {}
        for comp in ssd.system.elements:
            if comp.source not in names:
                problems.append(f"component {comp.name}: source {comp.source} not in the "
                                "package")
                continue
            variables[comp.name] = _fmu_variables(zf, comp.source)
            for conn in comp.connectors:
                var = variables[comp.name].get(conn.name)
                if var is None:
                    problems.append(f"connector {comp.name}.{conn.name}: no such variable in "
                                    f"{comp.source}")
                elif var.causality != conn.kind:
                    problems.append(f"connector {comp.name}.{conn.name}: kind {conn.kind} but "
                                    f"the FMU variable's causality is {var.causality}")
        problems += _unit_problems(zf.read(SSD_FILE), variables)
        problems += _connection_problems(ssd)
        problems += _master_problems(ssd)
        for comp in ssd.system.elements:
            for binding in comp.parameterBindings:
                if binding.source and binding.source not in names:
                    problems.append(f"component {comp.name}: binding {binding.source} not in "
                                    "the package")
                for pset in binding.parameterValues:
                    problems += _parameter_problems(pset, variables, binding.source, comp.name)
                    problems += _start_value_problems(pset, variables, binding.source,
                                                      comp.name)
        for name in sorted(n for n in names if n.endswith(".ssv") and n.count("/") == 1):
            from fmpy.ssp.ssd import read_ssv

            problems += _parameter_problems(read_ssv(str(path), resource=name), variables, name)
    return problems


def _master_problems(ssd) -> list[str]:
    """What libcosim and ecos refuse (docs/COSIMULATION.md): a connection with an end on the
    system, a ParameterBinding on the system."""
    problems = []
    for c in ssd.system.connections:
        if not (c.startElement and c.endElement):
            problems.append(f"connection {c.startElement or ''}.{c.startConnector} -> "
                            f"{c.endElement or ''}.{c.endConnector}: libcosim and ecos need "
                            "both ends on components")
    if ssd.system.parameterBindings:
        problems.append("system-level ParameterBindings: libcosim and ecos read bindings only "
                        "on components")
    return problems


def _unit_problems(ssd_xml: bytes, variables: dict) -> list[str]:
    from lxml import etree

    root = etree.fromstring(ssd_xml)
    problems = []
    for comp in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS):
        for conn in comp.iterfind("ssd:Connectors/ssd:Connector", NS):
            real = conn.find("ssc:Real", NS)
            var = variables.get(comp.get("name"), {}).get(conn.get("name"))
            if real is not None and var is not None and real.get("unit") != var.unit:
                problems.append(f"connector {comp.get('name')}.{conn.get('name')}: unit "
                                f"{real.get('unit')} but the FMU's is {var.unit}")
    return problems


def _connection_problems(ssd) -> list[str]:
    ports = {("", c.name): c.kind for c in ssd.system.connectors}
    for comp in ssd.system.elements:
        ports.update({(comp.name, c.name): c.kind for c in comp.connectors})
    problems, fed = [], set()
    for c in ssd.system.connections:
        start, end = (c.startElement or "", c.startConnector), (c.endElement or "", c.endConnector)
        for end_point in (start, end):
            if end_point not in ports:
                problems.append(f"connection {start} -> {end}: no connector {end_point}")
        if start in ports and end in ports:
            ok_start = ports[start] == ("input" if start[0] == "" else "output")
            ok_end = ports[end] == ("output" if end[0] == "" else "input")
            if not (ok_start and ok_end):
                problems.append(f"connection {start} -> {end}: must go from an output (or a "
                                "system input) to an input (or a system output)")
            if end in fed:
                problems.append(f"connector {end} is fed by more than one connection")
            fed.add(end)
    for point, kind in ports.items():
        needs = kind == "input" and point[0]
        if needs and point not in fed:
            problems.append(f"connector {'.'.join(p for p in point if p)} is not connected "
                            "(fmpy.ssp needs every input connected)")
    return problems


def _same_value(kind: str, bound: str, start) -> bool:
    """An .ssv value text equals an FMU start value (None: no start)."""
    if start is None:
        return False
    if kind == "Real":
        return float(bound) == float(start)
    if kind == "Integer":
        return int(bound) == int(start)
    if kind == "Boolean":
        return (str(bound).lower() in ("true", "1")) == (str(start).lower() in ("true", "1"))
    return str(bound) == str(start)


def _start_value_problems(pset, variables: dict, source: str, component: str) -> list[str]:
    """Values the ssd binds that differ from the component FMU's start values: a master that
    applies no binding (ecos ``init()`` without a set, ``fmpy.ssp.simulate_ssp`` without
    ``parameter_set``) would run another system than the one designed."""
    problems = []
    for p in pset.parameters:
        var = variables.get(component, {}).get(p.name)
        if var is not None and not _same_value(p.type, p.value, var.start):
            problems.append(f"{source}: {p.name} = {p.value} but {component}'s FMU starts at "
                            f"{var.start}: a master that applies no binding runs another "
                            "system (build the .ssp with build_fmu.py)")
    return problems


def _parameter_problems(pset, variables: dict, source: str,
                        component: str | None = None) -> list[str]:
    """Problems of a parameter set; names are ``component.variable`` unless ``component``."""
    problems = []
    for p in pset.parameters:
        comp, var_name = (component, p.name) if component else p.name.partition(".")[::2]
        var = variables.get(comp, {}).get(var_name)
        where = f"{source}: {p.name}"
        if var is None:
            problems.append(f"{where}: no such FMU variable")
            continue
        if var.causality not in ("parameter", "input") or var.variability == "constant":
            problems.append(f"{where}: causality {var.causality} cannot be parameterized")
        if p.type == "Enumeration":
            problems.append(f"{where}: ssv:Enumeration aborts libcosim and ecos")
        elif p.type != var.type:
            problems.append(f"{where}: type {p.type} but the FMU variable is {var.type}")
        if p.type == "Real":
            if (p.unit or None) != (var.unit or None):
                problems.append(f"{where}: unit {p.unit} but the FMU's is {var.unit}")
            value = float(p.value)
            if not math.isfinite(value):
                problems.append(f"{where}: value {p.value} is not finite")
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m wetclutch_core.cosim.ssp_package",
                                     description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="action", required=True)
    for action in ("generate", "check"):
        p = sub.add_parser(action)
        p.add_argument("--dir", type=Path, default=REPO_SSP_DIR, help="SSP source folder")
    p = sub.add_parser("validate")
    p.add_argument("ssp", type=Path)
    args = parser.parse_args(argv)
    if args.action == "generate":
        for path in generate_sources(args.dir):
            print(path)
        return 0
    if args.action == "check":
        stale = stale_sources(args.dir)
        for name in stale:
            print(f"{args.dir / name} is stale: run python -m wetclutch_core.cosim.ssp_package "
                  "generate")
        return 1 if stale else 0
    problems = validate_ssp(args.ssp)
    for problem in problems:
        print(problem)
    print(f"{args.ssp}: {'valid' if not problems else f'{len(problems)} problem(s)'}")
    return min(len(problems), 125)


if __name__ == "__main__":
    sys.exit(main())
