"""The SSP 1.0 description of the coupled system: clutch FMU + drivetrain-inertia FMU.

    python -m wetclutch_core.cosim.ssp_package generate [--dir ssp]  # write ssp/ from TOML
    python -m wetclutch_core.cosim.ssp_package check [--dir ssp]     # exit 1 if stale
    python -m wetclutch_core.cosim.ssp_package validate FILE.ssp     # exit = problems

Sources (``ssp/``, generated here, committed):

- ``SystemStructure.ssd``: system ``WetClutchDrivetrain`` with the components ``clutch``
  (``resources/wetclutch.fmu``) and ``drivetrain`` (``resources/drivetrain_inertia.fmu``), the
  connectors with units, the connections (``clutch.torque -> drivetrain.torque``,
  ``drivetrain.omega -> clutch.omega_out_ext``, the system input ``p_control`` and the system
  outputs), a system-level ParameterBinding to ``resources/<default set>.ssv``, the
  DefaultExperiment of the paper's scenario and an annotation for this project's master
  (coupling method, communication step, input file, the tear variable
  ``clutch.omega_out_ext`` of the implicit coupling and its admissible minimum 0: the clutch
  accepts no negative external speed, the shaft never reverses, MODEL.md 5).
- ``<set>.ssv`` for every TOML in ``wetclutch_core/parameter_sets`` (the paper's Table 1 and the
  calibrated set): every ClutchParameters field as ``clutch.<field>``, the clutch's
  ``external_output_shaft = true``, the operating point as start values of the clutch inputs
  ``omega_in`` and ``T_oil``, and ``drivetrain.I_f``, ``drivetrain.T_r``,
  ``drivetrain.shaft_speed_eps`` from the same fields, so the coupled system is the monolithic
  one.  Values are written with ``repr`` (exact round trip), units as SSP Unit definitions.

Why omega_in and T_oil are start values and not system inputs: fmpy 0.3's ``simulate_ssp``
sets every connector to 0 before the first step, so a connected ``T_oil`` would reach the
clutch as 0 K and the first doStep would be discarded.  The paper's scenario keeps both
constant; only ``p_control`` varies, and its value 0 is right for the first step.

The packed ``dist/WetClutchDrivetrain.ssp`` (``build_fmu.py``) holds the ssd, both FMUs, the
``.ssv`` files and ``resources/paper_scenario.csv``.  :func:`validate_ssp` checks it against the
SSP 1.0 schemas shipped with fmpy, reads it back with ``fmpy.ssp.ssd.read_ssd`` and checks
every connector, connection and parameter against the FMUs' model descriptions.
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

from wetclutch_core import units
from wetclutch_core.interface import SHAFT_FIELDS, nominal_fields
from wetclutch_core.parameters import (
    FRICTION_LAWS,
    PARAMETER_SET_DIR,
    ClutchParameters,
    fields_info,
    load_parameters,
)
from wetclutch_core.scenarios import PAPER_T_END

NS = {
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
#: Namespace of this project's master configuration inside an ssc:Annotation.
COSIM_NS = "urn:wetclutch:cosimulation:1"
COSIM_ANNOTATION_TYPE = "org.wetclutch.cosimulation"

SYSTEM_NAME = "WetClutchDrivetrain"
CLUTCH, DRIVETRAIN = "clutch", "drivetrain"
CLUTCH_FMU, DRIVETRAIN_FMU = "wetclutch.fmu", "drivetrain_inertia.fmu"
SSP_FILE = f"{SYSTEM_NAME}.ssp"
SSD_FILE = "SystemStructure.ssd"
INPUT_FILE = "paper_scenario.csv"
def _repo_ssp_dir() -> Path:
    """The checkout's ssp/ folder: beside the package in a source tree (editable install),
    else ./ssp (a non-editable install has no sources of its own to regenerate)."""
    beside = Path(__file__).resolve().parents[2] / "ssp"
    return beside if beside.is_dir() else Path.cwd() / "ssp"


REPO_SSP_DIR = _repo_ssp_dir()
#: The master's defaults written into the ssd annotation (docs/COSIMULATION.md says why).
DEFAULT_METHOD = "implicit"
DEFAULT_STEP_S = 1e-3
STOP_TIME_S = PAPER_T_END  # MODEL.md 8: long enough for the plates to settle

#: Start values of clutch inputs taken from the parameter set (the operating point; the
#: control pressure is the system's input), from the interface table.
OPERATING_POINT_INPUTS = {name: field for name, field in nominal_fields().items()
                          if name in ("omega_in", "T_oil")}


@dataclass(frozen=True)
class Port:
    """A connector: element ('' = the system), name, kind, SI unit."""

    element: str
    name: str
    kind: str
    unit: str


#: The interface used by the ssd (checked against the FMUs by validate_ssp).
SYSTEM_PORTS = (
    Port("", "p_control", "input", "Pa"),
    Port("", "torque", "output", "N*m"),
    Port("", "omega_out", "output", "rad/s"),
    Port("", "slip", "output", "rad/s"),
    Port("", "angle", "output", "rad"),
    Port("", "U_gd", "output", "1"),
)
COMPONENT_PORTS = (
    Port(CLUTCH, "p_control", "input", "Pa"),
    Port(CLUTCH, "omega_out_ext", "input", "rad/s"),
    Port(CLUTCH, "torque", "output", "N*m"),
    Port(CLUTCH, "slip", "output", "rad/s"),
    Port(CLUTCH, "U_gd", "output", "1"),
    Port(DRIVETRAIN, "torque", "input", "N*m"),
    Port(DRIVETRAIN, "omega", "output", "rad/s"),
    Port(DRIVETRAIN, "angle", "output", "rad"),
)
#: (start element, start connector, end element, end connector); '' = the system.
CONNECTIONS = (
    ("", "p_control", CLUTCH, "p_control"),
    (CLUTCH, "torque", DRIVETRAIN, "torque"),
    (DRIVETRAIN, "omega", CLUTCH, "omega_out_ext"),
    (CLUTCH, "torque", "", "torque"),
    (DRIVETRAIN, "omega", "", "omega_out"),
    (CLUTCH, "slip", "", "slip"),
    (DRIVETRAIN, "angle", "", "angle"),
    (CLUTCH, "U_gd", "", "U_gd"),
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
def parameter_entries(params: ClutchParameters) -> list[tuple[str, str, object, str, str]]:
    """(name, SSP type, value, unit, description) of every parameter of the coupled system."""
    entries: list[tuple[str, str, object, str, str]] = [
        (f"{CLUTCH}.external_output_shaft", "Boolean", True, "",
         "the output shaft is the drivetrain FMU (its speed is the input omega_out_ext)")]
    for f in fields_info():
        md = f.metadata
        value = getattr(params, f.name)
        text = f"{md['description']} [{md['source']}]"
        if "choices" in md:
            entries.append((f"{CLUTCH}.{f.name}", "Enumeration", value, "", text))
        elif md.get("integer"):
            entries.append((f"{CLUTCH}.{f.name}", "Integer", int(value), "", text))
        else:
            entries.append((f"{CLUTCH}.{f.name}", "Real", float(value), md["unit"], text))
    units = {f.name: f.metadata.get("unit", "") for f in fields_info()}
    for inp, field in OPERATING_POINT_INPUTS.items():
        entries.append((f"{CLUTCH}.{inp}", "Real", float(getattr(params, field)), units[field],
                        f"start value of the input {inp}: the set's {field} (operating point)"))
    for field in SHAFT_FIELDS:
        entries.append((f"{DRIVETRAIN}.{field}", "Real", float(getattr(params, field)),
                        units[field], f"the clutch set's {field}: coupled = monolithic"))
    return entries


def parameter_set_xml(name: str, params: ClutchParameters, description: str) -> bytes:
    """The .ssv document of one parameter set (SSP 1.0 SystemStructureParameterValues)."""
    from lxml import etree

    ssv = NS["ssv"]
    root = etree.Element(f"{{{ssv}}}ParameterSet", nsmap={"ssv": ssv, "ssc": NS["ssc"]},
                         version="1.0", name=name, description=description,
                         generationTool=_tool())
    parameters = etree.SubElement(root, f"{{{ssv}}}Parameters")
    units = []
    for pname, kind, value, unit, text in parameter_entries(params):
        p = etree.SubElement(parameters, f"{{{ssv}}}Parameter", name=pname, description=text)
        if kind == "Real":
            attrs = {"value": _fmt(value)}
            if unit:
                attrs["unit"] = unit
                units.append(unit)
            etree.SubElement(p, f"{{{ssv}}}Real", attrs)
        elif kind == "Integer":
            etree.SubElement(p, f"{{{ssv}}}Integer", value=str(value))
        elif kind == "Boolean":
            etree.SubElement(p, f"{{{ssv}}}Boolean", value="true" if value else "false")
        else:
            etree.SubElement(p, f"{{{ssv}}}Enumeration", value=str(value), name="FrictionLaw")
    root.append(_units_element(etree, f"{{{ssv}}}Units", units))
    etree.indent(root, space="  ")
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


# ---------------------------------------------------------------------------------------------
# System structure (.ssd)
# ---------------------------------------------------------------------------------------------
def system_structure_xml(parameter_set: str, stop_time: float = STOP_TIME_S,
                         method: str = DEFAULT_METHOD, step: float = DEFAULT_STEP_S) -> bytes:
    """The SystemStructure.ssd document (SSP 1.0), binding ``resources/<parameter_set>.ssv``."""
    from lxml import etree

    ssd, ssc = NS["ssd"], NS["ssc"]

    def connectors(parent, ports):
        box = etree.SubElement(parent, f"{{{ssd}}}Connectors")
        for port in ports:
            c = etree.SubElement(box, f"{{{ssd}}}Connector", name=port.name, kind=port.kind)
            etree.SubElement(c, f"{{{ssc}}}Real", unit=port.unit)

    root = etree.Element(f"{{{ssd}}}SystemStructureDescription",
                         nsmap={"ssd": ssd, "ssc": ssc, "ssv": NS["ssv"]}, version="1.0",
                         name=SYSTEM_NAME, generationTool=_tool(),
                         description="wet multi-disc clutch FMU driving the drivetrain output "
                                     "shaft FMU (Li et al., Appl. Sci. 2024, 14, 7751)")
    system = etree.SubElement(root, f"{{{ssd}}}System", name=SYSTEM_NAME,
                              description="clutch torque drives the shaft inertia; the shaft "
                                          "speed is the clutch's output speed")
    connectors(system, SYSTEM_PORTS)
    bindings = etree.SubElement(system, f"{{{ssd}}}ParameterBindings")
    etree.SubElement(bindings, f"{{{ssd}}}ParameterBinding",
                     source=f"resources/{parameter_set}.ssv",
                     description=f"parameter set {parameter_set} (wetclutch_core/"
                                 "parameter_sets); names are clutch.* and drivetrain.*")
    elements = etree.SubElement(system, f"{{{ssd}}}Elements")
    for name, fmu, text in ((CLUTCH, CLUTCH_FMU, "wet clutch, external output shaft"),
                            (DRIVETRAIN, DRIVETRAIN_FMU, "output shaft inertia")):
        comp = etree.SubElement(elements, f"{{{ssd}}}Component", name=name,
                                type="application/x-fmu-sharedlibrary",
                                source=f"resources/{fmu}", description=text)
        connectors(comp, [p for p in COMPONENT_PORTS if p.element == name])
    links = etree.SubElement(system, f"{{{ssd}}}Connections")
    for start_el, start_c, end_el, end_c in CONNECTIONS:
        attrs = {}
        if start_el:
            attrs["startElement"] = start_el
        attrs["startConnector"] = start_c
        if end_el:
            attrs["endElement"] = end_el
        attrs["endConnector"] = end_c
        etree.SubElement(links, f"{{{ssd}}}Connection", attrs)
    notes = etree.SubElement(system, f"{{{ssd}}}Annotations")
    note = etree.SubElement(notes, f"{{{ssc}}}Annotation", type=COSIM_ANNOTATION_TYPE)
    etree.SubElement(note, f"{{{COSIM_NS}}}CoSimulation", nsmap={"wc": COSIM_NS},
                     method=method, stepSize=_fmt(step), inputs=f"resources/{INPUT_FILE}",
                     tearVariable=f"{CLUTCH}.omega_out_ext", tearMinimum="0.0")
    enums = etree.SubElement(root, f"{{{ssd}}}Enumerations")
    enum = etree.SubElement(enums, f"{{{ssc}}}Enumeration", name="FrictionLaw")
    for item, code in FRICTION_LAWS.items():
        etree.SubElement(enum, f"{{{ssc}}}Item", name=item, value=str(code))
    root.append(_units_element(etree, f"{{{ssd}}}Units",
                               [p.unit for p in SYSTEM_PORTS + COMPONENT_PORTS]))
    etree.SubElement(root, f"{{{ssd}}}DefaultExperiment", startTime="0.0",
                     stopTime=_fmt(stop_time))
    etree.indent(root, space="  ")
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def parameter_set_names() -> list[str]:
    """The shipped TOML parameter sets (one .ssv each)."""
    return sorted(p.stem for p in PARAMETER_SET_DIR.glob("*.toml"))


def default_parameter_set() -> str:
    """Name of the set ``load_parameters()`` uses: the one the ssd binds."""
    names = parameter_set_names()
    return "paper_calibrated" if "paper_calibrated" in names else "paper_table1"


def source_documents() -> dict[str, bytes]:
    """File name -> content of every generated SSP source (ssd + one .ssv per set)."""
    docs = {SSD_FILE: system_structure_xml(default_parameter_set())}
    for name in parameter_set_names():
        params = load_parameters(name)
        docs[f"{name}.ssv"] = parameter_set_xml(
            name, params, f"parameter set {name} of wetclutch_core/parameter_sets/{name}.toml "
                          "(generated, do not edit)")
    return docs


def generate_sources(ssp_dir: Path = REPO_SSP_DIR) -> list[Path]:
    """Write the ssd and the .ssv files into ``ssp_dir`` (atomically each)."""
    from wetclutch_core.io import write_text_atomic

    written = []
    for name, data in source_documents().items():
        path = Path(ssp_dir) / name
        write_text_atomic(path, data.decode("utf-8"))
        written.append(path)
    return written


def stale_sources(ssp_dir: Path = REPO_SSP_DIR) -> list[str]:
    """Names of the generated sources in ``ssp_dir`` that differ from a fresh generation."""
    stale = []
    for name, data in source_documents().items():
        path = Path(ssp_dir) / name
        if not path.is_file() or path.read_bytes() != data:
            stale.append(name)
    return stale


# ---------------------------------------------------------------------------------------------
# Packing and validation
# ---------------------------------------------------------------------------------------------
def pack_ssp(out_path: Path, clutch_fmu: Path, drivetrain_fmu: Path,
             input_file: Path = REPO_SSP_DIR / "inputs" / INPUT_FILE) -> Path:
    """Write the .ssp (zip): the ssd, both FMUs, every .ssv, the input profile (atomically).

    The ssd and .ssv are generated from the TOML sets at packing time, so the package always
    carries the current parameter values (the committed ssp/ copies are checked by the tests).
    """
    out_path = Path(out_path)
    for path in (clutch_fmu, drivetrain_fmu, input_file):
        if not Path(path).is_file():
            raise SspError(f"cannot pack {out_path.name}: {path} does not exist (build the FMUs "
                           "first: python build_fmu.py)")
    out_path.parent.mkdir(parents=True, exist_ok=True)
    docs = source_documents()
    with tempfile.NamedTemporaryFile(dir=out_path.parent, suffix=".ssp.tmp",
                                     delete=False) as tmp:
        tmp_path = Path(tmp.name)
    try:
        with zipfile.ZipFile(tmp_path, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr(SSD_FILE, docs.pop(SSD_FILE))
            zf.write(clutch_fmu, f"resources/{CLUTCH_FMU}")
            zf.write(drivetrain_fmu, f"resources/{DRIVETRAIN_FMU}")
            for name, data in docs.items():
                zf.writestr(f"resources/{name}", data)
            zf.write(input_file, f"resources/{INPUT_FILE}")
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
        for binding in ssd.system.parameterBindings:
            for pset in binding.parameterValues:
                problems += _parameter_problems(pset, variables, binding.source)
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
        needs = (kind == "input" and point[0]) or (kind == "output" and not point[0])
        if needs and point not in fed:
            problems.append(f"connector {'.'.join(p for p in point if p)} is not connected "
                            "(fmpy.ssp needs every input connected)")
    return problems


def _parameter_problems(pset, variables: dict, source: str) -> list[str]:
    problems = []
    for p in pset.parameters:
        comp, _, var_name = p.name.partition(".")
        var = variables.get(comp, {}).get(var_name)
        where = f"{source}: {p.name}"
        if var is None:
            problems.append(f"{where}: no such FMU variable")
            continue
        if var.causality not in ("parameter", "input") or var.variability == "constant":
            problems.append(f"{where}: causality {var.causality} cannot be parameterized")
        expected = "Integer" if var.type == "Enumeration" and p.type == "Integer" else var.type
        if p.type != expected:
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
