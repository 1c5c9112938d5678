"""The coupled system as read from an .ssp: components, connections, parameter values.

:func:`read_system` reads the package with fmpy's schema-validated ``read_ssd`` and this
project's master annotation; it extracts the FMUs into a work folder that
:meth:`SystemDescription.close` removes.  ParameterBindings are read on the components (the
only place libcosim and ecos read them, wetclutch_core.cosim.ssp_package); a binding with
names prefixed ``component.`` on the system still applies to the named component.
"""

from __future__ import annotations

import math
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path


class CosimError(RuntimeError):
    """A co-simulation that cannot be set up or run (says what, where and when)."""


@dataclass
class ParameterValue:
    """One SSP parameter value as written (typed text, optional unit)."""

    type: str  # Real | Integer | Boolean | Enumeration | String
    value: str
    unit: str | None = None


@dataclass
class SystemDescription:
    """What the master needs from an .ssp; FMUs extracted to ``workdir``."""

    path: Path
    workdir: Path
    components: list[tuple[str, Path]]  # (name, extracted FMU file) in ssd order
    connections: list[tuple[str, str, str, str]]  # start element, connector, end ...
    parameters: dict[str, dict[str, ParameterValue]]  # component -> variable -> value
    parameter_set: str
    stop_time: float
    method: str
    step: float
    tear: tuple[str, str] | None
    ignored_parameters: list[str] = field(default_factory=list)
    #: The set the ssd's own ParameterBindings name (what libcosim and ecos apply); differs
    #: from ``parameter_set`` when read_system was given another one.
    bound_parameter_set: str = ""

    def close(self) -> None:
        shutil.rmtree(self.workdir, ignore_errors=True)

    def __enter__(self) -> SystemDescription:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def component_path(self, name: str) -> Path:
        return dict(self.components)[name]

    def source_of(self, element: str, connector: str) -> tuple[str, str] | None:
        """The (element, connector) feeding an input, or None."""
        for s_el, s_c, e_el, e_c in self.connections:
            if (e_el, e_c) == (element, connector):
                return s_el, s_c
        return None

    def real(self, component: str, name: str, default: float = math.nan) -> float:
        """A bound Real parameter value (``default`` when the set does not bind it)."""
        value = self.parameters.get(component, {}).get(name)
        return float(value.value) if value is not None else default


def _add_values(params: dict, ignored: list[str], parameter_set, component: str | None) -> None:
    """Add one fmpy ParameterSet: names are unprefixed when ``component`` is given."""
    for p in parameter_set.parameters:
        comp, var = (component, p.name) if component else p.name.partition(".")[::2]
        if comp not in params or not var:
            ignored.append(p.name)
            continue
        params[comp][var] = ParameterValue(p.type, p.value, p.unit)


def _add_ssv(params: dict, path: Path) -> None:
    """The values of a system-level .ssv over ``params``; CosimError naming the file and every
    name whose component the system does not have."""
    from fmpy.ssp.ssd import read_ssv

    if not path.is_file():
        raise CosimError(f"--ssv {str(path)!r}: no such file")
    try:
        pset = read_ssv(str(path))
    except Exception as exc:
        raise CosimError(f"--ssv {str(path)!r}: not a valid SSP 1.0 parameter set ({exc})") \
            from None
    unknown: list[str] = []
    _add_values(params, unknown, pset, None)
    if unknown:
        raise CosimError(f"--ssv {str(path)!r}: {', '.join(unknown)} name no component of the "
                         f"system (names are component.variable; components: "
                         f"{', '.join(params)})")


def _annotation(root) -> tuple[str, float, tuple[str, str] | None]:
    """(method, step, tear) from this project's master annotation (defaults without it)."""
    from wetclutch_core.cosim.ssp_package import COSIM_ANNOTATION_TYPE, COSIM_NS, NS

    method, step, tear = "gauss-seidel", 1e-3, None
    for note in root.iterfind("ssd:System/ssd:Annotations/ssc:Annotation", NS):
        conf = note.find(f"{{{COSIM_NS}}}CoSimulation")
        if note.get("type") == COSIM_ANNOTATION_TYPE and conf is not None:
            method = conf.get("method", method)
            step = float(conf.get("stepSize", step))
            if conf.get("tearVariable"):
                element, _, connector = conf.get("tearVariable").partition(".")
                tear = (element, connector)
    return method, step, tear


def read_system(ssp: Path, parameter_set: str | None = None,
                ssv: str | Path | None = None) -> SystemDescription:
    """Read an .ssp: fmpy's ``read_ssd`` (schema-validated) + this project's annotation.

    ``parameter_set`` replaces each component's binding by
    ``resources/<parameter_set>/<component>.ssv`` of the package; ``ssv``, a system-level
    parameter set outside it (names ``component.variable``, as ``wetclutch optimize``'s
    ``best_profile.ssv``), then sets its values over the bound ones.
    """
    from fmpy.ssp.ssd import read_ssd, read_ssv
    from lxml import etree

    from wetclutch_core.cosim.ssp_package import NS, SSD_FILE, binding_source

    ssp = Path(ssp)
    if not ssp.is_file():
        raise CosimError(f"no SSP file at {ssp}: build it with `python build_fmu.py` "
                         "(-> dist/WetClutchDrivetrain.ssp) or pass --ssp FILE")
    try:
        ssd = read_ssd(str(ssp))
        with zipfile.ZipFile(ssp) as zf:
            root = etree.fromstring(zf.read(SSD_FILE))
            members = set(zf.namelist())
    except Exception as exc:
        raise CosimError(f"{ssp}: not a readable SSP 1.0 package ({exc})") from None
    comps = [c for c in ssd.system.elements if hasattr(c, "source")]
    for c in comps:
        if c.source not in members:
            raise CosimError(f"{ssp}: component {c.name} references {c.source}, not in the file")
    params: dict[str, dict[str, ParameterValue]] = {c.name: {} for c in comps}
    ignored: list[str] = []
    for b in ssd.system.parameterBindings:
        for ps in b.parameterValues:
            _add_values(params, ignored, ps, None)
    set_name = bound = "(start values)"
    for c in comps:
        for b in c.parameterBindings:
            bound = next((ps.name for ps in b.parameterValues if ps.name), bound)
        if parameter_set is not None:
            resource = binding_source(parameter_set, c.name)
            if resource not in members:
                available = sorted({m.split("/")[1] for m in members if m.count("/") == 2
                                    and m.endswith(".ssv")})
                raise CosimError(f"parameter set {parameter_set!r} is not in {ssp.name}; "
                                 f"available: {', '.join(available) or 'none'}")
            _add_values(params, ignored, read_ssv(str(ssp), resource=resource), c.name)
            set_name = parameter_set
            continue
        for b in c.parameterBindings:
            for ps in b.parameterValues:
                _add_values(params, ignored, ps, c.name)
                set_name = ps.name or set_name
    if ssv is not None:
        _add_ssv(params, Path(ssv))
    experiment = root.find("ssd:DefaultExperiment", NS)
    stop = float(experiment.get("stopTime")) if experiment is not None and \
        experiment.get("stopTime") else 1.0
    method, step, tear = _annotation(root)
    connections = [(c.startElement or "", c.startConnector, c.endElement or "", c.endConnector)
                   for c in ssd.system.connections]
    workdir = Path(tempfile.mkdtemp(prefix="wetclutch_cosim_"))
    try:
        with zipfile.ZipFile(ssp) as zf:
            extracted = []
            for c in comps:
                target = workdir / Path(c.source).name
                target.write_bytes(zf.read(c.source))
                extracted.append((c.name, target))
    except Exception:
        shutil.rmtree(workdir, ignore_errors=True)
        raise
    return SystemDescription(ssp, workdir, extracted, connections, params, set_name, stop,
                             method, step, tear, ignored, bound)
