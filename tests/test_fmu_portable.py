"""The self-contained FMUs (docs/FMU.md, "Self-contained FMU"): what ``python build_fmu.py``
builds by default, and what a colleague with the FMU file alone gets.

Built once per session (``portable_dist``); every other FMU fixture of the suite builds the
small environment-bound FMUs (tests/conftest.py).  The host tests run the project's C host
(tests/c_host) in a mount namespace (``unshare -m``) in which every Python installation of the
machine, the build's venv and the checkout are hidden under empty tmpfs mounts; where the
machine does not allow ``unshare``, they run on a copy of the FMU with a PATH without any
Python and say so (a warning in the test report).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "fmu_src"))

import build_fmu  # noqa: E402

fmpy = pytest.importorskip("fmpy")
from fmpy import read_model_description  # noqa: E402

FMUS = ("wetclutch.fmu", "drivetrain_inertia.fmu", "pressure_profile.fmu")
PYENV = Path("/root/.pyenv/versions")
#: Outputs the host runs report (the clutch; the other FMUs report their own).
CLUTCH_OUTPUTS = ("torque", "omega_out", "gap[1]", "clamp_force", "U_gd")

RUN_FMPY = r'''
import json, sys, time
import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu, out, steps = sys.argv[1], sys.argv[2], int(sys.argv[3])
md = read_model_description(fmu)
unzipped = extract(fmu)
outputs = [v.valueReference for v in md.modelVariables
           if v.causality == "output" and v.type == "Real"]
t0 = time.perf_counter()
slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="i")
slave.instantiate(loggingOn=False)
instantiate_s = time.perf_counter() - t0
slave.setupExperiment(startTime=0.0)
slave.enterInitializationMode()
slave.exitInitializationMode()
rows = []
for k in range(steps):
    slave.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
    rows.append(slave.getReal(outputs))
slave.terminate()
slave.freeInstance()
np.save(out, np.array(rows))
print(json.dumps({"python": sys.version.split()[0], "instantiate_s": instantiate_s}))
'''


@pytest.fixture(scope="session")
def portable_dist(tmp_path_factory) -> dict[str, Path]:
    """Every artefact of ``python build_fmu.py`` (self-contained), built once."""
    out = tmp_path_factory.mktemp("portable_dist")
    artefacts, problems = build_fmu.build_all(out, report=lambda _: None, self_contained=True)
    assert problems == []
    return {a.name: a for a in artefacts}


def _unshare_allowed() -> bool:
    if not shutil.which("unshare"):
        return False
    done = subprocess.run(["unshare", "-m", "sh", "-c", "mount -t tmpfs none /mnt"],
                          capture_output=True)
    return done.returncode == 0


def python_installations() -> tuple[list[str], list[str]]:
    """(folders, files) that make up the machine's Python installations, the build's venv
    and the checkout: what the hidden runs cover with tmpfs (folders) and /dev/null (files)."""
    folders = {str(ROOT), sys.prefix, sys.base_prefix, str(PYENV.parent),
               "/usr/lib/python3", "/usr/local/lib/python3"}
    for pattern in ("/usr/lib/python3*", "/usr/local/lib/python3*", "/usr/lib/pypy*"):
        folders.update(str(p) for p in Path("/").glob(pattern.lstrip("/")))
    files = set()
    for pattern in ("usr/bin/python*", "usr/local/bin/python*", "bin/python*",
                    "usr/lib/x86_64-linux-gnu/libpython3*", "usr/local/lib/libpython3*"):
        files.update(str(p.resolve()) for p in Path("/").glob(pattern) if p.exists())
    folders = {str(Path(f).resolve()) for f in folders if Path(f).is_dir()}
    outermost = sorted(f for f in folders  # a folder inside another is hidden with it
                       if not any(Path(f).is_relative_to(o) and f != o for o in folders))
    return outermost, sorted(f for f in files if Path(f).is_file()
                             and not any(Path(f).is_relative_to(o) for o in outermost))


def hidden_command(command: list[str], read_only: list[str] = ()) -> list[str]:
    """``command`` inside ``unshare -m`` with every Python hidden (and ``read_only`` folders
    remounted read-only); the script first proves that no Python runs."""
    folders, files = python_installations()
    lines = ["set -e"]
    lines += [f"mount -t tmpfs -o size=1m none '{f}'" for f in folders]
    lines += [f"mount --bind /dev/null '{f}'" for f in files]
    for folder in read_only:
        lines += [f"mount --bind '{folder}' '{folder}'",
                  f"mount -o remount,bind,ro '{folder}'"]
    lines += ["for p in python python3 python3.11 python3.12 python3.13; do",
              "  if command -v $p >/dev/null 2>&1 && $p -c 1 2>/dev/null; then",
              "    echo \"a Python still runs: $p\" >&2; exit 97; fi; done",
              'exec "$@"']
    return ["unshare", "-m", "sh", "-c", "\n".join(lines), "hidden", *command]


def host_environment(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("PYTHON", "LD_PRELOAD", "VIRTUAL_ENV", "NUMBA_"))}
    env["PATH"] = "/usr/bin:/bin"
    env.update(extra)
    return env


def c_host_command(host: Path, unzipped: Path, steps: int = 1000,
                   outputs: tuple[str, ...] = CLUTCH_OUTPUTS) -> list[str]:
    md = read_model_description(str(unzipped))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    command = [str(host), "-n", str(steps), "-h", "1e-3", "-r"]
    for name in outputs:
        command += ["-o", str(vr[name])]
    binary = unzipped / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    return command + [str(binary), (unzipped / "resources").as_uri(), md.guid]


def unzip(fmu: Path, folder: Path) -> Path:
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(folder)
    for path in folder.rglob("*.so*"):
        path.chmod(0o755)
    return folder


# ---------------------------------------------------------------------------------------------
# What the FMU carries
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", FMUS)
def test_the_fmu_carries_its_runtime_and_no_path_of_the_build(portable_dist, name):
    fmu = portable_dist[name]
    with zipfile.ZipFile(fmu) as zf:
        names = zf.namelist()
        record = zf.read("resources/python_environment.txt").decode()
        described = zf.read("modelDescription.xml").decode()
        venv = sys.prefix.encode()
        leaking = [n for n in names if venv in zf.read(n)]
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    assert f"resources/python/lib/libpython{version}.so.1.0" in names
    assert "runtime=bundled" in record.splitlines()
    assert not [line for line in record.splitlines()
                if "=" in line and line.split("=", 1)[1].startswith("/")], record
    assert leaking == []  # the build venv's path appears nowhere
    # only what the slave imports: no test suites, no unused standard library
    assert not [n for n in names if "/tests/" in n or "/idlelib/" in n or "/tkinter/" in n]
    assert {n.split("/")[1] for n in names if n.startswith("binaries/")} == {"linux64"}
    assert "linux64" in described and "Built-in parameter set: " in described


def test_the_shared_python_libraries_are_stripped_and_listed_in_load_order(portable_dist):
    with zipfile.ZipFile(portable_dist["wetclutch.fmu"]) as zf:
        record = zf.read("resources/python_environment.txt").decode()
        sizes = {i.filename: i.file_size for i in zf.infolist()}
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    library = f"resources/python/lib/libpython{version}.so.1.0"
    import sysconfig

    original = Path(sysconfig.get_config_var("LIBDIR")) / f"libpython{version}.so.1.0"
    assert sizes[library] < original.stat().st_size  # stripped
    preloads = [line.split("=", 1)[1] for line in record.splitlines()
                if line.startswith("preload=")]
    assert preloads and all(f"resources/{p}" in sizes for p in preloads)


# ---------------------------------------------------------------------------------------------
# A host without any Python
# ---------------------------------------------------------------------------------------------
def test_with_every_python_hidden_the_c_host_gives_the_same_results(portable_dist, c_host,
                                                                    tmp_path):
    unzipped = unzip(portable_dist["wetclutch.fmu"], tmp_path / "wetclutch")
    command = c_host_command(c_host, unzipped)
    plain = subprocess.run(command, capture_output=True, text=True, env=host_environment(),
                           timeout=600)
    assert plain.returncode == 0, plain.stderr[-3000:]
    if _unshare_allowed():
        hidden = subprocess.run(hidden_command(command), capture_output=True, text=True,
                                env=host_environment(), timeout=600)
    else:
        warnings.warn("unshare -m is not allowed here: the FMU ran from a copy with a PATH "
                      "without Python, the Python installations were not hidden", stacklevel=1)
        copy = unzip(portable_dist["wetclutch.fmu"], tmp_path / "copy")
        hidden = subprocess.run(c_host_command(c_host, copy), capture_output=True, text=True,
                                env=host_environment(PATH="/nonexistent"), timeout=600)
    assert hidden.returncode == 0, hidden.stderr[-3000:]
    assert hidden.stdout == plain.stdout
    assert "RESULT time=1" in hidden.stdout  # 1000 steps of 1 ms


@pytest.mark.parametrize("name,outputs", [("drivetrain_inertia.fmu", ("omega", "torque")),
                                          ("pressure_profile.fmu", ("p_control",))])
def test_the_other_fmus_run_with_every_python_hidden(portable_dist, c_host, tmp_path, name,
                                                     outputs):
    if not _unshare_allowed():
        pytest.skip("unshare -m is not allowed here (the clutch's test runs the fallback)")
    unzipped = unzip(portable_dist[name], tmp_path / "fmu")
    done = subprocess.run(hidden_command(c_host_command(c_host, unzipped, 200, outputs)),
                          capture_output=True, text=True, env=host_environment(), timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "RESULT time=0.2" in done.stdout


def test_read_only_everywhere_it_runs_and_writes_nothing(portable_dist, c_host, tmp_path):
    if not _unshare_allowed():
        pytest.skip("unshare -m is not allowed here: as root, only a read-only mount makes a "
                    "folder read-only")
    unzipped = unzip(portable_dist["wetclutch.fmu"], tmp_path / "ro" / "wetclutch")
    home = tmp_path / "ro" / "home"
    home.mkdir()
    before = sorted((str(p), p.stat().st_mtime_ns) for p in (tmp_path / "ro").rglob("*"))
    env = host_environment(HOME=str(home), TMPDIR=str(home), XDG_CACHE_HOME=str(home),
                           NUMBA_CACHE_DIR=str(home))
    done = subprocess.run(hidden_command(c_host_command(c_host, unzipped, 100),
                                         read_only=[str(tmp_path / "ro")]),
                          capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "compiled now" not in done.stderr
    after = sorted((str(p), p.stat().st_mtime_ns) for p in (tmp_path / "ro").rglob("*"))
    assert after == before  # nothing written, not even a __pycache__


# ---------------------------------------------------------------------------------------------
# Python hosts of any version, with fmpy alone
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def fmpy_only_venvs(tmp_path_factory) -> dict[str, Path]:
    """A venv holding fmpy only, for each pyenv Python 3.11 / 3.12 found."""
    from concurrent.futures import ThreadPoolExecutor

    root = tmp_path_factory.mktemp("fmpy_only")

    def make(version: str) -> tuple[str, Path | None]:
        found = sorted(PYENV.glob(f"{version}.*/bin/python{version}"))
        if not found:
            return version, None
        venv = root / version
        subprocess.run([str(found[-1]), "-m", "venv", str(venv)], check=True)
        done = subprocess.run([str(venv / "bin" / "pip"), "install", "-q", "fmpy"],
                              capture_output=True, text=True, timeout=900)
        return version, (venv / "bin" / "python" if done.returncode == 0 else None)

    with ThreadPoolExecutor(max_workers=2) as pool:  # independent: both at once
        venvs = {v: python for v, python in pool.map(make, ("3.11", "3.12")) if python}
    if "3.12" not in venvs:
        pytest.skip("no Python 3.12 (pyenv) with fmpy installable here")
    return venvs


def test_python_hosts_with_only_fmpy_run_it_identically(portable_dist, fmpy_only_venvs,
                                                        tmp_path):
    import numpy as np

    results, timings = {}, {}
    for version, python in fmpy_only_venvs.items():
        probe = subprocess.run([str(python), "-c", "import numba"], capture_output=True)
        assert probe.returncode != 0  # the host really has fmpy only
        out = tmp_path / f"{version}.npy"
        done = subprocess.run([str(python), "-c", RUN_FMPY, str(portable_dist["wetclutch.fmu"]),
                               str(out), "1000"], capture_output=True, text=True,
                              env=host_environment(PATH=os.environ.get("PATH", "")),
                              timeout=600)
        assert done.returncode == 0, done.stderr[-3000:]
        timings[version] = json.loads(done.stdout.strip().splitlines()[-1])["instantiate_s"]
        results[version] = np.load(out)
    reference = results[min(results)]
    assert reference.shape[0] == 1000 and np.all(np.isfinite(reference))
    for version, rows in results.items():
        assert np.array_equal(rows, reference), version
        assert timings[version] < 5.0, timings  # the acceptance: within 5 s


# ---------------------------------------------------------------------------------------------
# Compilation is announced before it starts
# ---------------------------------------------------------------------------------------------
def test_a_compilation_in_the_runtime_is_announced_before_it_runs(capfd):
    numba = pytest.importorskip("numba")
    import wetclutch_runtime_boot as boot
    from numba.core import compiler

    original = compiler.compile_extra
    seen = []

    def spy(*args, **kwargs):
        seen.append(capfd.readouterr().err)  # what was said before the compilation ran
        return original(*args, **kwargs)

    compiler.compile_extra = spy
    saved = dict(boot._compiling)
    try:
        boot._compiling["count"] = 0
        boot._announce_compilations()
        assert numba.njit(cache=False)(lambda x: x + 1.5)(1.0) == 2.5
    finally:
        compiler.compile_extra = original
        boot._compiling.update(saved)
    assert seen and "is compiled now" in seen[0] and "rebuild the FMU" in seen[0]


# ---------------------------------------------------------------------------------------------
# The third-party masters: the self-contained system gives today's series, bit for bit
# ---------------------------------------------------------------------------------------------
RUN_MASTER = r'''
import sys
import numpy as np
from pathlib import Path
from wetclutch_core.cosim import masters
ssp, master, out = Path(sys.argv[1]), sys.argv[2], sys.argv[3]
masters.load_tbb()
run = {"libcosim": lambda: masters.run_libcosim(ssp, 1e-3, 4.0),
       "ecos": lambda: masters.run_ecos(ssp, 1e-3, 4.0, None),
       "fmpy.ssp": lambda: masters.run_fmpy_ssp(ssp, 1e-3, 4.0, None)}[master]()
np.savez(out, times=run.times, **{k.replace(".", "__"): v for k, v in run.series.items()})
'''


MASTERS = {"libcosim": "libcosimpy", "ecos": "ecospy", "fmpy.ssp": "fmpy"}


@pytest.fixture(scope="module")
def master_runs(portable_dist, cosim_dist, tmp_path_factory) -> dict[tuple[str, str], object]:
    """(master, "bound" | "portable") -> the finished process of that master running that
    system, with its series in ``out``; the independent runs go two at a time (the machine's
    two cores), each in a process of its own as before."""
    import importlib.util
    from concurrent.futures import ThreadPoolExecutor

    folder = tmp_path_factory.mktemp("masters")
    jobs = [(master, kind, dist) for master, module in MASTERS.items()
            if importlib.util.find_spec(module) is not None  # not imported: ecospy needs tbb
            for kind, dist in (("bound", cosim_dist), ("portable", portable_dist))]

    def run(job):
        master, kind, dist = job
        out = folder / f"{master}_{kind}.npz"
        done = subprocess.run([sys.executable, "-c", RUN_MASTER,
                               str(dist["WetClutchDrivetrain.ssp"]), master, str(out)],
                              capture_output=True, text=True, timeout=900)
        done.out = out
        return (master, kind), done

    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(pool.map(run, jobs))


@pytest.mark.parametrize("master", list(MASTERS))
def test_the_masters_run_the_self_contained_system_as_the_environment_bound_one(
        master_runs, master):
    import numpy as np

    if (master, "bound") not in master_runs:
        pytest.skip(f"{MASTERS[master]} is not installed")
    series = {}
    for kind in ("bound", "portable"):
        done = master_runs[(master, kind)]
        assert done.returncode == 0, done.stderr[-3000:]
        series[kind] = np.load(done.out)
    bound, portable = series["bound"], series["portable"]
    assert bound.files == portable.files
    for name in bound.files:  # the engagement and everything else: the same doubles
        assert np.array_equal(bound[name], portable[name], equal_nan=True), name


# ---------------------------------------------------------------------------------------------
# wetclutch build-fmu
# ---------------------------------------------------------------------------------------------
def test_build_fmu_without_the_fmu_extra_says_what_to_install_before_any_work(tmp_path,
                                                                              monkeypatch,
                                                                              capsys):
    from wetclutch_core import cli
    from wetclutch_core.commands import build_fmu as command

    monkeypatch.setitem(command.BUILD_NEEDS, "fmpy_not_installed_here", "fmpy")
    called = []
    monkeypatch.setattr(build_fmu, "build_all", lambda *a, **k: called.append(a) or ([], []))
    out = tmp_path / "d"
    assert cli.main(["build-fmu", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "needs fmpy, which is not installed: pip install 'wetclutch[fmu]'" in err
    assert called == [] and not out.exists()


def test_the_wheel_carries_the_build_code_and_the_fmu_sources():
    """What pyproject.toml ships (no wheel build here: that compiles the kernels): build_fmu,
    the fmu_src modules and every C source and header of the binary."""
    import fnmatch
    import tomllib

    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]
    setuptools = config["setuptools"]
    assert "build_fmu" in setuptools["py-modules"]
    include = setuptools["packages"]["find"]["include"]
    data = setuptools["package-data"]
    for package, folder in (("fmu_src", ROOT / "fmu_src"), ("fmu_src.c", ROOT / "fmu_src" / "c")):
        assert any(fnmatch.fnmatch(package, pattern) for pattern in include), package
        files = [p.name for p in folder.iterdir() if p.is_file() and p.suffix != ".py"]
        shipped = [f for f in files if any(fnmatch.fnmatch(f, g) for g in data.get(package, []))]
        assert sorted(shipped) == sorted(f for f in files if f.endswith((".c", ".h", ".csv")))
    assert any(p.suffix == ".c" for p in (ROOT / "fmu_src" / "c").iterdir())
