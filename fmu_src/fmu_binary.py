"""Build-time side of the project's FMU binary (fmu_src/c/): compile it, record the Python
environment it embeds, put both into a pythonfmu-built FMU.  Used by build_fmu.py; not shipped
inside the FMUs.

- :func:`compile_binary` compiles ``fmu_src/c/*.c`` with the system C compiler (``$CC``, else
  ``gcc``, else ``cc``) against the FMI 2.0 standard headers that fmpy ships (BSD-2-clause,
  ``fmpy/c-code``) into ``<modelIdentifier>.so``: no link-time dependency on any libpython
  (``-Wl,--no-undefined`` proves it: the binary resolves the Python C API with dlsym).
- :func:`python_environment_record` is ``resources/python_environment.txt``: the executable,
  home, libpython and sys.path of the interpreter running the build, which a non-Python host
  then gets without LD_PRELOAD, PYTHONHOME or PYTHONPATH (docs/FMU.md, "The FMU binary").
- :func:`install_binary` replaces pythonfmu's prebuilt ``binaries/linux64/<id>.so`` with the
  compiled one, removes the other platforms' binaries and adds the record.
- :func:`warm_bundled_core` and :func:`add_numba_cache` put numba's compiled cache of the
  bundled core into the clutch FMU.  Where no compiler (or no header) is found, the FMU keeps
  pythonfmu's binary and the reason is returned for the build report.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
C_SOURCES = HERE / "c"
#: Name of the environment record inside the FMU's resources (python_runtime.c reads it).
ENVIRONMENT_FILE = "python_environment.txt"
#: The one platform the FMUs are built and tested for: pythonfmu's prebuilt binaries of the
#: others (win64, darwin64) are removed from the archive, not shipped untested.
PLATFORM_FOLDER = "linux64"
CFLAGS = ["-std=c11", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Wextra",
          "-Wl,--no-undefined"]
LIBS = ["-ldl", "-lpthread"]


@dataclass(frozen=True)
class BinaryBuild:
    """A compiled binary (``path``) or the reason there is none; ``note`` names the compiler
    (written into generationTool) or what is missing."""

    path: Path | None
    note: str


def find_c_compiler() -> str | None:
    """``$CC`` if set and found, else gcc, else cc (None: no compiler on this machine)."""
    for candidate in (os.environ.get("CC", "").strip(), "gcc", "cc"):
        if candidate:
            found = shutil.which(candidate.split()[0])
            if found:
                return found
    return None


def fmi2_header_dir() -> Path | None:
    """Folder holding fmi2Functions.h: ``$FMI2_HEADERS`` or fmpy's copy of the standard headers."""
    env = os.environ.get("FMI2_HEADERS")
    candidates = [Path(env)] if env else []
    try:
        import fmpy

        candidates.append(Path(fmpy.__file__).parent / "c-code")
    except ImportError:
        pass
    return next((d for d in candidates if (d / "fmi2Functions.h").is_file()), None)


def compile_binary(model_identifier: str, out_dir: Path,
                   defines: tuple[str, ...] = ()) -> BinaryBuild:
    """Compile the FMI 2.0 CS binary into ``out_dir/<model_identifier>.so``; ``defines``:
    preprocessor names to set (``WETCLUTCH_PROFILE``: the profiling build of
    bench/bench_cosim.py --profile, fmu_src/c/fmi2_instance.h; never shipped)."""
    if not sys.platform.startswith("linux"):
        return BinaryBuild(None, f"no compiled binary for {sys.platform} (Linux only)")
    compiler = find_c_compiler()
    headers = fmi2_header_dir()
    if compiler is None:
        return BinaryBuild(None, "no C compiler found ($CC, gcc, cc)")
    if headers is None:
        return BinaryBuild(None, "no FMI 2.0 headers found (install fmpy or set FMI2_HEADERS)")
    target = Path(out_dir) / f"{model_identifier}.so"
    sources = sorted(str(p) for p in C_SOURCES.glob("*.c"))
    command = [compiler, *CFLAGS, *(f"-D{name}" for name in defines), f"-I{headers}",
               f"-I{C_SOURCES}", "-o", str(target), *sources, *LIBS]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        return BinaryBuild(None, f"{compiler} failed: {done.stderr.strip()[-1500:]}")
    version = subprocess.run([compiler, "-dumpversion"], capture_output=True, text=True)
    return BinaryBuild(target, f"{Path(compiler).name} {version.stdout.strip()}".strip())


def libpython_path() -> str:
    """The shared libpython of the running interpreter ('' for a statically linked Python)."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return ""
    libdir = Path(sysconfig.get_config_var("LIBDIR") or "")
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name and (libdir / name).is_file():
            return str(libdir / name)
    return ""


def python_environment_record(exclude: list[Path]) -> str:
    """The ``key=value`` lines python_runtime.c reads: the interpreter of this build and its
    sys.path (existing entries only, without the folders in ``exclude``: the checkout)."""
    skip = {p.resolve() for p in exclude}
    lines = ["# The Python environment this FMU was built for (written by build_fmu.py).",
             "# Read by the FMU binary in hosts without Python; overridden by the",
             "# WETCLUTCH_PYTHON_* environment variables (docs/FMU.md).",
             f"version={sys.version.split()[0]}", f"executable={sys.executable}",
             f"prefix={sys.prefix}", f"home={sys.base_prefix}", f"library={libpython_path()}"]
    for entry in sys.path:
        path = Path(entry) if entry else None
        if path and path.exists() and path.resolve() not in skip and "\n" not in entry:
            lines.append(f"path={path.resolve()}")
    return "\n".join(dict.fromkeys(lines)) + "\n"


def install_binary(fmu: Path, model_identifier: str, exclude: list[Path],
                   record: bool = True) -> str:
    """Put the compiled binary and the environment record into ``fmu``; returns the build
    note (the compiler, or why pythonfmu's prebuilt binary was kept)."""
    with tempfile.TemporaryDirectory(prefix="fmu_binary_") as tmp:
        build = compile_binary(model_identifier, Path(tmp))
        replace = ({f"resources/{ENVIRONMENT_FILE}": python_environment_record(exclude).encode()}
                   if record else {})
        if build.path is not None:
            replace[f"binaries/{PLATFORM_FOLDER}/{model_identifier}.so"] = build.path.read_bytes()
        rewrite_zip(fmu, replace, drop=untested_platform)
    if build.path is None:
        print(f"build_fmu: {fmu.name}: {build.note}; the FMU keeps pythonfmu's prebuilt binary "
              "(non-Python hosts then need LD_PRELOAD, see docs/FMU.md)", file=sys.stderr)
        return f"pythonfmu prebuilt binary ({build.note})"
    return f"FMI binary fmu_src/c built with {build.note}"


def untested_platform(member: str) -> bool:
    """A binary of a platform other than :data:`PLATFORM_FOLDER` (``binaries/win64/...``)."""
    parts = member.split("/")
    return len(parts) > 2 and parts[0] == "binaries" and parts[1] != PLATFORM_FOLDER


def rewrite_zip(archive: Path, members: dict[str, bytes],
                drop: Callable[[str], bool] = lambda member: False,
                tree: tuple[Path, str] | None = None) -> None:
    """Replace (or add) the given members of a zip file, leave out those ``drop`` selects and,
    with ``tree = (folder, prefix)``, add every file under ``folder`` below ``prefix`` (its
    mode kept: shared objects stay executable): write a copy, then rename it, so that the
    archive is never half-written."""
    tmp = archive.with_suffix(archive.suffix + ".tmp")
    with zipfile.ZipFile(archive) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            if info.filename not in members and not drop(info.filename):
                dst.writestr(info, src.read(info))
        for name, data in members.items():
            entry = zipfile.ZipInfo(name, date_time=time.localtime()[:6])
            entry.compress_type = zipfile.ZIP_DEFLATED
            entry.external_attr = (0o755 if name.endswith(".so") else 0o644) << 16
            dst.writestr(entry, data)
        if tree is not None:
            folder, prefix = tree
            for path in sorted(folder.rglob("*")):
                if path.is_file():
                    dst.write(path, f"{prefix}/{path.relative_to(folder).as_posix()}")
    tmp.replace(archive)


def add_numba_cache(fmu: Path, staging: Path) -> None:
    """Put numba's cache files of the staged resources (``__pycache__/*.nbi, *.nbc``, written
    by :func:`warm_bundled_core`) into the FMU: pythonfmu leaves every ``__pycache__`` out."""
    cache = {f"resources/{path.relative_to(staging).as_posix()}": path.read_bytes()
             for path in sorted(staging.rglob("__pycache__/*.nb[ic]"))}
    if cache:
        rewrite_zip(fmu, cache)


def warm_bundled_core(bundle_root: Path, digest: str, locator,
                      cpu_name: str | None = None) -> None:
    """Put numba's cache of every kernel into the core bundled in the clutch FMU, so that the
    FMU carries a warm cache: its first instantiation with the bundled core loads the kernels
    instead of compiling them for 20 s or more (docs/FMU.md, "First start").

    The kernels are compiled (``wetclutch_core._jit.warm_cache`` in a child interpreter) in the
    per-user copy that the FMU itself uses at run time on this machine (``locator``, the
    module wetclutch_core_locator: ``$XDG_CACHE_HOME/wetclutch-fmu/core-<digest>``), once per
    source digest, and copied from there into ``bundle_root``.  A failure only costs that
    first start, and is reported.  ``cpu_name``: numba's target CPU (``generic``: the
    self-contained FMU's cache, valid on every x86-64 machine; its own per-user copy, compiled
    with numba and numpy imported through a temporary link to site-packages: numba writes the
    source paths of its own modules into the compiled code (error messages), and the build
    venv's path must appear nowhere in a self-contained FMU)."""
    import hashlib

    key = (hashlib.sha256(f"{cpu_name}-neutral-paths-{digest}".encode()).hexdigest()
           if cpu_name else digest)
    root = Path(locator._stable_bundle_copy(bundle_root, key))
    code = ("import sys; sys.path[:0] = sys.argv[1:]; import wetclutch_core; "
            "assert wetclutch_core.__file__.startswith(sys.argv[1]), wetclutch_core.__file__; "
            "from wetclutch_core._jit import warm_cache; warm_cache()")
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    with tempfile.TemporaryDirectory(prefix="wetclutch_build_") as neutral:
        command = [sys.executable, "-c", code, str(root)]
        if cpu_name:
            env["NUMBA_CPU_NAME"] = cpu_name
            site = next(Path(p) for p in sys.path if p.endswith("site-packages")
                        and (Path(p) / "numba").is_dir())
            link = Path(neutral) / "site-packages"
            link.symlink_to(site, target_is_directory=True)
            command = [sys.executable, "-I", "-S", "-c", code, str(root), str(link)]
        done = subprocess.run(command, capture_output=True, text=True, env=env)
    if done.returncode != 0:
        print("build_fmu: the bundled core's kernels were not compiled into the FMU (its first "
              f"start compiles them): {done.stderr.strip()[-1500:]}", file=sys.stderr)
        return
    if root != Path(bundle_root):
        for path in root.rglob("__pycache__/*.nb[ic]"):
            target = Path(bundle_root) / path.relative_to(root)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, target)
