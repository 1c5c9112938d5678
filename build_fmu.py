"""Build the project's FMI artefacts into ``dist/`` and validate them.

    python build_fmu.py [--out DIR] [--environment-bound] [--update-reference] [--update-docs]

Builds ``wetclutch.fmu``, ``drivetrain_inertia.fmu`` and ``pressure_profile.fmu`` (FMI 2.0
Co-Simulation, pythonfmu slaves from ``fmu_src/`` with the project's binary from
``fmu_src/c``), completes their modelDescription.xml (pythonfmu 0.7 writes neither units,
display units, enumeration types, InitialUnknowns nor exact start values), packs
``WetClutchDrivetrain.ssp``, then validates each: ``fmpy.validation.validate_fmu``, the FMI 2.0
XSD shipped with fmpy and a short simulation ("validate, then simulate"; the clutch also against
its committed reference result), the SSP against the SSP 1.0 schemas and the FMUs.
Exit status = number of problems found (0 = all artefacts valid).

By default every FMU is self-contained: it carries its own Python runtime (fmu_src/
runtime_bundle.py) and runs on any Linux x86_64 host, in Python hosts of any version too;
``--environment-bound`` builds the small FMUs that run the Python environment of the build.

Adding an artefact: write a function ``build_x(out_dir) -> Path`` and a validator
``validate_x(path) -> list[str]`` and add a :class:`BuildStep` to :data:`BUILD_STEPS` (declared
once, after every build and validate function); :func:`build_all` runs the steps in order.

``--update-docs`` regenerates the variable table of docs/FMU.md (the block between
:data:`DOCS_BEGIN` and :data:`DOCS_END`) from the clutch FMU's catalogue, which is generated
from ``wetclutch_core.interface``; tests/test_fmu_slave.py fails when the table is stale.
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

from wetclutch_core.units import base_unit_exponents, fmi_display_units

ROOT = Path(__file__).resolve().parent
FMU_SRC = ROOT / "fmu_src"
#: The checkout this file is in; None when it was installed with the package (``wetclutch
#: build-fmu``: this file and fmu_src/ are top-level in site-packages, which is no checkout).
CHECKOUT = ROOT if (ROOT / "pyproject.toml").is_file() else None
#: Never recorded as the FMU's environment, never shipped in its runtime.
BUILD_TREE = [p for p in (CHECKOUT, FMU_SRC) if p is not None]
CLUTCH_SLAVE = FMU_SRC / "wetclutch_fmu_slave.py"
DRIVETRAIN_SLAVE = FMU_SRC / "drivetrain_inertia_slave.py"
PROFILE_SLAVE = FMU_SRC / "pressure_profile_slave.py"
#: Shipped in the resources of every FMU: the exit-time workaround for pythonfmu 0.7 and the FMI
#: layer every slave builds on (ProjectSlave).
SHARED_FMU_MODULES = [FMU_SRC / "pythonfmu_exit_guard.py", FMU_SRC / "wetclutch_fmu_common.py"]
#: the parts of the clutch's slave module, beside it in the clutch FMU's resources
CLUTCH_SLAVE_PARTS = [FMU_SRC / f"wetclutch_fmu_{part}.py" for part in ("values", "native",
                                                                       "state")]
#: Shipped in the clutch and drivetrain FMUs' resources: how they find wetclutch_core (installed
#: or bundled).
CORE_LOCATOR = FMU_SRC / "wetclutch_core_locator.py"
#: The core's step-size control (wetclutch_core/step_control.py of the imported package, like the
#: clutch's bundle), shipped in the drivetrain FMU under this module name: its integrator shares
#: it with the core's solver and needs nothing else of the package.
STEP_CONTROL_MODULE = "wetclutch_step_control.py"
DEFAULT_OUT = ROOT / "dist"
#: The one platform the FMUs carry a binary for (fmu_binary.PLATFORM_FOLDER), in their
#: description too: no other is built or tested (docs/FMU.md, "Platforms").
PLATFORM = "linux64 (Linux x86_64)"
#: Capability flags of every project FMU (docs/FMU.md says why needsExecutionTool is false).
FMU_CAPABILITIES = {
    "canHandleVariableCommunicationStepSize": True, "canGetAndSetFMUstate": True,
    "canSerializeFMUstate": True, "canBeInstantiatedOnlyOncePerProcess": False,
    "canInterpolateInputs": False, "needsExecutionTool": False}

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

#: The generated variable table of docs/FMU.md lies between these two lines.
DOCS_FMU = ROOT / "docs" / "FMU.md"
DOCS_BEGIN = ("<!-- BEGIN variable table: generated by `python build_fmu.py --update-docs` from "
              "the FMU's catalogue (wetclutch_core.interface); do not edit -->")
DOCS_END = "<!-- END variable table -->"


@dataclass(frozen=True)
class BuildStep:
    """One artefact: ``build(out_dir) -> path`` then ``validate(path) -> problems``."""

    name: str
    build: Callable[[Path], Path]
    validate: Callable[[Path], list[str]]


def _import_fmu_module(name: str):
    """Import a module of fmu_src/ as the FMU does (top level; the clutch slave locates
    wetclutch_core itself)."""
    if str(FMU_SRC) not in sys.path:
        sys.path.insert(0, str(FMU_SRC))
    import importlib

    return importlib.import_module(name)


# ---------------------------------------------------------------------------------------------
# modelDescription.xml: what pythonfmu 0.7 leaves out
# ---------------------------------------------------------------------------------------------
def _fmt(value: float) -> str:
    """Shortest text that reads back to the same float (pythonfmu's %.16g may not)."""
    return repr(float(value))


def _unit_definitions(etree, catalogue):
    """UnitDefinitions of every unit the variables use: SI base-unit exponents
    (wetclutch_core.units, the parser the SSP package shares) and display units."""
    display_units = fmi_display_units()
    unit_defs = etree.Element("UnitDefinitions")
    for name in sorted({v.unit for v in catalogue if v.unit}):
        unit = etree.SubElement(unit_defs, "Unit", name=name)
        etree.SubElement(unit, "BaseUnit", {k: str(e) for k, e in
                                            base_unit_exponents(name).items()})
        for display, (factor, offset) in display_units.get(name, {}).items():
            attrs = {"name": display, "factor": _fmt(factor)}
            if offset:
                attrs["offset"] = _fmt(offset)
            etree.SubElement(unit, "DisplayUnit", attrs)
    return unit_defs


def _type_definitions(etree, catalogue):
    """TypeDefinitions of the enumeration types the Enumeration variables declare (None if
    there are none, as now: friction_law is an Integer code, wetclutch_fmu_slave says why)."""
    types = {v.declared_type.name: v.declared_type for v in catalogue
             if v.kind == "Enumeration" and v.declared_type is not None}
    if not types:
        return None
    type_defs = etree.Element("TypeDefinitions")
    for name, declared in sorted(types.items()):
        simple = etree.SubElement(type_defs, "SimpleType", name=name,
                                  description=declared.description)
        enum = etree.SubElement(simple, "Enumeration")
        for item, code in declared.items.items():
            etree.SubElement(enum, "Item", name=item, value=str(code))
    return type_defs


def _complete_variable(element, var) -> None:
    """Type tag, declared type, unit, display unit, exact start, min and max of one variable."""
    if var.kind == "Enumeration":
        element.tag = "Enumeration"
        element.set("declaredType", var.declared_type.name)
    if var.kind == "Real":
        if var.unit:
            element.set("unit", var.unit)
        if var.display_unit:
            element.set("displayUnit", var.display_unit)
        if var.start is not None:
            element.set("start", _fmt(var.start))
    if var.kind == "Integer" and var.start is not None:
        element.set("start", str(int(var.start)))
    if var.kind == "Boolean" and var.start is not None:
        element.set("start", "true" if var.start else "false")
    if var.kind in ("Real", "Integer") and var.min is not None:
        element.set("min", _fmt(var.min) if var.kind == "Real" else str(var.min))
    if var.kind in ("Real", "Integer") and var.max is not None:
        element.set("max", _fmt(var.max) if var.kind == "Real" else str(var.max))


#: Where :func:`probe_output_dependencies` perturbs each input: the inputs' values, then per
#: point the parameters changed from their start values, inputs changed and steps taken.
PROBE_INPUTS = {"p_control": 1.6e6, "omega_in": 250.0, "T_oil": 313.15, "omega_out_ext": 100.0,
                "T_load": 50.0, "omega_hub": 20.0, "hub_torque": 300.0, "hub_damping": 1.0,
                "hub_inertia": 0.1, "hub_slip": 230.0, "hub_load_torque": 50.0}
PROBE_POINTS = (({}, {}, 3), ({}, {}, 600), ({"shaft_mode": 1}, {}, 600),
                ({"shaft_mode": 1}, {"omega_out_ext": 249.999}, 600),  # near lock-up
                ({"shaft_mode": 2}, {}, 3), ({"shaft_mode": 2}, {}, 600))
PROBE_STEP_S = 1e-3
#: Outputs that depend on at least the inputs of another one, by construction (a threshold
#: that a perturbation need not cross): the clutch's ``engaged`` is |slip| <= f omega_in.
STRUCTURAL_DEPENDENCIES = {"engaged": "slip"}


def probe_output_dependencies(make_slave: Callable[[], object], catalogue) -> dict[str, list[str]]:
    """Each output's direct dependencies on the inputs, measured: at each of
    :data:`PROBE_POINTS` (those whose parameters the slave has) a fresh slave steps to the
    point, then each input is changed alone and the outputs read at the same communication
    point; an input on which an output moved at any point is one of its dependencies (FMI 2.0
    ModelStructure, sec. 4.4.8: a co-simulation output that depends only on the state gets
    none).  Returns output name -> input names (catalogue order)."""
    names = {v.name: v for v in catalogue}
    inputs = [v for v in catalogue if v.causality == "input"]
    outputs = [v for v in catalogue if v.causality == "output"]
    found: dict[str, set[str]] = {v.name: set() for v in outputs}
    for parameters, point_inputs, steps in PROBE_POINTS:
        if not set(parameters) <= set(names):
            continue
        slave = make_slave()
        for name, value in parameters.items():
            var = names[name]
            setter = slave.set_integer if var.kind == "Integer" else slave.set_real
            setter([var.value_reference], [value])
        slave.setup_experiment(0.0)
        slave.enter_initialization_mode()
        slave.exit_initialization_mode()
        given = {v.name: point_inputs.get(v.name, PROBE_INPUTS.get(v.name, 0.0))
                 for v in inputs}
        slave.set_real([v.value_reference for v in inputs], list(given.values()))
        t = 0.0
        for i in range(steps):  # the hub's time input follows the clock (the .ssp's)
            if "hub_time" in given:
                slave.set_real([names["hub_time"].value_reference], [t])
            if not slave.do_step(t, PROBE_STEP_S):
                raise RuntimeError(f"probe: step {i} at t = {t} s not taken")
            t += PROBE_STEP_S
        out_vrs = [v.value_reference for v in outputs]
        base = slave.get_real(out_vrs)
        for var in inputs:
            value = given[var.name]
            slave.set_real([var.value_reference], [value * 1.01 + 0.5])
            moved = slave.get_real(out_vrs)
            slave.set_real([var.value_reference], [value])
            for out, a, b in zip(outputs, base, moved, strict=True):
                if not (a == b or (math.isnan(a) and math.isnan(b))):
                    found[out.name].add(var.name)
    for name, like in STRUCTURAL_DEPENDENCIES.items():
        if name in found and like in found:
            found[name] |= found[like]
    order = [v.name for v in inputs]
    return {name: [i for i in order if i in deps] for name, deps in found.items()}


def complete_model_description(xml: bytes, catalogue, tool: str,
                               dependencies: dict[str, list[str]] | None = None,
                               parameter_set: str | None = None) -> bytes:
    """Add what pythonfmu 0.7 leaves out of modelDescription.xml (see the module docstring);
    ``dependencies``: each output's direct dependencies on the inputs
    (:func:`probe_output_dependencies`), declared in ModelStructure/Outputs (an empty list
    where it has none; without it FMI 2.0 reads "depends on every input") and, with every
    parameter added, in InitialUnknowns; ``parameter_set``: the name of the built-in parameter
    set, appended to the description with the one platform the FMU carries a binary for."""
    from lxml import etree

    root = etree.fromstring(xml)
    root.set("generationTool", tool)
    if parameter_set:
        root.set("description", f"{root.get('description', '').rstrip('. ')}. Built-in "
                 f"parameter set: {parameter_set}. Platform: {PLATFORM} only.")
    unit_defs = _unit_definitions(etree, catalogue)
    root.find("CoSimulation").addnext(unit_defs)
    type_defs = _type_definitions(etree, catalogue)
    if type_defs is not None:
        unit_defs.addnext(type_defs)
    by_name = {v.name: v for v in catalogue}
    outputs, index_of, parameters = [], {}, []
    for index, sv in enumerate(root.find("ModelVariables").findall("ScalarVariable"), start=1):
        var = by_name[sv.get("name")]
        _complete_variable(sv[0], var)
        index_of[var.name] = index
        if var.causality == "output":
            outputs.append((index, var.name))
        elif var.causality == "parameter":
            parameters.append(index)
    structure = root.find("ModelStructure")
    for old in (*structure.findall("Outputs"), *structure.findall("InitialUnknowns")):
        structure.remove(old)
    listed = etree.SubElement(structure, "Outputs")
    initial = etree.SubElement(structure, "InitialUnknowns")
    for index, name in outputs:  # every output is initial="calculated" (FMI 2.0 sec. 4.4.8)
        on_inputs = [] if dependencies is None else [index_of[i] for i in dependencies[name]]
        if dependencies is None:
            etree.SubElement(listed, "Unknown", index=str(index))
            etree.SubElement(initial, "Unknown", index=str(index))
            continue
        etree.SubElement(listed, "Unknown", index=str(index),
                         dependencies=" ".join(map(str, on_inputs)))
        etree.SubElement(initial, "Unknown", index=str(index),
                         dependencies=" ".join(map(str, sorted(on_inputs + parameters))))
    if not len(listed):
        structure.remove(listed)
    etree.indent(root, space="  ")
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


# ---------------------------------------------------------------------------------------------
# Building a project FMU
# ---------------------------------------------------------------------------------------------
def _rewrite_zip_member(fmu: Path, member: str, data: bytes) -> None:
    """Replace one file of the FMU (zip files cannot be edited in place): write, then rename."""
    tmp = fmu.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            dst.writestr(info.filename, data if info.filename == member else src.read(info))
    tmp.replace(fmu)


#: The kind of FMU the build functions make: ``self_contained`` (the default: its own Python
#: runtime in resources/python, docs/FMU.md "Self-contained FMU") or, when False, the small
#: environment-bound FMU that runs the Python environment of the build (``--environment-bound``).
BUILD_OPTIONS = {"self_contained": True}


def _install_binary(fmu: Path, model_identifier: str) -> str:
    """Replace pythonfmu's prebuilt Linux binary by the project's (fmu_src/c, compiled with the
    system C compiler) and record the build's Python environment in the resources; where no
    compiler exists pythonfmu's binary stays (reported).  Returns the note for generationTool."""
    fmu_binary = _import_fmu_module("fmu_binary")
    return fmu_binary.install_binary(fmu, model_identifier, exclude=BUILD_TREE,
                                     record=not BUILD_OPTIONS["self_contained"])


def _build_project_fmu(out_dir: Path, slave_file: Path, module, slave_class: str,
                       stage: Callable[[Path], list[Path]], catalogue=None,
                       parameter_set: str | None = None) -> Path:
    """Build one project FMU into ``out_dir`` (staged in a temporary folder, then moved; mode
    0644): pythonfmu with :data:`FMU_CAPABILITIES`, the files ``stage(folder)`` writes into
    ``folder`` and the shared modules in its resources, the project's binary, the completed
    modelDescription.xml (from ``catalogue``, default the slave's own: its start values are
    those the slave reads from the staged resources)."""
    from pythonfmu import FmuBuilder
    from pythonfmu import __version__ as pythonfmu_version

    import wetclutch_core

    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"{module.MODEL_IDENTIFIER}_build_") as tmp:
        staging = Path(tmp) / "resources"
        staging.mkdir()
        project_files = [*stage(staging), *SHARED_FMU_MODULES]
        built = Path(FmuBuilder.build_FMU(slave_file, dest=Path(tmp) / "out",
                                          project_files=project_files, **FMU_CAPABILITIES))
        if built.name != f"{module.MODEL_IDENTIFIER}.fmu":
            raise RuntimeError(f"pythonfmu built {built.name}, expected the model identifier "
                               f"{module.MODEL_IDENTIFIER!r}")
        binary = _install_binary(built, module.MODEL_IDENTIFIER)
        _import_fmu_module("fmu_binary").add_numba_cache(built, staging)
        runtime = None
        if BUILD_OPTIONS["self_contained"]:
            bundling = _import_fmu_module("runtime_bundle")
            runtime = bundling.prepare_runtime(built, slave_file.stem, slave_class, binary,
                                               exclude=BUILD_TREE)
            binary += f"; self-contained: own Python runtime {bundling.describe(runtime.report)}"
        slave = getattr(module, slave_class)(instance_name="build")
        tool = (f"wetclutch build_fmu.py (wetclutch_core {wetclutch_core.__version__}, "
                f"PythonFMU {pythonfmu_version}, {binary})")
        with zipfile.ZipFile(built) as zf:
            xml = zf.read("modelDescription.xml")
        if parameter_set is None:
            from wetclutch_core.parameters import default_parameter_set_name

            parameter_set = default_parameter_set_name()
        dependencies = probe_output_dependencies(
            lambda: getattr(module, slave_class)(instance_name="probe"), slave.catalogue)
        xml = complete_model_description(xml, catalogue or slave.catalogue, tool,
                                         dependencies, parameter_set)
        if runtime is not None:  # one rewrite of the large archive
            bundling.add_runtime(built, runtime, {"modelDescription.xml": xml})
        else:
            _rewrite_zip_member(built, "modelDescription.xml", xml)
        target = out_dir / built.name
        shutil.move(str(built), target)
        target.chmod(0o644)
    return target


def _core_files_needed() -> list[str]:
    """The wetclutch_core modules the FMUs load, found in a clean interpreter: those the
    clutch slave imports and the drivetrain's kernels (the two FMUs bundle the same core, so
    that in one process either can load it first and both find their modules)."""
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import wetclutch_fmu_slave; "
            "import wetclutch_core.shaft_kernel; "
            "import wetclutch_core_locator as loc; print('\\n'.join(loc.core_module_files()))")
    done = subprocess.run([sys.executable, "-c", code, str(FMU_SRC)], capture_output=True,
                          text=True, check=True)
    return [line for line in done.stdout.splitlines() if line.strip()]


def _stage_core(staging: Path) -> list[Path]:
    """The core locator, a bundled copy of the wetclutch_core modules the FMUs load (with
    numba's warm cache) and the parameter sets, and their list and source digest, so that a
    slave can tell whether the installed package has the same sources (then it is used: its
    numba cache is warm).  The same in the clutch and the drivetrain FMU."""
    import wetclutch_core

    locator = _import_fmu_module("wetclutch_core_locator")
    core_dir = Path(wetclutch_core.__file__).resolve().parent
    files = _core_files_needed()
    bundle = staging / locator.CORE_BUNDLE / "wetclutch_core"
    for rel in files + [p.relative_to(core_dir).as_posix()
                        for p in (core_dir / "parameter_sets").glob("*.toml")]:
        (bundle / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(core_dir / rel, bundle / rel)
    digest = locator.core_source_digest(core_dir, files)
    _import_fmu_module("fmu_binary").warm_bundled_core(
        bundle.parent, digest, locator,
        cpu_name="generic" if BUILD_OPTIONS["self_contained"] else None)
    manifest = staging / locator.CORE_MANIFEST
    manifest.write_text(json.dumps({
        "package": "wetclutch_core", "version": wetclutch_core.__version__, "files": files,
        "source_sha256": digest}, indent=2) + "\n", encoding="utf-8")
    return [CORE_LOCATOR, bundle.parent, manifest]


def _stage_clutch_resources(staging: Path) -> list[Path]:
    """Files that go into the clutch FMU's resources/ beside the slave module: the core
    (:func:`_stage_core`) and the default parameter set, so the runtime start values are those
    in modelDescription.xml."""
    from wetclutch_core.parameters import to_toml

    slave_module = _import_fmu_module("wetclutch_fmu_slave")
    files = _stage_core(staging)
    params_file = staging / slave_module.DEFAULT_PARAMETERS_FILE
    params_file.write_text(to_toml(slave_module.default_parameters(),
                                   {"name": "wetclutch FMU start values"},
                                   "Start values of the wetclutch FMU (written by build_fmu.py)"),
                           encoding="utf-8")
    sources_file = staging / slave_module.PARAMETER_SOURCES_FILE
    sources_file.write_text(json.dumps(clutch_parameter_sources(), indent=1) + "\n",
                            encoding="utf-8")
    return [*files, params_file, sources_file, *CLUTCH_SLAVE_PARTS]


def clutch_parameter_sources(hub: bool = False) -> dict[str, str]:
    """field -> where the clutch FMU's start value comes from: the default set's sources
    ("fitted by ..." for a fitted value); ``hub``: the coupled system's hub values replace
    the shaft's (``driveline.clutch_hub_values``)."""
    from wetclutch_core.parameters import parameter_sources

    sources = parameter_sources(None)
    if hub:
        from wetclutch_core.cosim.driveline import clutch_hub_values

        sources.update({name: "the hub of the coupled system (wetclutch_core.cosim.driveline."
                              "clutch_hub_values)" for name in clutch_hub_values()})
    return sources


def _stage_json(module, content: dict) -> Callable[[Path], list[Path]]:
    """A staging function writing ``content`` as ``module.DEFAULTS_FILE``."""
    def stage(staging: Path) -> list[Path]:
        path = staging / module.DEFAULTS_FILE
        path.write_text(json.dumps(content, indent=2) + "\n", encoding="utf-8")
        return [path]

    return stage


def build_clutch_fmu(out_dir: Path) -> Path:
    """Build ``wetclutch.fmu`` into ``out_dir``."""
    return _build_project_fmu(out_dir, CLUTCH_SLAVE, _import_fmu_module("wetclutch_fmu_slave"),
                              "WetClutchSlave", _stage_clutch_resources)


def system_clutch_start_values():
    """(parameters, FMU parameters) of the clutch as the coupled system of the .ssp uses it:
    the default set with the shaft replaced by the hub (``driveline.clutch_hub_values``) and
    the load-torque shaft mode (``ssp_package.SYSTEM_CLUTCH_FMU_PARAMETERS``): the values the
    ssd binds, so that a master that applies no binding runs the same system."""
    from wetclutch_core.cosim.driveline import clutch_hub_values
    from wetclutch_core.cosim.ssp_package import SYSTEM_CLUTCH_FMU_PARAMETERS

    slave_module = _import_fmu_module("wetclutch_fmu_slave")
    params = slave_module.default_parameters().replace(**clutch_hub_values())
    return params, dict(SYSTEM_CLUTCH_FMU_PARAMETERS)


def build_system_clutch_fmu(out_dir: Path) -> Path:
    """Build the clutch FMU of the .ssp into ``out_dir``: ``wetclutch.fmu`` whose start values
    are the coupled system's (:func:`system_clutch_start_values`), written into its
    modelDescription.xml and into the resources the slave reads them from."""
    from wetclutch_core.parameters import to_toml

    slave_module = _import_fmu_module("wetclutch_fmu_slave")
    params, fmu_parameters = system_clutch_start_values()

    def stage(staging: Path) -> list[Path]:
        files = _stage_clutch_resources(staging)
        (staging / slave_module.DEFAULT_PARAMETERS_FILE).write_text(
            to_toml(params, {"name": "wetclutch FMU start values (coupled system)"},
                    "Start values of the clutch of WetClutchDrivetrain.ssp (build_fmu.py)"),
            encoding="utf-8")
        extra = staging / slave_module.FMU_PARAMETERS_FILE
        extra.write_text(json.dumps(fmu_parameters, indent=2) + "\n", encoding="utf-8")
        (staging / slave_module.PARAMETER_SOURCES_FILE).write_text(
            json.dumps(clutch_parameter_sources(hub=True), indent=1) + "\n", encoding="utf-8")
        from wetclutch_core.cosim.stability import default_step_limits

        limit = staging / slave_module.COUPLING_FILE  # the clutch refuses larger steps too
        limit.write_text(json.dumps({"max_step_load_torque": default_step_limits()[
            "max_step_hub_model"]}, indent=2) + "\n", encoding="utf-8")
        return [*files, extra, limit]

    from wetclutch_core.parameters import default_parameter_set_name

    return _build_project_fmu(out_dir, CLUTCH_SLAVE, slave_module, "WetClutchSlave", stage,
                              slave_module.build_catalogue(
                                  params, fmu_parameters,
                                  sources=clutch_parameter_sources(hub=True)),
                              f"{default_parameter_set_name()} with the coupled system's hub "
                              "(driveline.clutch_hub_values, shaft_mode = 2)")


def build_drivetrain_fmu(out_dir: Path) -> Path:
    """Build ``drivetrain_inertia.fmu`` (compliant shaft + load) into ``out_dir``: its shaft
    parameters declared by wetclutch_core.cosim.driveline, start values from the default clutch
    set; the core (:func:`_stage_core`: its numba kernels, ``shaft_kernel.py``, are the
    step) and, for a plain-Python step without the package, its step control beside it."""
    from wetclutch_core.cosim.driveline import drivetrain_declarations
    from wetclutch_core.parameters import load_parameters

    module = _import_fmu_module("drivetrain_inertia_slave")
    write_defaults = _stage_json(module, drivetrain_declarations(load_parameters()))

    def stage(staging: Path) -> list[Path]:
        from wetclutch_core import step_control as source
        from wetclutch_core.cosim.stability import default_step_limits

        step_control = staging / STEP_CONTROL_MODULE
        shutil.copy2(source.__file__, step_control)
        limits = staging / module.COUPLING_FILE  # the steps the coupling is stable at
        limits.write_text(json.dumps(default_step_limits(), indent=2) + "\n", encoding="utf-8")
        return [*write_defaults(staging), step_control, limits, *_stage_core(staging)]

    return _build_project_fmu(out_dir, DRIVETRAIN_SLAVE, module, "DrivetrainInertiaSlave", stage)


def build_profile_fmu(out_dir: Path) -> Path:
    """Build ``pressure_profile.fmu`` (the paper's control-pressure trapezoid)."""
    from wetclutch_core.cosim.driveline import paper_profile

    module = _import_fmu_module("pressure_profile_slave")
    return _build_project_fmu(out_dir, PROFILE_SLAVE, module, "PressureProfileSlave",
                              _stage_json(module, paper_profile()))


def build_ssp(out_dir: Path) -> Path:
    """Pack ``WetClutchDrivetrain.ssp`` from the profile and drivetrain FMUs already built in
    out_dir and the clutch of the coupled system (:func:`build_system_clutch_fmu`: its start
    values are the bound set's, so masters that apply no binding, ecos ``init()`` and
    ``fmpy.ssp.simulate_ssp``, run the system as designed)."""
    from wetclutch_core.cosim.ssp_package import CLUTCH, COMPONENT_FMUS, SSP_FILE, pack_ssp

    fmus = {name: out_dir / fmu for name, fmu in COMPONENT_FMUS.items()}
    with tempfile.TemporaryDirectory(prefix="ssp_clutch_") as tmp:
        fmus[CLUTCH] = build_system_clutch_fmu(Path(tmp))
        return pack_ssp(out_dir / SSP_FILE, fmus)


# ---------------------------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------------------------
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


def simulate_reference(fmu: Path):
    """The FMU on the paper scenario (fmpy, inputs from ``REFERENCE_INPUT``, 5 ms output)."""
    import numpy as np
    from fmpy import simulate_fmu

    source = REFERENCE_INPUT
    if not source.is_file():  # installed without the checkout's ssp/: the same table, generated
        import io

        from wetclutch_core.cosim.ssp_package import scenario_input_table
        from wetclutch_core.parameters import load_parameters

        source = io.BytesIO(scenario_input_table(load_parameters()))
    inputs = np.genfromtxt(source, delimiter=",", names=True)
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


def _validate_fmu(fmu: Path, *runs: Callable[[Path], list[str]]) -> list[str]:
    """fmpy's validation (it includes its own XSD check), the XSD explicitly, then each run in
    order as long as nothing was found."""
    from fmpy.validation import validate_fmu

    problems = [f"fmpy: {p}" for p in validate_fmu(str(fmu))]
    problems += validate_xsd(fmu)
    for run in runs:
        if problems:
            break
        problems += run(fmu)
    return problems


def validate_clutch_fmu(fmu: Path) -> list[str]:
    """Validation, the XSD, a smoke run, the reference result's tolerance band."""
    return _validate_fmu(fmu, smoke_simulate, reference_problems)


def validate_drivetrain_fmu(fmu: Path) -> list[str]:
    """Validation, the XSD, then a smoke run (like the clutch)."""
    return _validate_fmu(fmu, smoke_simulate_drivetrain)


def validate_profile_fmu(fmu: Path) -> list[str]:
    """Validation, the XSD, then a smoke run."""
    return _validate_fmu(fmu, smoke_simulate_profile)


def validate_ssp(ssp: Path) -> list[str]:
    """SSP 1.0 schemas, read back by fmpy.ssp, connectors/parameters against the FMUs."""
    from wetclutch_core.cosim.ssp_package import validate_ssp as validate_package

    return validate_package(ssp)


# ---------------------------------------------------------------------------------------------
# The variable table of docs/FMU.md
# ---------------------------------------------------------------------------------------------
def _array_ranges(catalogue) -> list[str]:
    """``name[first..last]`` of every array variable of the catalogue, in its order."""
    indices: dict[str, list[str]] = {}
    for var in catalogue:
        stem, bracket, index = var.name.partition("[")
        if bracket:
            indices.setdefault(stem, []).append(index.rstrip("]"))
    return [f"`{stem}[{i[0]}..{i[-1]}]`" for stem, i in indices.items()]


def _fmu_row(var, description: str | None = None) -> str:
    kind = var.declared_type.name if var.kind == "Enumeration" else var.kind
    if var.kind == "Integer" and var.min is not None and var.max is not None \
            and var.min != var.max:
        kind = f"Integer {var.min}..{var.max}"
    text = (description or var.description).replace("|", "\\|")
    return (f"| `{var.name}` | {var.causality}, {var.variability} | {kind} | {var.unit or ''} | "
            f"{var.display_unit or ''} | {text} |")


def variable_table(catalogue, n_pairs: int) -> str:
    """The docs' variable table (Markdown): the clutch's inputs and outputs from
    ``interface.variable_table_markdown``, the array ranges of this build, then what the FMU
    adds: its own parameters, the model parameters (the Real ones in one row), derived
    outputs; every row from the FMU's catalogue."""
    from wetclutch_core.interface import variable_table_markdown

    lines = [variable_table_markdown(n_pairs),
             f"Arrays for n_pairs = {n_pairs}: {', '.join(_array_ranges(catalogue))}.", "",
             "| variable | causality, variability | type | unit | display unit | description |",
             "| --- | --- | --- | --- | --- | --- |"]
    model_reals = [v for v in catalogue if getattr(v, "field", None) and v.kind == "Real"]
    for var in catalogue:
        if var.causality == "parameter" and var not in model_reals:
            lines.append(_fmu_row(var))
    variabilities = " or ".join(sorted({v.variability for v in model_reals}))
    lines.append(f"| (the others) | parameter, {variabilities} | Real | SI | "
                 f"{', '.join(sorted({v.display_unit for v in model_reals if v.display_unit}))} "
                 "| every other field of `ClutchParameters` (`parameters.fields_info()`): its "
                 "description and source, bounds as min/max; `wetclutch params` lists them |")
    for var in catalogue:
        if var.causality == "output" and getattr(var, "output_index", None) is None:
            lines.append(_fmu_row(var))
    return "\n".join(lines) + "\n"


def docs_with_variable_table(text: str, table: str) -> str:
    """``text`` with the block between :data:`DOCS_BEGIN` and :data:`DOCS_END` replaced."""
    head, begin, rest = text.partition(DOCS_BEGIN + "\n")
    _, end, tail = rest.partition(DOCS_END)
    if not begin or not end:
        raise ValueError(f"docs/FMU.md has no block between {DOCS_BEGIN!r} and {DOCS_END!r}")
    return head + begin + table + end + tail


def current_variable_table() -> str:
    """The table of the clutch FMU that this checkout builds."""
    slave_module = _import_fmu_module("wetclutch_fmu_slave")
    params = slave_module.default_parameters()
    return variable_table(slave_module.build_catalogue(params), params.n_pairs)


def docs_are_stale(path: Path = DOCS_FMU) -> bool:
    """True when the variable table in ``path`` differs from :func:`current_variable_table`."""
    text = path.read_text(encoding="utf-8")
    return docs_with_variable_table(text, current_variable_table()) != text


def update_docs(path: Path = DOCS_FMU) -> Path:
    """Regenerate the variable table in ``path`` (atomically)."""
    from wetclutch_core.io import write_text_atomic

    text = path.read_text(encoding="utf-8")
    write_text_atomic(path, docs_with_variable_table(text, current_variable_table()))
    return path


# ---------------------------------------------------------------------------------------------
# The build
# ---------------------------------------------------------------------------------------------
BUILD_STEPS: tuple[BuildStep, ...] = (
    BuildStep("wetclutch.fmu", build_clutch_fmu, validate_clutch_fmu),
    BuildStep("drivetrain_inertia.fmu", build_drivetrain_fmu, validate_drivetrain_fmu),
    BuildStep("pressure_profile.fmu", build_profile_fmu, validate_profile_fmu),
    BuildStep("WetClutchDrivetrain.ssp", build_ssp, validate_ssp),
)


def build_all(out_dir: Path = DEFAULT_OUT, steps=None,
              report: Callable[[str], None] = print,
              self_contained: bool | None = None) -> tuple[list[Path], list[str]]:
    """Run every build step (``steps``, default :data:`BUILD_STEPS`) into ``out_dir``; return
    (artefacts, problems of all of them).  ``self_contained``: the kind of FMU (default
    :data:`BUILD_OPTIONS`)."""
    saved = dict(BUILD_OPTIONS)
    if self_contained is not None:
        BUILD_OPTIONS["self_contained"] = self_contained
    artefacts, problems = [], []
    try:
        for step in steps or BUILD_STEPS:
            path = step.build(Path(out_dir))
            found = step.validate(path)
            artefacts.append(path)
            problems += [f"{step.name}: {p}" for p in found]
            state = "valid" if not found else f"{len(found)} problem(s)"
            report(f"{step.name}: {path} ({state}, {path.stat().st_size / 1e6:.1f} MB)")
            for p in found:
                report(f"  - {p}")
    finally:
        BUILD_OPTIONS.update(saved)
    return artefacts, problems


def missing_fmu_extra() -> list[str]:
    """The modules of the ``[fmu]`` extra (fmpy, lxml) that are not installed."""
    import importlib.util

    return [name for name in ("fmpy", "lxml") if importlib.util.find_spec(name) is None]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help="output folder (default: dist/)")
    parser.add_argument("--update-reference", action="store_true",
                        help=f"rewrite {REFERENCE_RESULT.relative_to(ROOT)} from the new "
                             "wetclutch.fmu (after a deliberate change of the model)")
    parser.add_argument("--environment-bound", action="store_true",
                        help="build the small environment-bound FMUs, which run the Python "
                             "environment of this build (it must stay where it is) instead "
                             "of carrying their own runtime (docs/FMU.md)")
    parser.add_argument("--update-docs", action="store_true",
                        help=f"regenerate the variable table of {DOCS_FMU.relative_to(ROOT)} "
                             "(no build, unless --update-reference is also given)")
    args = parser.parse_args(argv)
    missing = missing_fmu_extra()
    if missing:  # before any work: the build validates with fmpy and lxml
        parser.error(f"building and validating the FMUs needs {' and '.join(missing)}, which "
                     f"{'is' if len(missing) == 1 else 'are'} not installed: pip install "
                     "'wetclutch[fmu]' (the [fmu] extra)")
    if args.update_docs:
        print(f"variable table -> {update_docs()}")
        if not args.update_reference:
            return 0
    from wetclutch_core.commands.args import output_folder_problems

    bad = output_folder_problems(str(args.out), "--out")
    if bad:  # before any build: an existing file, or a folder nothing can be written in
        parser.error("; ".join(bad))
    BUILD_OPTIONS["self_contained"] = not args.environment_bound
    if args.update_reference:
        fmu = build_clutch_fmu(args.out)
        print(f"reference result -> {write_reference(fmu)}")
    _, problems = build_all(args.out)
    return min(len(problems), 125)


if __name__ == "__main__":
    sys.exit(main())
