"""How the clutch FMU finds ``wetclutch_core``: the installed package when its sources are those
the FMU was built with, else the copy bundled in the FMU (docs/FMU.md, "What a host needs").

numba's on-disk cache is keyed by the source path, so a copy imported from inside the freshly
extracted FMU would recompile for seconds on every instantiate: :func:`load_core` copies the
bundle once to a stable per-user cache folder instead.  ``build_fmu.py`` ships this file in the
clutch FMU's resources beside the slave module, which calls :func:`load_core` before its first
``import wetclutch_core``; nothing here imports the package (it may not be importable yet).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: Written by build_fmu.py into the FMU's resources: the digest of the core's sources.
CORE_MANIFEST = "wetclutch_core_manifest.json"
#: Folder (inside resources) that holds the bundled copy of wetclutch_core.
CORE_BUNDLE = "wetclutch_core_bundle"
#: Environment variable forcing the core's origin: "installed" or "bundled".
CORE_SOURCE_ENV = "WETCLUTCH_FMU_CORE"


def core_source_digest(package_dir: Path, files: list[str]) -> str:
    """SHA-256 over the given package-relative paths and their contents (missing = differs)."""
    digest = hashlib.sha256()
    for rel in sorted(files):
        path = package_dir / rel
        digest.update(rel.encode())
        digest.update(b"\0")
        digest.update(path.read_bytes() if path.is_file() else b"<missing>")
    return digest.hexdigest()


def core_module_files() -> list[str]:
    """Package-relative paths of the wetclutch_core modules imported so far (build time)."""
    import wetclutch_core

    root = Path(wetclutch_core.__file__).resolve().parent
    files = []
    for name, module in list(sys.modules.items()):
        if (name == "wetclutch_core" or name.startswith("wetclutch_core.")) and getattr(
                module, "__file__", None):
            files.append(Path(module.__file__).resolve().relative_to(root).as_posix())
    return sorted(files)


def _installed_core_dir() -> Path | None:
    """Directory of the importable wetclutch_core (already imported or on sys.path), if any."""
    module = sys.modules.get("wetclutch_core")
    if module is not None and getattr(module, "__file__", None):
        return Path(module.__file__).resolve().parent
    import importlib.util

    bundle = str(HERE / CORE_BUNDLE)
    saved = list(sys.path)
    try:
        sys.path[:] = [p for p in sys.path if p != bundle]
        spec = importlib.util.find_spec("wetclutch_core")
    except (ImportError, ValueError):
        spec = None
    finally:
        sys.path[:] = saved
    if spec is None or not spec.origin:
        return None
    return Path(spec.origin).resolve().parent


def _stable_bundle_copy(bundle_dir: Path, digest: str) -> Path:
    """Copy the bundled core once to a per-user cache folder named by its digest.

    numba caches compiled kernels next to their source, keyed by its path and mtime: a copy at
    a stable path compiles once per machine instead of once per instantiate.  Falls back to
    the bundle itself when the cache folder is not writable.
    """
    cache_root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    target = cache_root / "wetclutch-fmu" / f"core-{digest[:16]}"
    if (target / "wetclutch_core" / "__init__.py").is_file():
        return target
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix="core-", dir=target.parent))
        shutil.copytree(bundle_dir / "wetclutch_core", staging / "wetclutch_core")
        try:
            staging.rename(target)
        except OSError:  # another process won the race: use its copy
            shutil.rmtree(staging, ignore_errors=True)
        return target if target.is_dir() else bundle_dir
    except OSError:
        return bundle_dir


def load_core() -> dict[str, str]:
    """Make ``import wetclutch_core`` resolve to sources identical to those the FMU was built with.

    Order: the installed package when its sources' digest equals the one recorded at build time
    (the normal case after ``pip install``; numba's cache is warm), else the copy bundled in the
    FMU, via a stable per-user cache folder.  ``WETCLUTCH_FMU_CORE=installed|bundled`` forces a
    choice.  Returns a description of the choice, logged at instantiation.
    """
    boot = sys.modules.get("wetclutch_runtime_boot")
    if getattr(boot, "BUNDLED", False):
        # the FMU's own runtime (a self-contained FMU): the bundle where it is, read-only or
        # not; its numba cache is found beside it (wetclutch_core._jit), nothing is copied
        bundle_dir = HERE / CORE_BUNDLE
        if not (bundle_dir / "wetclutch_core").is_dir():
            raise ImportError(f"the FMU's resources lack {CORE_BUNDLE}/wetclutch_core: "
                              "rebuild the FMU")
        if str(bundle_dir) in sys.path:
            sys.path.remove(str(bundle_dir))
        sys.path.insert(0, str(bundle_dir))
        return {"source": "bundled", "path": str(bundle_dir / "wetclutch_core"),
                "note": " (in place, the FMU's own runtime)"}
    manifest_path = HERE / CORE_MANIFEST
    expected, files = None, []
    if manifest_path.is_file():
        manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
        expected, files = manifest["source_sha256"], manifest["files"]
    forced = os.environ.get(CORE_SOURCE_ENV, "").strip().lower()
    installed = None if forced == "bundled" else _installed_core_dir()
    if installed is not None:
        matches = expected is None or core_source_digest(installed, files) == expected
        already_imported = "wetclutch_core" in sys.modules
        if matches or forced == "installed" or already_imported:
            note = "" if matches else " (sources differ from the FMU's build: results may differ)"
            return {"source": "installed", "path": str(installed), "note": note}
    bundle_dir = HERE / CORE_BUNDLE
    if not (bundle_dir / "wetclutch_core").is_dir():
        raise ImportError("wetclutch_core is not installed and the FMU carries no bundled copy")
    root = _stable_bundle_copy(bundle_dir, expected or "unknown")
    sys.path.insert(0, str(root))
    return {"source": "bundled", "path": str(root / "wetclutch_core"), "note": ""}
