"""Start-up of a self-contained FMU's own Python runtime (docs/FMU.md, "Self-contained FMU").

The FMU binary (fmu_src/c/python_runtime.c) loads the libpython of ``resources/python`` with
``dlmopen`` in a link-map namespace of its own, starts it isolated and calls :func:`boot`
before it imports the slave.  In that namespace ``dlopen(NULL)`` is the host program, whose
symbols may be another Python's (a Python 3.12 host), so :func:`boot` binds everything that
looks symbols up by name to this runtime's libpython:

- ``ctypes.pythonapi`` (numba reads ``_Py_HashSecret`` through it);
- LLVM's symbol resolver (llvmlite ``add_symbol``): numba's compiled code, loaded from the
  shipped cache, calls the Python C API (boxing, errors); every ``Py*``/``_Py*`` symbol of the
  libpython is registered explicitly, and explicit symbols are searched first; so is every
  function of the namespace's libm (a C host need not link libm).

It also pins the run to what the FMU was built and tested with: ``NUMBA_*`` variables of the
host are ignored (a host's ``NUMBA_DISABLE_JIT`` or ``NUMBA_CACHE_DIR`` would change or
recompile the kernels), numba targets the generic x86-64 CPU (the shipped cache is compiled for
it, so it is valid on every x86-64 machine), no bytecode is written, and OpenBLAS starts one
thread.  Should a kernel still have to compile (a shipped cache file missing or unreadable),
the FMI log says so before the compilation starts (:func:`_announce_compilations`).

The slave's core locator sees :data:`BUNDLED` and imports the bundled core where it is, in the
FMU's resources, even read-only: nothing is written.  Nothing here is used outside such a
runtime (the build imports this module only to trace what it imports).
"""

from __future__ import annotations

import ctypes
import os
import sys
import time
from pathlib import Path

#: True once :func:`boot` ran: the process runs the FMU's own runtime.
BUNDLED = False
#: The numba CPU the shipped cache is compiled for (build_fmu.py warms it so).
NUMBA_CPU = "generic"
SYMBOLS_FILE = "libpython_symbols.txt"
LIBM_SYMBOLS_FILE = "libm_symbols.txt"
#: Top-level modules that come from an FMU's resources (:func:`prepare`).
REIMPORTED = ("wetclutch_core", "wetclutch_fmu_common", "wetclutch_core_locator",
              "wetclutch_step_control", "pythonfmu_exit_guard")
_notice = None
_compiling = {"count": 0}


def notice(text: str) -> None:
    """A message to the FMI log, synchronously (the binary's callback), else stderr."""
    if _notice is not None:
        _notice(text.encode("utf-8", "replace"))
    else:
        print(f"wetclutch FMU: {text}", file=sys.stderr)


def _pin_environment() -> list[str]:
    """Drop the host's NUMBA_* variables, set the ones the shipped cache needs; the names
    ignored (for the log)."""
    ignored = sorted(k for k in os.environ if k.startswith("NUMBA_"))
    for name in ignored:
        del os.environ[name]
    os.environ["NUMBA_CPU_NAME"] = NUMBA_CPU
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    return ignored


def _bind_symbols(library: str, prefix: Path) -> int:
    """ctypes.pythonapi and LLVM's resolver bound to ``library``; the symbols registered."""
    ctypes.pythonapi = ctypes.PyDLL(library)
    import llvmlite.binding as ll

    libc = ctypes.CDLL("libc.so.6")
    dlsym = libc.dlsym
    dlsym.restype = ctypes.c_void_p
    dlsym.argtypes = [ctypes.c_void_p, ctypes.c_char_p]
    count = 0
    # libm of this namespace: a C host need not link libm ("LLVM ERROR: Symbol not found:
    # erf"), and llvmlite's load_library_permanently opens with RTLD_GLOBAL, which glibc does
    # not support in a dlmopen namespace (it crashes in add_to_global_resize)
    for handle, listing in ((ctypes.pythonapi._handle, SYMBOLS_FILE),
                            (ctypes.CDLL("libm.so.6")._handle, LIBM_SYMBOLS_FILE)):
        for name in (prefix / listing).read_text(encoding="utf-8").split():
            address = dlsym(ctypes.c_void_p(handle), name.encode())
            if address:
                ll.add_symbol(name, address)
                count += 1
    return count


def _announce_compilations() -> None:
    """Say in the FMI log, before numba compiles anything, that it does and how to avoid it."""
    from numba.core import compiler

    original = compiler.compile_extra

    def compile_extra(typingctx, targetctx, func, *args, **kwargs):
        _compiling["count"] += 1
        if _compiling["count"] == 1:
            notice("the numba kernel " + getattr(func, "__qualname__", repr(func)) +
                   " is not in the FMU's compiled cache and is compiled now: this "
                   "instantiation takes 20-60 s instead of about 1 s. Nothing is written (it "
                   "compiles again in the next process): the FMU's cache is incomplete, "
                   "rebuild the FMU (docs/FMU.md, \"Self-contained FMU\")")
        return original(typingctx, targetctx, func, *args, **kwargs)

    compiler.compile_extra = compile_extra


def set_notice(notice_address: int) -> None:
    """Where :func:`notice` goes: the calling binary's C function (0: stderr).  The binary sets
    it for the time of each fmi2Instantiate: the copy of the binary that booted this runtime
    may have been unloaded since."""
    global _notice
    _notice = (ctypes.CFUNCTYPE(None, ctypes.c_char_p)(notice_address) if notice_address
               else None)


def adopt(resources: str) -> None:
    """Another FMU of this process uses this runtime: its own runtime folders are appended to
    ``sys.path`` (a module only it ships is found there; the first runtime's come first)."""
    root = Path(resources) / "python" / "lib"
    mine = Path(sys.prefix) / "lib"
    for folder in sorted(root.glob("python3.*")):
        for entry in (folder, folder / "lib-dynload", folder / "site-packages"):
            if entry.is_dir() and str(entry) not in sys.path:
                sys.path.append(str(entry))
    # and the packages already imported from this runtime get the other FMU's folder of the
    # same package, for the submodules only that one ships
    for module in list(sys.modules.values()):
        for entry in list(getattr(module, "__path__", None) or []):
            try:
                relative = Path(entry).relative_to(mine)
            except ValueError:
                continue
            other = root / relative
            if other.is_dir() and str(other) not in module.__path__:
                module.__path__.append(str(other))


def prepare(resources: str, module_name: str) -> None:
    """Before the binary imports the slave module of the FMU in ``resources``: that folder
    first on ``sys.path``, and modules imported from an FMU folder that no longer exists (a
    Python host removes each extraction after its simulation, while this runtime lives on)
    dropped, so that they are imported again from this FMU: the slave module, and the
    bundled core with every module of it (wetclutch_core_locator imports it anew)."""
    if resources in sys.path:
        sys.path.remove(resources)
    sys.path.insert(0, resources)
    gone = [name for name, module in list(sys.modules.items())
            if (name == module_name or name.split(".")[0] in REIMPORTED)
            and getattr(module, "__file__", None) and not Path(module.__file__).is_file()]
    for name in gone:
        del sys.modules[name]


def boot(resources: str, library: str, notice_address: int) -> str:
    """Prepare this runtime for the slave (see the module docstring); returns a line for the
    FMI log.  ``notice_address``: the binary's ``void notice(const char*)``."""
    global BUNDLED
    t0 = time.perf_counter()
    sys.dont_write_bytecode = True
    set_notice(notice_address)
    ignored = _pin_environment()
    prefix = Path(resources) / "python"
    count = _bind_symbols(library, prefix)
    _announce_compilations()
    BUNDLED = True
    text = (f"numba CPU {NUMBA_CPU}, {count} C API symbols bound to the FMU's libpython, "
            f"boot {time.perf_counter() - t0:.2f} s")
    if ignored:
        text += f"; the host's {', '.join(ignored)} ignored"
    return text
