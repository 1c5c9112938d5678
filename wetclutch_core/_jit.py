"""Make numba's on-disk cache of the compiled kernels safe across edits and upgrades.

numba keys a cached function on the content of *its own* source file only.  The Rosenbrock
loop (solver.py) inlines the right-hand side (model.py), which inlines the physics kernels
(physics/*.py); after a change to model.py alone numba would happily load a stale solver whose
inlined model reads the old parameter layout.  This module registers cache locators (subclasses
of numba's own) for this package's files whose source stamp is the hash of *all* kernel sources,
so any change anywhere recompiles everything once.  Files outside this package are untouched.

The stamp is a content hash (numba's own file hash and :func:`kernel_sources_hash`), never a
path or an mtime, so a cache written elsewhere stays valid when the files are copied with it:
:func:`warm_cache` compiles every kernel the CLI and the FMU call, and the build uses it to
ship a warm cache (``setup.py``: the wheel of ``pip install .``; ``build_fmu.py``: the core
bundled in the FMU).  numba checks its own version and the CPU (name and features) on load; a
cache from another numba or another CPU is ignored and the kernels are compiled as before.
"""

from __future__ import annotations

import hashlib
import warnings
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
#: files whose module globals the compiled kernels read (numba freezes them at compile time)
KERNEL_SOURCES = ("physics/*.py", "model.py", "packing.py", "state.py", "linalg.py", "solver.py",
                  "rosenbrock.py", "history.py", "fmu_step.py", "fmu_metrics.py", "native_abi.py",
                  "shaft_kernel.py", "step_control.py", "parameters.py", "interface.py",
                  "units.py")


def kernel_sources_hash() -> str:
    """SHA-256 over the names and contents of every file holding compiled kernels."""
    digest = hashlib.sha256()
    for pattern in KERNEL_SOURCES:
        for path in sorted(PACKAGE_DIR.glob(pattern)):
            digest.update(path.relative_to(PACKAGE_DIR).as_posix().encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def _owner_stamp(impl, py_file: str) -> str | None:
    """The kernel-sources stamp of the copy of this package ``py_file`` belongs to (None: not
    a file of this package).  Several copies may be imported in one process, one after the
    other: a self-contained FMU's runtime imports the core of each FMU's resources."""
    try:
        path = Path(py_file).resolve()
    except OSError:
        return None
    for folder, stamp in getattr(impl, "_wetclutch_stamps", {}).items():
        if path.is_relative_to(folder):
            return stamp
    return None


def install() -> None:
    """Put the package-aware locators in front of numba's (idempotent; a later import of
    another copy of the package registers that copy's folder and stamp)."""
    try:
        from numba.core import caching
    except ImportError:  # pragma: no cover - numba is a hard dependency
        return
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    if impl is None:
        return
    if getattr(impl, "_wetclutch_installed", False):
        impl._wetclutch_stamps.setdefault(PACKAGE_DIR, kernel_sources_hash())
        return
    impl._wetclutch_stamps = {PACKAGE_DIR: kernel_sources_hash()}
    ours = []
    for name in ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator"):
        base = getattr(caching, name, None) or getattr(caching, "_" + name, None)
        if base is None:
            continue

        def from_function(cls, py_func, py_file, _base=base):
            if _owner_stamp(impl, py_file) is None:
                return None
            return super(cls, cls).from_function.__func__(cls, py_func, py_file)

        def get_source_stamp(self, _base=base):
            return (_base.get_source_stamp(self), _owner_stamp(impl, self._py_file))

        ours.append(type(f"WetclutchKernels{name}", (base,), {
            "from_function": classmethod(from_function),
            "get_source_stamp": get_source_stamp,
        }))
    in_tree = getattr(caching, "InTreeCacheLocator", None) or getattr(
        caching, "_InTreeCacheLocator", None)
    if in_tree is not None and ours:
        ours.insert(0, _shipped_cache_locator(in_tree, impl))
        _guard_cache_writes(caching)
    if not ours:
        warnings.warn("wetclutch: numba's cache locators not found; after editing a kernel "
                      "module, delete wetclutch_core/**/__pycache__/*.nb[ic]", stacklevel=2)
        return
    impl._locator_classes = ours + list(impl._locator_classes)
    impl._wetclutch_installed = True


def _shipped_cache_locator(in_tree, impl):
    """numba's in-tree locator (``__pycache__`` beside the source) for a cache that was shipped
    with the sources, read-only or not: chosen whenever that folder holds the function's index
    file, without numba's test that the folder is writable (which writes a temporary file
    there, and fails in an FMU extracted to a read-only folder: "cannot cache function ...: no
    locator available").  Loading never writes; a compilation's save is guarded
    (:func:`_guard_cache_writes`)."""

    def from_function(cls, py_func, py_file):
        if _owner_stamp(impl, py_file) is None or not Path(py_file).is_file():
            return None
        self = cls(py_func, py_file)
        folder = Path(self.get_cache_path())
        stem = Path(py_file).stem
        if not any(folder.glob(f"{stem}.*.nbi")):
            return None
        return self

    def get_source_stamp(self):
        return (in_tree.get_source_stamp(self), _owner_stamp(impl, self._py_file))

    return type("WetclutchShippedCacheLocator", (in_tree,), {
        "from_function": classmethod(from_function),
        "get_source_stamp": get_source_stamp,
        "ensure_cache_path": lambda self: None,
    })


def _guard_cache_writes(caching) -> None:
    """A compiled kernel whose cache folder cannot be written is used without being saved
    (one warning), instead of failing the compilation with an OSError."""
    cache_file = getattr(caching, "IndexDataCacheFile", None)
    if cache_file is None or getattr(cache_file, "_wetclutch_guarded", False):
        return
    original = cache_file.save

    def save(self, key, data):
        try:
            original(self, key, data)
        except OSError as exc:
            if not getattr(cache_file, "_wetclutch_warned", False):
                cache_file._wetclutch_warned = True
                warnings.warn(f"wetclutch: compiled kernels not saved ({exc}); they compile "
                              "again in the next process", stacklevel=2)

    cache_file.save = save
    cache_file._wetclutch_guarded = True


def warm_cache() -> dict[str, float]:
    """Compile (or load) every kernel the CLI's ``simulate`` and the FMUs' steps call,
    with the argument types they use, so that numba's cache holds them; returns the seconds
    each part took.  The runs are short: what costs is the compilation, not the physics."""
    import time

    from wetclutch_core.parameters import load_parameters
    from wetclutch_core.scenarios import paper_scenario
    from wetclutch_core.solver import Stepper, simulate

    times = {}
    t0 = time.perf_counter()
    params = load_parameters()
    simulate(params, paper_scenario(t_end=0.01))
    times["simulate"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    stepper = Stepper(params)
    stepper.set_inputs(1.0e6, 250.0, 313.15)
    stepper.advance(1e-3)
    stepper.output_vector()
    stepper.outputs()
    # the clutch FMU's Python step: Stepper.advance with the metric trackers folded in
    from wetclutch_core.fmu_metrics import advance_stepper, metric_columns, new_tracker
    from wetclutch_core.model import output_names

    advance_stepper(stepper, 2e-3, new_tracker(), 0.01,
                    metric_columns(output_names(params.n_pairs)))
    times["stepper"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    from wetclutch_core import fmu_step  # the clutch FMU's compiled doStep (a numba cfunc)

    assert fmu_step.clutch_step.address
    times["fmu_step"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    from wetclutch_core import shaft_kernel  # the drivetrain FMU's step (a numba cfunc)

    shaft_kernel.warm()
    assert shaft_kernel.drivetrain_step.address
    times["shaft_kernel"] = time.perf_counter() - t0
    return times


class DeferredInterrupt:
    """SIGINT held back while the package imports: :meth:`end` restores the handler and,
    if Ctrl-C came meanwhile, says so and exits 130 (the status of ``cli.main``)."""

    def __init__(self) -> None:
        import signal

        self.caught = False
        self._previous = signal.signal(signal.SIGINT, self._catch)

    def _catch(self, signum, frame) -> None:  # noqa: ARG002 - signal handler signature
        self.caught = True

    def end(self) -> None:
        import signal
        import sys

        signal.signal(signal.SIGINT, self._previous)
        if self.caught:
            print("wetclutch: interrupted", file=sys.stderr)
            raise SystemExit(130)


def defer_interrupt() -> DeferredInterrupt | None:
    """A :class:`DeferredInterrupt` in the main thread (signals are set there only)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None
    return DeferredInterrupt()
