"""Build-time: the relocatable CPython runtime a self-contained FMU carries in its resources.

A self-contained FMU (the default of ``build_fmu.py``; docs/FMU.md, "Self-contained FMU") runs
on a Linux x86_64 host that has nothing but the C library: its ``resources/python/`` is a
CPython prefix made of

- the shared libpython of the build's interpreter (stripped),
- the standard-library modules the FMU imports, each as its source and a byte-compiled file
  whose validity is not checked against the source's time stamp (``unchecked-hash`` pycs, PEP
  552: the extracted FMU's files get new time stamps, and a time-stamped pyc would then be
  recompiled in memory at every start),
- the site-packages modules it imports (numpy, numba, llvmlite, pythonfmu and what they load),
- every shared library those load that is not part of the C library (``lib/``: libffi,
  libstdc++, libz, numpy's OpenBLAS, ...), stripped.

*What is imported* is measured, not listed: :func:`trace_imports` runs the slave in a child
interpreter of the build through a typical FMU life (instantiate, initialise, steps, a refused
value, FMU state saved, serialised and restored, terminate, a formatted traceback, one small
numba compilation so that the compiler's own modules are included should a kernel ever have to
compile), and records ``sys.modules`` and the shared objects in ``/proc/self/maps``.  Only those
files are shipped (:func:`assemble_runtime`).

The FMU binary (fmu_src/c/python_runtime.c) loads that libpython with ``dlmopen`` in a link-map
namespace of its own, so it never meets a host's libpython (a Python host of any version), and
starts it isolated with its home in the resources: nothing outside the FMU is read, and the
build machine's paths appear nowhere (the record, ``python_environment.txt``, holds paths
relative to the resources folder; :func:`bundled_environment_record`).
"""

from __future__ import annotations

import json
import os
import py_compile
import shutil
import subprocess
import sys
import sysconfig
from dataclasses import dataclass, field
from pathlib import Path

#: Folder inside resources/ that is the bundled prefix.
RUNTIME_FOLDER = "python"
#: The start-up module the binary imports first in the bundled runtime (fmu_src/).
BOOT_MODULE = "wetclutch_runtime_boot"
#: The Python C API symbols of the bundled libpython, one a line: the boot module registers
#: them with LLVM so that compiled code binds to this libpython, never to a host's.
SYMBOLS_FILE = "libpython_symbols.txt"
#: The functions of libm, one a line (registered with LLVM likewise).
LIBM_SYMBOLS_FILE = "libm_symbols.txt"
#: Libraries of the C library: the host provides them (glibc).  Everything else is shipped.
HOST_LIBRARIES = ("libc.so", "libm.so", "libpthread.so", "libdl.so", "librt.so", "libutil.so",
                  "libresolv.so", "ld-linux", "linux-vdso", "libmvec.so", "libcrypt.so")
#: Top-level site-packages names never shipped: the project's own package (the FMU bundles its
#: core in resources/), installer hooks, and what the trace sees imported but no run path
#: needs: scipy (numba imports it only to check its version, and goes on without it: 38 MB)
#: and PyYAML (numba's reader of a .numba_config.yaml in the current folder: a host's file
#: must not change the FMU).
NOT_SHIPPED = ("wetclutch_core", "__editable__", "_distutils_hack", "distutils-precedence",
               "scipy", "yaml", "_yaml")
#: Always shipped, whatever the trace saw: the codecs are looked up by name at run time.
ALWAYS_STDLIB_PACKAGES = ("encodings",)
#: Extension modules of lib-dynload never shipped: OpenSSL's (_hashlib, _ssl and libcrypto)
#: crashes in a second link-map namespace when the host has loaded its own (measured: a
#: Python 3.12 host, SIGSEGV in CRYPTO_THREAD_read_lock); hashlib then uses CPython's own
#: implementations, which are shipped instead (:data:`ALWAYS_EXTENSIONS`).
NEVER_EXTENSIONS = ("_hashlib.", "_ssl.")
ALWAYS_EXTENSIONS = ("_sha256.", "_sha512.", "_sha1.", "_md5.", "_blake2.", "_sha3.")

TRACE_DRIVER = r'''
import json, sys, traceback
resources, module_name, class_name, out = sys.argv[1:5]
sys.path.insert(0, resources)
import importlib, inspect
import wetclutch_runtime_boot  # what the binary imports first
module = importlib.import_module(module_name)
cls = getattr(module, class_name)
slave = cls(instance_name="trace", resources=resources, visible=False)
slave.setup_experiment(0.0, None, None)
slave.enter_initialization_mode()
slave.exit_initialization_mode()
vrs = sorted(slave.vars)
reals = [vr for vr in vrs if type(slave.vars[vr]).__name__ == "Real"]
for k in range(5):
    slave.do_step(k * 1e-3, 1e-3)
    slave.get_real(reals)
state = slave._get_fmu_state()
blob = cls._fmu_state_to_bytes(state)
slave._set_fmu_state(cls._fmu_state_from_bytes(blob))
inputs = [vr for vr in reals if slave.vars[vr].causality.name == "input"]
if inputs:
    try:
        slave.set_real(inputs[:1], [float("nan")])
    except Exception:
        pass
    slave.do_step(5e-3, 1e-3)
try:
    slave.set_real([max(vrs) + 1000], [1.0])
except Exception:
    traceback.format_exc()
slave.terminate()
try:
    raise ValueError("trace")
except ValueError:
    traceback.format_exc()
import numba
numba.njit(cache=False)(lambda x: x * 2.0 + 1.0)(3.0)
modules = sorted({m.__file__ for m in list(sys.modules.values())
                  if getattr(m, "__file__", None)})
libraries = set()
with open("/proc/self/maps") as maps:
    for line in maps:
        parts = line.split()
        if len(parts) >= 6 and ".so" in parts[5]:
            libraries.add(parts[5])
with open(out, "w") as f:
    json.dump({"modules": modules, "libraries": sorted(libraries)}, f)
'''


@dataclass
class RuntimeReport:
    """What :func:`assemble_runtime` shipped: bytes by part and files counted."""

    parts: dict[str, int] = field(default_factory=dict)
    files: int = 0

    def add(self, part: str, size: int) -> None:
        self.parts[part] = self.parts.get(part, 0) + size
        self.files += 1


def libpython() -> Path:
    """The build interpreter's shared libpython; a clear error if it has none."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        raise RuntimeError(f"{sys.executable} is a statically linked Python: a self-contained "
                           "FMU needs a Python built with --enable-shared (e.g. pyenv with "
                           "PYTHON_CONFIGURE_OPTS=--enable-shared), or build the "
                           "environment-bound FMU (build_fmu.py --environment-bound)")
    libdir = Path(sysconfig.get_config_var("LIBDIR") or "")
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name and (libdir / name).is_file():
            return (libdir / name).resolve()
    raise RuntimeError(f"the shared libpython of {sys.executable} was not found in {libdir}")


def trace_imports(resources: Path, module_name: str, class_name: str) -> dict[str, list[str]]:
    """Run the slave of the staged ``resources`` through :data:`TRACE_DRIVER` in a child
    interpreter of this build (isolated: ``-I``); returns ``{"modules", "libraries"}``."""
    out = resources.parent / f"trace_{module_name}.json"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "PYTHON"))}
    env["WETCLUTCH_FMU_TRACE"] = "1"
    done = subprocess.run([sys.executable, "-I", "-c", TRACE_DRIVER, str(resources),
                           module_name, class_name, str(out)], capture_output=True, text=True,
                          env=env, timeout=1800)
    if done.returncode != 0:
        raise RuntimeError(f"tracing the imports of {module_name} failed:\n"
                           f"{done.stderr.strip()[-3000:]}")
    trace = json.loads(out.read_text(encoding="utf-8"))
    out.unlink()
    return trace


def _is_host_library(path: str) -> bool:
    return any(Path(path).name.startswith(prefix) for prefix in HOST_LIBRARIES)


def _library_dependencies(library: Path) -> list[Path]:
    """The shared objects ``library`` needs (``ldd``) that the C library does not provide."""
    done = subprocess.run(["ldd", str(library)], capture_output=True, text=True)
    found = []
    for line in done.stdout.splitlines():
        if "=>" in line:
            target = line.split("=>", 1)[1].split("(")[0].strip()
            if target and target != "not found" and not _is_host_library(target):
                found.append(Path(target).resolve())
    return found


def _strip(path: Path) -> None:
    """strip --strip-unneeded (debug and local symbols only: the dynamic table stays), kept
    only if the stripped file still loads (:func:`_loads`): strip breaks libraries that
    auditwheel's patchelf rewrote ("ELF load command address/offset not page-aligned")."""
    strip = shutil.which("strip")
    if not strip:
        return
    stripped = path.with_name(path.name + ".stripped")
    done = subprocess.run([strip, "--strip-unneeded", "-o", str(stripped), str(path)],
                          capture_output=True)
    if done.returncode == 0 and _loads(stripped):
        stripped.replace(path)
    else:
        stripped.unlink(missing_ok=True)


def _loads(library: Path) -> bool:
    """True if a child interpreter of this build can dlopen ``library``."""
    code = ("import ctypes, sys\ntry:\n    ctypes.CDLL(sys.argv[1])\nexcept OSError as e:\n"
            "    sys.exit(str(e))")
    done = subprocess.run([sys.executable, "-I", "-c", code, str(library)],
                          capture_output=True, text=True)
    return done.returncode == 0 or "not page-aligned" not in done.stderr


@dataclass(frozen=True)
class RuntimeLayout:
    """Where a file of the build's Python goes in the runtime: ``site`` (the build's
    site-packages, None without one) maps to ``site_target``, ``stdlib`` to
    ``stdlib_target``."""

    site: Path | None
    stdlib: Path
    site_target: Path
    stdlib_target: Path

    def place(self, source: Path, outside: tuple[Path, str] | None = None
              ) -> tuple[Path, str] | None:
        """(target, the report's part) of the resolved file ``source``: below site-packages
        (part ``site-packages/TOP``; None for a package of :data:`NOT_SHIPPED`), below the
        standard library (part ``lib-dynload`` for a shared object, else ``stdlib``), or
        ``outside`` for any other file (None: not a runtime file)."""
        if self.site is not None and source.is_relative_to(self.site):
            relative = source.relative_to(self.site)
            top = relative.parts[0]
            if top.startswith(NOT_SHIPPED):
                return None
            return self.site_target / relative, f"site-packages/{top}"
        if source.is_relative_to(self.stdlib):
            shared = source.suffix == ".so" or ".so." in source.name
            return (self.stdlib_target / source.relative_to(self.stdlib),
                    "lib-dynload" if shared else "stdlib")
        return outside


def _copy_module(source: Path, target: Path, part: str, report: RuntimeReport,
                 prefix: Path) -> None:
    """A Python source file and its unchecked-hash pyc (or an extension module, stripped);
    the pyc names its source relative to ``prefix`` (the import system puts the real path)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(source, target)
    if target.suffix == ".py":
        pyc = Path(py_compile.compile(
            str(target), cfile=str(target.parent / "__pycache__" /
                                   f"{target.stem}.{sys.implementation.cache_tag}.pyc"),
            dfile=target.relative_to(prefix).as_posix(), doraise=True,
            invalidation_mode=py_compile.PycInvalidationMode.UNCHECKED_HASH))
        report.add(part, pyc.stat().st_size)
    elif target.suffix == ".so":
        _strip(target)
    report.add(part, target.stat().st_size)


def _package_roots() -> dict[str, Path]:
    """Where the modules come from: the standard library, lib-dynload, site-packages."""
    paths = sysconfig.get_paths()
    stdlib = Path(paths["stdlib"]).resolve()
    roots = {"stdlib": stdlib, "lib-dynload": stdlib / "lib-dynload"}
    for entry in sys.path:
        path = Path(entry).resolve() if entry else None
        if path and path.name == "site-packages" and path.is_dir():
            roots.setdefault("site-packages", path)
    return roots


def assemble_runtime(resources: Path, traces: list[dict[str, list[str]]],
                     exclude: list[Path]) -> RuntimeReport:
    """Write ``resources/python/``: libpython, the traced modules and libraries (see the module
    docstring), and :data:`SYMBOLS_FILE`; files under ``exclude`` (the staged resources, the
    checkout) are not runtime files and stay out."""
    version = f"python{sys.version_info.major}.{sys.version_info.minor}"
    prefix = resources / RUNTIME_FOLDER
    lib = prefix / "lib"
    stdlib_target = lib / version
    site_target = stdlib_target / "site-packages"
    roots = _package_roots()
    skip = [p.resolve() for p in exclude]
    report = RuntimeReport()
    modules = sorted({m for t in traces for m in t["modules"]})
    libraries = sorted({lib_ for t in traces for lib_ in t["libraries"]})
    stdlib = roots["stdlib"]
    for package in ALWAYS_STDLIB_PACKAGES:
        modules += [str(p) for p in (stdlib / package).glob("*.py")]
    modules.append(str(stdlib / "os.py"))  # the landmark CPython finds its home by
    modules += [str(p) for p in (stdlib / "lib-dynload").glob("*.so")
                if p.name.startswith(ALWAYS_EXTENSIONS)]
    modules = [m for m in modules if not Path(m).name.startswith(NEVER_EXTENSIONS)]
    shipped: set[Path] = set()
    site = roots.get("site-packages")
    layout = RuntimeLayout(site, stdlib, site_target, stdlib_target)
    for name in sorted(set(modules)):
        source = Path(name).resolve()
        # a venv inside the checkout (as CI's .ci-venv) keeps its site-packages: only the
        # checkout's own files and the staged resources stay out
        in_site = bool(site) and source.is_relative_to(site)
        if not source.is_file() or (not in_site and any(source.is_relative_to(s)
                                                        for s in skip)):
            continue
        placed = layout.place(source)
        if placed is None:
            continue  # a module of the checkout or of the FMU's own resources, or not shipped
        _copy_module(source, *placed, report, prefix)
        shipped.add(source)
    # every shared object the trace loaded that is not a module: numpy.libs, libllvmlite.so,
    # and their non-C-library dependencies (ldd), into their package or into lib/
    needed = {Path(p).resolve() for p in libraries if not _is_host_library(p)
              and not Path(p).name.startswith((*NEVER_EXTENSIONS, "libssl", "libcrypto"))}
    for path in list(needed) + [libpython()]:
        needed.update(_library_dependencies(path))
    lib_python = libpython()
    for source in sorted(needed):
        if source in shipped or not source.is_file():
            continue
        placed = ((lib / source.name, "libpython") if source == lib_python else
                  layout.place(source, outside=(lib / source.name, "shared libraries")))
        if placed is None:
            continue
        target, part = placed
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(source, target)
        _strip(target)
        target.chmod(0o755)
        report.add(part, target.stat().st_size)
    (lib / "lib-dynload-landmark").unlink(missing_ok=True)
    (stdlib_target / "lib-dynload").mkdir(parents=True, exist_ok=True)  # exec_prefix landmark
    symbols = python_api_symbols(lib_python)
    (prefix / SYMBOLS_FILE).write_text("\n".join(symbols) + "\n", encoding="utf-8")
    (prefix / LIBM_SYMBOLS_FILE).write_text("\n".join(libm_symbols()) + "\n", encoding="utf-8")
    return report


def libm_symbols() -> list[str]:
    """The functions libm exports on the build machine (the boot module registers those the
    host's libm has with LLVM)."""
    import ctypes.util

    name = ctypes.util.find_library("m") or "libm.so.6"
    done = subprocess.run(["ldconfig", "-p"], capture_output=True, text=True)
    path = next((line.split("=>")[1].strip() for line in done.stdout.splitlines()
                 if line.strip().startswith(name) and "x86-64" in line), None)
    if path is None:
        return []
    done = subprocess.run(["nm", "-D", "--defined-only", path], capture_output=True, text=True)
    return sorted({parts[-1].split("@")[0] for line in done.stdout.splitlines()
                   if len(parts := line.split()) == 3 and parts[1] in "TWi"})


def python_api_symbols(library: Path) -> list[str]:
    """The defined dynamic symbols of ``library`` whose names start with ``Py`` or ``_Py``."""
    done = subprocess.run(["nm", "-D", "--defined-only", str(library)], capture_output=True,
                          text=True, check=True)
    names = {line.split()[-1] for line in done.stdout.splitlines() if line.split()}
    return sorted(n for n in names if n.startswith(("Py", "_Py")))


def preload_order(prefix: Path) -> list[str]:
    """The shipped libraries of ``prefix/lib`` (not libpython) in an order in which each one's
    dependencies come before it: the binary opens them in the runtime's namespace first, so
    that a module needing ``libffi.so.8`` gets the shipped one."""
    libs = {p.name: p for p in (prefix / "lib").glob("*.so*") if not p.name.startswith(
        "libpython")}
    needs: dict[str, set[str]] = {}
    for name, path in libs.items():
        done = subprocess.run(["readelf", "-dW", str(path)], capture_output=True, text=True)
        needs[name] = {line.split("[", 1)[1].rstrip("]") for line in done.stdout.splitlines()
                       if "(NEEDED)" in line} & set(libs)
    order: list[str] = []
    while needs:
        ready = sorted(n for n, deps in needs.items() if deps <= set(order))
        if not ready:  # a cycle: the rest in any order
            ready = sorted(needs)
        for name in ready:
            order.append(name)
            needs.pop(name)
    return order


def bundled_environment_record(prefix: Path) -> str:
    """``python_environment.txt`` of a self-contained FMU: paths relative to resources/."""
    lib_python = libpython()
    lines = ["# The FMU's own Python runtime (written by build_fmu.py): paths relative to the",
             "# resources folder; the binary loads it in a link-map namespace of its own.",
             "runtime=bundled", f"version={sys.version.split()[0]}",
             f"library={RUNTIME_FOLDER}/lib/{lib_python.name}", f"home={RUNTIME_FOLDER}",
             f"boot={BOOT_MODULE}"]
    lines += [f"preload={RUNTIME_FOLDER}/lib/{name}" for name in preload_order(prefix)]
    return "\n".join(lines) + "\n"


def describe(report: RuntimeReport) -> str:
    """One line: the runtime's size and its parts, largest first."""
    total = sum(report.parts.values())
    parts = ", ".join(f"{name} {size / 1e6:.1f} MB" for name, size in
                      sorted(report.parts.items(), key=lambda kv: -kv[1]))
    return f"{total / 1e6:.1f} MB in {report.files} files ({parts})"


#: Runtimes assembled in this process, by their trace: (folder, report).
_ASSEMBLED: dict[str, Runtime] = {}
_ROOT: list[str] = []


def _assembled_root() -> str:
    """A temporary folder for :data:`_ASSEMBLED`, removed when the process ends."""
    if not _ROOT:
        import atexit
        import tempfile

        _ROOT.append(tempfile.mkdtemp(prefix="fmu_runtimes_"))
        atexit.register(shutil.rmtree, _ROOT[0], True)
    return _ROOT[0]


@dataclass(frozen=True)
class Runtime:
    """An assembled runtime for one FMU: its folder (holding ``python/``), the environment
    record and the size report."""

    folder: Path
    record: str
    report: RuntimeReport


def prepare_runtime(fmu: Path, slave_module: str, slave_class: str, binary_note: str,
                    exclude: list[Path]) -> Runtime:
    """The runtime a built FMU (its resources staged by build_fmu.py, the project's binary in
    it: ``binary_note`` of fmu_binary.install_binary) needs: its slave's imports traced, the
    runtime assembled (once per distinct trace in this process; :func:`add_runtime` puts it
    into the FMU)."""
    import tempfile
    import zipfile

    if binary_note.startswith("pythonfmu prebuilt"):
        raise RuntimeError("a self-contained FMU needs the project's binary (a C compiler and "
                           "the FMI headers); build the environment-bound FMU "
                           "(--environment-bound) or install gcc")
    boot_source = Path(__file__).resolve().parent / f"{BOOT_MODULE}.py"
    with tempfile.TemporaryDirectory(prefix="fmu_runtime_") as tmp:
        extracted = Path(tmp) / "fmu"
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(extracted)
        resources = extracted / "resources"
        shutil.copyfile(boot_source, resources / boot_source.name)
        trace = trace_imports(resources, slave_module, slave_class)
        key = json.dumps(trace, sort_keys=True)
        if key not in _ASSEMBLED:  # the clutch and the .ssp's clutch import the same
            folder = Path(_assembled_root()) / f"runtime{len(_ASSEMBLED)}"
            report = assemble_runtime(folder, [trace], [*exclude, Path(tmp)])
            _ASSEMBLED[key] = Runtime(folder, bundled_environment_record(
                folder / RUNTIME_FOLDER), report)
    return _ASSEMBLED[key]


def add_runtime(fmu: Path, runtime: Runtime, members: dict[str, bytes]) -> None:
    """Put ``runtime`` into ``fmu`` (``resources/python``, the boot module, the environment
    record) and replace ``members`` (the completed modelDescription.xml), in one rewrite."""
    from fmu_binary import ENVIRONMENT_FILE, rewrite_zip

    boot_source = Path(__file__).resolve().parent / f"{BOOT_MODULE}.py"
    members = {**members, f"resources/{ENVIRONMENT_FILE}": runtime.record.encode(),
               f"resources/{boot_source.name}": boot_source.read_bytes()}
    rewrite_zip(fmu, members,
                tree=(runtime.folder / RUNTIME_FOLDER, f"resources/{RUNTIME_FOLDER}"))
