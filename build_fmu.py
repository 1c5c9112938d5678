"""Build the project's FMI artefacts into ``dist/`` and validate them.

    python build_fmu.py [--out DIR]

Builds ``wetclutch.fmu`` (FMI 2.0 Co-Simulation, pythonfmu) from ``fmu_src/``, completes its
modelDescription.xml (pythonfmu 0.7 writes neither units, display units, enumeration types,
InitialUnknowns nor exact start values), then validates it: ``fmpy.validation.validate_fmu``,
the FMI 2.0 XSD shipped with fmpy, and a short simulation ("validate, then simulate").
Exit status = number of problems found (0 = all artefacts valid).

Adding an artefact (the drivetrain-inertia FMU, the SSP package): write a function
``build_x(out_dir) -> Path`` and a validator ``validate_x(path) -> list[str]`` and append a
:class:`BuildStep` to :data:`BUILD_STEPS`; :func:`build_all` runs every step in order.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from wetclutch_core.units import fmi_display_units, unit_definitions

ROOT = Path(__file__).resolve().parent
FMU_SRC = ROOT / "fmu_src"
CLUTCH_SLAVE = FMU_SRC / "wetclutch_fmu_slave.py"
#: Shipped in the resources of every FMU: the exit-time workaround for pythonfmu 0.7.
EXIT_GUARD = FMU_SRC / "pythonfmu_exit_guard.py"
#: Shipped in the resources of every FMU: the FMI layer both slaves build on (ProjectSlave).
FMU_COMMON = FMU_SRC / "wetclutch_fmu_common.py"
#: The modules of fmu_src/ that every slave imports as top-level modules inside its FMU.
SHARED_FMU_MODULES = [EXIT_GUARD, FMU_COMMON]
DEFAULT_OUT = ROOT / "dist"

#: SI base-unit exponents of every unit string used by the FMU's variables (FMI 2.0 sec. 2.2.2),
#: read by wetclutch_core.units (the one parser, shared with the SSP package).
UNIT_DEFINITIONS: dict[str, dict[str, int]] = unit_definitions((
    "1", "m", "m2", "1/m2", "kg", "kg/m3", "kg*m2", "s", "m/s", "rad", "rad/s", "K", "N", "N/m",
    "N*s/m", "N*m", "Pa", "Pa*s", "W", "J", "m3", "J/K", "1/K"))
#: Display units (FMI 2.0: display = factor * value + offset), from wetclutch_core.units.
DISPLAY_UNITS: dict[str, dict[str, tuple[float, float]]] = fmi_display_units()


@dataclass(frozen=True)
class BuildStep:
    """One artefact: ``build(out_dir) -> path`` then ``validate(path) -> problems``."""

    name: str
    build: Callable[[Path], Path]
    validate: Callable[[Path], list[str]]


# ---------------------------------------------------------------------------------------------
# wetclutch.fmu
# ---------------------------------------------------------------------------------------------
def _import_slave_module():
    """Import fmu_src/wetclutch_fmu_slave.py (it locates wetclutch_core itself)."""
    if str(FMU_SRC) not in sys.path:
        sys.path.insert(0, str(FMU_SRC))
    import wetclutch_fmu_slave

    return wetclutch_fmu_slave


def _core_files_needed() -> list[str]:
    """The wetclutch_core modules the slave imports, found in a clean interpreter."""
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import wetclutch_fmu_slave as s; "
            "print('\\n'.join(s.core_module_files()))")
    done = subprocess.run([sys.executable, "-c", code, str(FMU_SRC)], capture_output=True,
                          text=True, check=True)
    return [line for line in done.stdout.splitlines() if line.strip()]


def _stage_clutch_resources(slave_module, staging: Path) -> list[Path]:
    """Files that go into the FMU's resources/ beside the slave module.

    - a bundled copy of the wetclutch_core modules the slave imports, and the parameter sets;
    - their list and source digest, so the slave can tell whether the installed package has
      the same sources (then it is used: its numba cache is warm);
    - the default parameter set, so the runtime start values are those in modelDescription.xml.
    """
    import wetclutch_core
    from wetclutch_core.parameters import to_toml

    core_dir = Path(wetclutch_core.__file__).resolve().parent
    files = _core_files_needed()
    bundle = staging / slave_module.CORE_BUNDLE / "wetclutch_core"
    for rel in files + [p.relative_to(core_dir).as_posix()
                        for p in (core_dir / "parameter_sets").glob("*.toml")]:
        (bundle / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(core_dir / rel, bundle / rel)
    manifest = staging / slave_module.CORE_MANIFEST
    manifest.write_text(json.dumps({
        "package": "wetclutch_core", "version": wetclutch_core.__version__, "files": files,
        "source_sha256": slave_module.core_source_digest(core_dir, files)}, indent=2) + "\n",
        encoding="utf-8")
    params_file = staging / slave_module.DEFAULT_PARAMETERS_FILE
    params = slave_module.default_parameters()
    params_file.write_text(to_toml(params, {"name": "wetclutch FMU start values"},
                                   "Start values of the wetclutch FMU (written by build_fmu.py)"),
                           encoding="utf-8")
    return [bundle.parent, manifest, params_file, *SHARED_FMU_MODULES]


def _fmt(value: float) -> str:
    """Shortest text that reads back to the same float (pythonfmu's %.16g may not)."""
    return repr(float(value))


def complete_model_description(xml: bytes, catalogue, tool: str) -> bytes:
    """Add what pythonfmu 0.7 leaves out of modelDescription.xml (see the module docstring)."""
    from lxml import etree

    root = etree.fromstring(xml)
    root.set("generationTool", tool)
    cs = root.find("CoSimulation")
    by_name = {v.name: v for v in catalogue}

    units_used = sorted({v.unit for v in catalogue if v.unit})
    missing = [u for u in units_used if u not in UNIT_DEFINITIONS]
    if missing:
        raise ValueError(f"no UnitDefinition for unit(s) {missing}: add them to UNIT_DEFINITIONS")
    unit_defs = etree.Element("UnitDefinitions")
    for name in units_used:
        unit = etree.SubElement(unit_defs, "Unit", name=name)
        etree.SubElement(unit, "BaseUnit", {k: str(e) for k, e in UNIT_DEFINITIONS[name].items()})
        for display, (factor, offset) in DISPLAY_UNITS.get(name, {}).items():
            attrs = {"name": display, "factor": _fmt(factor)}
            if offset:
                attrs["offset"] = _fmt(offset)
            etree.SubElement(unit, "DisplayUnit", attrs)
    type_defs = etree.Element("TypeDefinitions")
    from wetclutch_core.parameters import FRICTION_LAWS

    friction = etree.SubElement(type_defs, "SimpleType", name="FrictionLaw",
                                description="friction coefficient law of MODEL.md 5")
    enum = etree.SubElement(friction, "Enumeration")
    for law, code in FRICTION_LAWS.items():
        etree.SubElement(enum, "Item", name=law, value=str(code))
    cs.addnext(unit_defs)
    unit_defs.addnext(type_defs)

    outputs = []
    for index, sv in enumerate(root.find("ModelVariables").findall("ScalarVariable"), start=1):
        var = by_name[sv.get("name")]
        element = sv[0]
        if var.kind == "Enumeration":
            element.tag = "Enumeration"
            element.set("declaredType", var.declared_type)
        if var.kind == "Real":
            if var.unit:
                element.set("unit", var.unit)
            if var.display_unit:
                element.set("displayUnit", var.display_unit)
            if var.start is not None:
                element.set("start", _fmt(var.start))
        if var.kind in ("Real", "Integer") and var.min is not None:
            element.set("min", _fmt(var.min) if var.kind == "Real" else str(var.min))
        if var.kind in ("Real", "Integer") and var.max is not None:
            element.set("max", _fmt(var.max) if var.kind == "Real" else str(var.max))
        if var.causality == "output":
            outputs.append(index)
    structure = root.find("ModelStructure")
    for old in structure.findall("InitialUnknowns"):
        structure.remove(old)
    initial = etree.SubElement(structure, "InitialUnknowns")
    for index in outputs:  # every output is initial="calculated" (FMI 2.0 sec. 4.4.8)
        etree.SubElement(initial, "Unknown", index=str(index))
    etree.indent(root, space="  ")
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _rewrite_zip_member(fmu: Path, member: str, data: bytes) -> None:
    """Replace one file of the FMU (zip files cannot be edited in place): write, then rename."""
    tmp = fmu.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            dst.writestr(info.filename, data if info.filename == member else src.read(info))
    tmp.replace(fmu)


def _install_binary(fmu: Path, model_identifier: str) -> str:
    """Replace pythonfmu's prebuilt Linux binary by the project's (fmu_src/c, compiled with the
    system C compiler) and record the build's Python environment in the resources; where no
    compiler exists pythonfmu's binary stays (reported).  Returns the note for generationTool."""
    if str(FMU_SRC) not in sys.path:
        sys.path.insert(0, str(FMU_SRC))
    import fmu_binary

    return fmu_binary.install_binary(fmu, model_identifier, exclude=[ROOT, FMU_SRC])


def build_clutch_fmu(out_dir: Path) -> Path:
    """Build ``wetclutch.fmu`` into ``out_dir`` (atomically: staged, then moved)."""
    from pythonfmu import FmuBuilder
    from pythonfmu import __version__ as pythonfmu_version

    slave_module = _import_slave_module()
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="wetclutch_fmu_build_") as tmp:
        staging = Path(tmp) / "resources"
        staging.mkdir()
        project_files = _stage_clutch_resources(slave_module, staging)
        built = FmuBuilder.build_FMU(
            CLUTCH_SLAVE, dest=Path(tmp) / "out", project_files=project_files,
            canHandleVariableCommunicationStepSize=True, canGetAndSetFMUstate=True,
            canSerializeFMUstate=True, canBeInstantiatedOnlyOncePerProcess=False,
            canInterpolateInputs=False, needsExecutionTool=False)
        built = Path(built)
        if built.name != f"{slave_module.MODEL_IDENTIFIER}.fmu":
            raise RuntimeError(f"pythonfmu built {built.name}, expected the model identifier "
                               f"{slave_module.MODEL_IDENTIFIER!r}")
        binary = _install_binary(built, slave_module.MODEL_IDENTIFIER)
        slave = slave_module.WetClutchSlave(instance_name="build")
        import wetclutch_core

        tool = (f"wetclutch build_fmu.py (wetclutch_core {wetclutch_core.__version__}, "
                f"PythonFMU {pythonfmu_version}, {binary})")
        with zipfile.ZipFile(built) as zf:
            xml = zf.read("modelDescription.xml")
        _rewrite_zip_member(built, "modelDescription.xml",
                            complete_model_description(xml, slave.catalogue, tool))
        target = out_dir / built.name
        shutil.move(str(built), target)
    return target


def validate_xsd(fmu: Path) -> list[str]:
    """modelDescription.xml against the FMI 2.0 schema shipped with fmpy."""
    import fmpy
    from lxml import etree

    schema_file = Path(fmpy.__file__).parent / "schema" / "fmi2" / "fmi2ModelDescription.xsd"
    schema = etree.XMLSchema(etree.parse(str(schema_file)))
    with zipfile.ZipFile(fmu) as zf:
        doc = etree.fromstring(zf.read("modelDescription.xml"))
    if schema.validate(doc):
        return []
    return [f"XSD line {e.line}: {e.message}" for e in schema.error_log]


def smoke_simulate(fmu: Path, stop_time: float = 0.05) -> list[str]:
    """A short fmpy simulation must run and give finite outputs."""
    import numpy as np
    from fmpy import simulate_fmu

    try:
        result = simulate_fmu(str(fmu), stop_time=stop_time, output=["torque", "gap[1]"])
    except Exception as exc:  # report, do not crash the build
        return [f"smoke simulation failed: {exc!r}"]
    if not all(np.all(np.isfinite(result[name])) for name in ("torque", "gap[1]")):
        return ["smoke simulation gave non-finite outputs"]
    return []


#: The clutch FMU's reference result on the paper scenario (as the Modelica Reference-FMUs keep
#: ``<Model>_ref.csv``): every build is compared with it through a tolerance band.
REFERENCE_RESULT = FMU_SRC / "wetclutch_ref.csv"
REFERENCE_INPUT = ROOT / "ssp" / "inputs" / "paper_scenario.csv"
REFERENCE_OUTPUTS = ("p_control", "omega_out", "slip", "torque", "torque_friction",
                     "torque_viscous", "clamp_force", "U_gd", "U_gd_pairs",
                     *(f"gap[{g}]" for g in range(9)))
REFERENCE_INTERVAL_S = 5e-3
#: Band of :func:`fmpy.util.validate_signal`, resampled on the reference's own 5 ms grid: half-width
#: ``dy`` of the signal's range, widened over ``dx`` samples (25 ms) to absorb small time shifts.
REFERENCE_BAND = {"dx": 5, "dy": 0.01}


def simulate_reference(fmu: Path):
    """The FMU on the paper scenario (fmpy, inputs from ``REFERENCE_INPUT``, 5 ms output)."""
    import numpy as np
    from fmpy import simulate_fmu

    inputs = np.genfromtxt(REFERENCE_INPUT, delimiter=",", names=True)
    return simulate_fmu(str(fmu), input=inputs, output_interval=REFERENCE_INTERVAL_S,
                        output=list(REFERENCE_OUTPUTS))


def write_reference(fmu: Path, path: Path = REFERENCE_RESULT) -> Path:
    """Regenerate the committed reference result from ``fmu`` (``--update-reference``)."""
    from fmpy.util import write_csv

    write_csv(str(path), simulate_reference(fmu))
    return path


def reference_problems(fmu: Path, path: Path = REFERENCE_RESULT) -> list[str]:
    """Outputs of ``fmu`` on the paper scenario that leave the reference's tolerance band."""
    import numpy as np
    from fmpy.util import read_csv, validate_signal

    if not path.is_file():
        return [f"no reference result {path} (python build_fmu.py --update-reference)"]
    reference = read_csv(str(path))
    try:
        result = simulate_reference(fmu)
    except Exception as exc:  # report, do not crash the build
        return [f"reference simulation failed: {exc!r}"]
    problems = []
    for name in REFERENCE_OUTPUTS:
        if name not in reference.dtype.names:
            problems.append(f"reference {path.name} has no column {name!r} "
                            "(python build_fmu.py --update-reference)")
            continue
        *_, outside = validate_signal(result["time"], result[name], reference["time"].copy(),
                                      reference[name], num=reference.size,
                                      **REFERENCE_BAND)
        if np.any(outside):
            worst = result["time"][outside][0]
            problems.append(f"{name} leaves the reference band at {int(outside.sum())} of "
                            f"{outside.size} samples (first at t = {worst:.3f} s)")
    return problems


def validate_clutch_fmu(fmu: Path) -> list[str]:
    """fmpy's validation (it includes its own XSD check), the XSD explicitly, a smoke run."""
    from fmpy.validation import validate_fmu

    problems = [f"fmpy: {p}" for p in validate_fmu(str(fmu))]
    problems += validate_xsd(fmu)
    if not problems:
        problems += smoke_simulate(fmu)
    if not problems:
        problems += reference_problems(fmu)
    return problems


BUILD_STEPS: list[BuildStep] = [
    BuildStep("wetclutch.fmu", build_clutch_fmu, validate_clutch_fmu),
]


def build_all(out_dir: Path = DEFAULT_OUT, steps: list[BuildStep] | None = None,
              report: Callable[[str], None] = print) -> tuple[list[Path], list[str]]:
    """Run every build step into ``out_dir``; return (artefacts, problems of all of them)."""
    artefacts, problems = [], []
    for step in steps or BUILD_STEPS:
        path = step.build(Path(out_dir))
        found = step.validate(path)
        artefacts.append(path)
        problems += [f"{step.name}: {p}" for p in found]
        report(f"{step.name}: {path} ({'valid' if not found else f'{len(found)} problem(s)'})")
        for p in found:
            report(f"  - {p}")
    return artefacts, problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help="output folder (default: dist/)")
    parser.add_argument("--update-reference", action="store_true",
                        help=f"rewrite {REFERENCE_RESULT.relative_to(ROOT)} from the new "
                             "wetclutch.fmu (after a deliberate change of the model)")
    args = parser.parse_args(argv)
    from wetclutch_core.commands.args import output_folder_problems

    bad = output_folder_problems(str(args.out), "--out")
    if bad:  # before any build: an existing file, or a folder nothing can be written in
        parser.error("; ".join(bad))
    if args.update_reference:
        fmu = build_clutch_fmu(args.out)
        print(f"reference result -> {write_reference(fmu)}")
    _, problems = build_all(args.out)
    return min(len(problems), 125)


# ---------------------------------------------------------------------------------------------
# drivetrain_inertia.fmu, pressure_profile.fmu and WetClutchDrivetrain.ssp (docs/COSIMULATION.md)
# ---------------------------------------------------------------------------------------------
DRIVETRAIN_SLAVE = FMU_SRC / "drivetrain_inertia_slave.py"
PROFILE_SLAVE = FMU_SRC / "pressure_profile_slave.py"
#: Units of the drivetrain's stiffness and damping (the clutch FMU does not use them).
DRIVETRAIN_UNIT_DEFINITIONS: dict[str, dict[str, int]] = unit_definitions(("N*m*s/rad",
                                                                           "N*m/rad"))


def _import_fmu_module(name: str):
    if str(FMU_SRC) not in sys.path:
        sys.path.insert(0, str(FMU_SRC))
    import importlib

    return importlib.import_module(name)


def _build_python_fmu(out_dir: Path, slave_file: Path, module, slave_class: str,
                      defaults: dict[str, float]) -> Path:
    """Build a pure-Python project FMU whose start values come from ``defaults`` (written
    into its resources as ``module.DEFAULTS_FILE``), modelDescription completed."""
    from lxml import etree
    from pythonfmu import FmuBuilder
    from pythonfmu import __version__ as pythonfmu_version

    import wetclutch_core

    units = dict(UNIT_DEFINITIONS)
    units.update(DRIVETRAIN_UNIT_DEFINITIONS)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"{module.MODEL_IDENTIFIER}_build_") as tmp:
        defaults_path = Path(tmp) / module.DEFAULTS_FILE
        defaults_path.write_text(json.dumps(defaults, indent=2) + "\n", encoding="utf-8")
        built = Path(FmuBuilder.build_FMU(
            slave_file, dest=Path(tmp) / "out",
            project_files=[defaults_path, *SHARED_FMU_MODULES],
            canHandleVariableCommunicationStepSize=True, canGetAndSetFMUstate=True,
            canSerializeFMUstate=True, canBeInstantiatedOnlyOncePerProcess=False,
            canInterpolateInputs=False, needsExecutionTool=False))
        if built.name != f"{module.MODEL_IDENTIFIER}.fmu":
            raise RuntimeError(f"pythonfmu built {built.name}, expected "
                               f"{module.MODEL_IDENTIFIER}.fmu")
        binary = _install_binary(built, module.MODEL_IDENTIFIER)
        slave = getattr(module, slave_class)(instance_name="build")
        tool = (f"wetclutch build_fmu.py (wetclutch_core {wetclutch_core.__version__}, "
                f"PythonFMU {pythonfmu_version}, {binary})")
        saved = dict(UNIT_DEFINITIONS)
        UNIT_DEFINITIONS.update(units)
        try:
            with zipfile.ZipFile(built) as zf:
                xml = complete_model_description(zf.read("modelDescription.xml"),
                                                 slave.catalogue, tool)
        finally:
            UNIT_DEFINITIONS.clear()
            UNIT_DEFINITIONS.update(saved)
        root = etree.fromstring(xml)
        for types in root.findall("TypeDefinitions"):  # the clutch's FrictionLaw: unused here
            root.remove(types)
        _rewrite_zip_member(built, "modelDescription.xml", etree.tostring(
            root, xml_declaration=True, encoding="UTF-8", pretty_print=True))
        target = out_dir / built.name
        shutil.move(str(built), target)
        target.chmod(0o644)
    return target


def build_drivetrain_fmu(out_dir: Path) -> Path:
    """Build ``drivetrain_inertia.fmu`` (compliant shaft + load) into ``out_dir``: start values
    from the default clutch set and driveline (wetclutch_core.cosim.driveline)."""
    from wetclutch_core.cosim.driveline import drivetrain_values
    from wetclutch_core.parameters import load_parameters

    module = _import_fmu_module("drivetrain_inertia_slave")
    return _build_python_fmu(out_dir, DRIVETRAIN_SLAVE, module, "DrivetrainInertiaSlave",
                             drivetrain_values(load_parameters()))


def build_profile_fmu(out_dir: Path) -> Path:
    """Build ``pressure_profile.fmu`` (the paper's control-pressure trapezoid)."""
    from wetclutch_core.cosim.driveline import paper_profile

    module = _import_fmu_module("pressure_profile_slave")
    return _build_python_fmu(out_dir, PROFILE_SLAVE, module, "PressureProfileSlave",
                             paper_profile())


def smoke_simulate_drivetrain(fmu: Path) -> list[str]:
    """0.2 s at hub speed 0 must keep the load at rest; at a constant hub speed of 50 rad/s
    for 2 s the shaft must carry T_r (steady state: k theta = T_r, w = 50 rad/s)."""
    from fmpy import read_model_description, simulate_fmu

    try:
        md = read_model_description(str(fmu))
        t_r = next(float(v.start) for v in md.modelVariables if v.name == "T_r")
        rest = simulate_fmu(str(fmu), stop_time=0.2, output_interval=1e-3,
                            output=["omega", "torque"])
        drive = simulate_fmu(str(fmu), stop_time=2.0, output_interval=1e-3,
                             output=["omega", "torque"], start_values={"omega_hub": 50.0})
    except Exception as exc:
        return [f"smoke simulation failed: {exc!r}"]
    problems = []
    if abs(rest["omega"][-1]) > 1e-9 or abs(rest["torque"][-1]) > 1e-9:
        problems.append(f"at hub speed 0 the load moved: omega = {rest['omega'][-1]!r} rad/s")
    if not (math.isclose(drive["omega"][-1], 50.0, rel_tol=1e-3)
            and math.isclose(drive["torque"][-1], t_r, rel_tol=1e-3)):
        problems.append(f"at hub speed 50 rad/s for 2 s: omega = {drive['omega'][-1]!r} rad/s, "
                        f"torque = {drive['torque'][-1]!r} N m, expected 50 and T_r = {t_r!r}")
    return problems


def smoke_simulate_profile(fmu: Path) -> list[str]:
    """The output must follow the trapezoid: 0 at 0.1 s, p_max at 1 s, 0 at 3 s."""
    from fmpy import read_model_description, simulate_fmu

    try:
        md = read_model_description(str(fmu))
        p_max = next(float(v.start) for v in md.modelVariables if v.name == "p_max")
        run = simulate_fmu(str(fmu), stop_time=3.0, output_interval=1e-3, output=["p_control"])
    except Exception as exc:
        return [f"smoke simulation failed: {exc!r}"]
    p = {round(float(t), 6): float(v) for t, v in zip(run["time"], run["p_control"],
                                                       strict=True)}
    if (p.get(0.1), p.get(1.0), p.get(3.0)) != (0.0, p_max, 0.0):
        return [f"p_control at 0.1 / 1 / 3 s = {p.get(0.1)!r} / {p.get(1.0)!r} / {p.get(3.0)!r} "
                f"Pa, expected 0 / {p_max!r} / 0"]
    return []


def _validate_python_fmu(fmu: Path, smoke: Callable[[Path], list[str]]) -> list[str]:
    from fmpy.validation import validate_fmu

    problems = [f"fmpy: {p}" for p in validate_fmu(str(fmu))]
    problems += validate_xsd(fmu)
    if not problems:
        problems += smoke(fmu)
    return problems


def validate_drivetrain_fmu(fmu: Path) -> list[str]:
    """fmpy's validation, the FMI 2.0 XSD, then a smoke run (like the clutch)."""
    return _validate_python_fmu(fmu, smoke_simulate_drivetrain)


def validate_profile_fmu(fmu: Path) -> list[str]:
    """fmpy's validation, the FMI 2.0 XSD, then a smoke run."""
    return _validate_python_fmu(fmu, smoke_simulate_profile)


def build_ssp(out_dir: Path) -> Path:
    """Pack ``WetClutchDrivetrain.ssp`` from the three FMUs already built in out_dir."""
    from wetclutch_core.cosim.ssp_package import COMPONENT_FMUS, SSP_FILE, pack_ssp

    return pack_ssp(out_dir / SSP_FILE, {name: out_dir / fmu
                                         for name, fmu in COMPONENT_FMUS.items()})


def validate_ssp(ssp: Path) -> list[str]:
    """SSP 1.0 schemas, read back by fmpy.ssp, connectors/parameters against the FMUs."""
    from wetclutch_core.cosim.ssp_package import validate_ssp as validate_package

    return validate_package(ssp)


BUILD_STEPS.append(BuildStep("drivetrain_inertia.fmu", build_drivetrain_fmu,
                             validate_drivetrain_fmu))
BUILD_STEPS.append(BuildStep("pressure_profile.fmu", build_profile_fmu, validate_profile_fmu))
BUILD_STEPS.append(BuildStep("WetClutchDrivetrain.ssp", build_ssp, validate_ssp))


if __name__ == "__main__":
    sys.exit(main())
