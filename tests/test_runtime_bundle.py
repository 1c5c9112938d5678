"""The self-contained FMU's packing helpers (fmu_src/runtime_bundle.py, fmu_src/fmu_binary.py):
one zip rewriter for both (members replaced or added, members dropped, a folder added with its
modes), one placement rule for the runtime's modules and shared libraries.  Quick: no build."""

from __future__ import annotations

import stat
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "fmu_src"))

import fmu_binary  # noqa: E402
import runtime_bundle  # noqa: E402


def test_one_zip_rewriter_replaces_drops_and_adds_a_folder_with_its_modes(tmp_path):
    archive = tmp_path / "a.fmu"
    with zipfile.ZipFile(archive, "w") as zf:
        zf.writestr("modelDescription.xml", "old")
        zf.writestr("binaries/win64/x.dll", "w")
        zf.writestr("resources/keep.txt", "kept")
    folder = tmp_path / "python"
    (folder / "lib").mkdir(parents=True)
    (folder / "lib" / "libpython.so").write_bytes(b"\x7fELF")
    (folder / "lib" / "libpython.so").chmod(0o755)
    (folder / "os.py").write_text("# landmark\n")
    (folder / "os.py").chmod(0o644)

    fmu_binary.rewrite_zip(archive, {"modelDescription.xml": b"new"},
                           drop=fmu_binary.untested_platform,
                           tree=(folder, "resources/python"))

    with zipfile.ZipFile(archive) as zf:
        names = sorted(zf.namelist())
        assert names == ["modelDescription.xml", "resources/keep.txt",
                         "resources/python/lib/libpython.so", "resources/python/os.py"]
        assert zf.read("modelDescription.xml") == b"new"
        assert zf.read("resources/keep.txt") == b"kept"
        mode = zf.getinfo("resources/python/lib/libpython.so").external_attr >> 16
        assert stat.S_IMODE(mode) == 0o755  # a shared object stays executable
        assert stat.S_IMODE(zf.getinfo("resources/python/os.py").external_attr >> 16) == 0o644
    assert not archive.with_suffix(".fmu.tmp").exists()  # written as a copy, then renamed
    assert not hasattr(runtime_bundle, "_add_tree")  # the runtime uses the same rewriter


def test_one_placement_rule_for_the_runtimes_modules_and_libraries(tmp_path):
    site, stdlib = tmp_path / "venv" / "site-packages", tmp_path / "lib" / "python3.11"
    target = tmp_path / "out" / "lib" / "python3.11"
    layout = runtime_bundle.RuntimeLayout(site, stdlib, target / "site-packages", target)
    fallback = (tmp_path / "out" / "lib" / "libz.so.1", "shared libraries")

    assert layout.place(site / "numpy" / "core.py") == (
        target / "site-packages" / "numpy" / "core.py", "site-packages/numpy")
    assert layout.place(site / "numpy.libs" / "libopenblas.so.0", fallback) == (
        target / "site-packages" / "numpy.libs" / "libopenblas.so.0", "site-packages/numpy.libs")
    not_shipped = runtime_bundle.NOT_SHIPPED[0]
    assert layout.place(site / not_shipped / "model.py", fallback) is None
    assert layout.place(stdlib / "json" / "decoder.py") == (
        target / "json" / "decoder.py", "stdlib")
    assert layout.place(stdlib / "lib-dynload" / "_json.cpython-311.so") == (
        target / "lib-dynload" / "_json.cpython-311.so", "lib-dynload")
    elsewhere = tmp_path / "usr" / "lib" / "libz.so.1"
    assert layout.place(elsewhere) is None  # a module outside both roots: not a runtime file
    assert layout.place(elsewhere, fallback) == fallback  # a library: into lib/
    no_site = runtime_bundle.RuntimeLayout(None, stdlib, target / "site-packages", target)
    assert no_site.place(site / "numpy" / "core.py") is None
