"""First start with an empty numba cache: the CLI after ``pip install .``, the FMU after
``python build_fmu.py`` (prints seconds, asserts nothing).

    python bench/bench_startup.py [--wheel FILE.whl] [--dist DIR] [--skip-cli] [--skip-fmu]
                                  [--json FILE]

CLI: builds the wheel as ``pip install .`` does (``pip wheel . --no-deps``: setup.py compiles
the kernels into it; ``--wheel`` reuses one), installs it into a fresh folder (``pip install
--target``, the running environment's numpy/numba as in a fresh venv) and times the first
``wetclutch simulate`` in a new process, once as installed and once with numba's cache files
deleted from the install (what the first start cost before the wheel carried them).
FMU: times, in new processes with an empty per-user cache (a fresh ``XDG_CACHE_HOME``), the
clutch FMU's ``fmi2Instantiate`` and its first ``fmi2DoStep`` (fmpy's FMU2Slave, the bundled
core: ``WETCLUTCH_FMU_CORE=bundled``), and the same with the numba cache files removed from a
copy of the FMU; and the whole run of one step in the C host (tests/c_host), a non-Python host.
``--dist`` names the build_fmu.py output (default dist/).  Machine load changes every figure:
the load average is printed; compare the ratios.  ``--json docs/measurements.json`` also
records the figures as its ``bench_startup`` entry (a part skipped keeps the entry's previous
one), which docs/FMU.md's "First start" renders (``python -m
wetclutch_core.commands.docs_figures``).
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "fmu_src"))

FMU_PROBE = r"""
import sys, time
t0 = time.perf_counter()
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu = sys.argv[1]
md = read_model_description(fmu)
unzipped = extract(fmu)
slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
t1 = time.perf_counter()
slave.instantiate()
t2 = time.perf_counter()
slave.setupExperiment(startTime=0.0)
slave.enterInitializationMode()
slave.exitInitializationMode()
slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
t3 = time.perf_counter()
print(f"{t2 - t1:.3f} {t3 - t2:.3f} {t3 - t0:.3f}")
"""


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.1f} (1 min), {five:.1f} (5 min), {os.cpu_count()} cores"


def run_figures(wall_s: float) -> dict[str, float]:
    """One timed run for the record: its wall time, the CPU time of the last :func:`timed`
    child and the 1-minute load average."""
    return {"wall_s": wall_s, "cpu_s": LAST_CPU[0], "load_average": os.getloadavg()[0]}


#: CPU seconds (user + system) of the last :func:`timed` child: the figure the machine's load
#: changes least (wall time on 2 cores shared by several jobs grows with the load average).
LAST_CPU = [0.0]


def timed(command: list[str], env: dict | None = None, cwd: Path | None = None) -> tuple[float,
                                                                                          str]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, env=env, cwd=cwd)
    elapsed = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    LAST_CPU[0] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{done.stdout[-2000:]}{done.stderr[-2000:]}")
    return elapsed, done.stdout


def strip_numba_cache(folder: Path) -> int:
    files = list(folder.rglob("__pycache__/*.nb[ic]"))
    for path in files:
        path.unlink()
    return len(files)


def bench_cli(wheel: Path | None, work: Path) -> dict:
    """Time the first ``wetclutch simulate`` of the wheel's install, with the wheel's numba
    cache and with it deleted; the record's ``cli`` part."""
    if wheel is None:
        print("building the wheel (pip wheel . --no-deps: compiles the kernels) ...", flush=True)
        seconds, _ = timed([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w",
                            str(work / "wheel"), str(ROOT)])
        wheel = next((work / "wheel").glob("wetclutch-*.whl"))
        print(f"  wheel built in {seconds:.0f} s: {wheel.name}")
    with zipfile.ZipFile(wheel) as zf:
        cached = sum(n.endswith((".nbi", ".nbc")) for n in zf.namelist())
    print(f"  numba cache files in the wheel: {cached}")
    results = {}
    for label, strip in (("as installed (the wheel's cache)", False),
                         ("numba cache files deleted (compiles)", True)):
        target = work / ("cold" if strip else "warm")
        timed([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target",
               str(target), str(wheel)])
        if strip:
            print(f"  deleted {strip_numba_cache(target)} cache files")
        env = dict(os.environ, PYTHONPATH=str(target))
        env.pop("NUMBA_CACHE_DIR", None)
        code = "import sys; from wetclutch_core.cli import main; sys.exit(main(['simulate']))"
        check = "import wetclutch_core, sys; print(wetclutch_core.__file__)"
        where = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True,
                               env=env, cwd=work).stdout.strip()
        assert where.startswith(str(target)), where
        seconds, _ = timed([sys.executable, "-c", code], env=env, cwd=work)
        results["compiled" if strip else "cached"] = run_figures(seconds)
        print(f"  first `wetclutch simulate`, {label}: {seconds:.1f} s wall, {LAST_CPU[0]:.1f} s "
              f"CPU ({load()})", flush=True)
    print("  ratio compiled / shipped cache: "
          f"{results['compiled']['wall_s'] / results['cached']['wall_s']:.1f}")
    return results


def bench_fmu(dist: Path, work: Path) -> dict:
    """Time the clutch FMU's first start in fmpy (with its cache and with the cache files
    removed) and in the C host; the record's ``fmu`` part."""
    fmu = dist / "wetclutch.fmu"
    if not fmu.is_file():
        raise SystemExit(f"{fmu} not found: run `python build_fmu.py` first")
    with zipfile.ZipFile(fmu) as zf:
        cached = sum(n.endswith((".nbi", ".nbc")) for n in zf.namelist())
    print(f"  numba cache files in {fmu.name}: {cached}")
    stripped = work / "stripped" / fmu.name
    stripped.parent.mkdir()
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(stripped, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            if not info.filename.endswith((".nbi", ".nbc")):
                dst.writestr(info, src.read(info))
    results: dict = {"kind": fmu_kind(fmu)}
    for label, path in (("as built (its cache)", fmu), ("cache files removed", stripped)):
        cache_home = Path(tempfile.mkdtemp(prefix="xdg_", dir=work))  # empty per-user cache
        env = dict(os.environ, WETCLUTCH_FMU_CORE="bundled", XDG_CACHE_HOME=str(cache_home))
        _, out = timed([sys.executable, "-c", FMU_PROBE, str(path)], env=env, cwd=work)
        instantiate, first_step, process = (float(x) for x in out.split()[-3:])
        results["fmpy_compiled" if path == stripped else "fmpy_cached"] = {
            **run_figures(process), "instantiate_s": instantiate, "first_step_s": first_step}
        print(f"  fmpy host, bundled core, {label}: fmi2Instantiate {instantiate:.1f} s, "
              f"first fmi2DoStep {first_step:.1f} s, process {process:.1f} s wall, "
              f"{LAST_CPU[0]:.1f} s CPU ({load()})", flush=True)
    host = compile_host(work)
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    unzipped = work / "unzipped"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(unzipped)
    binary = unzipped / "binaries" / "linux64" / "wetclutch.so"
    cache_home = Path(tempfile.mkdtemp(prefix="xdg_", dir=work))
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONHOME", "PYTHONPATH")}
    env.update(WETCLUTCH_FMU_CORE="bundled", XDG_CACHE_HOME=str(cache_home))
    seconds, _ = timed([str(host), "-n", "1", str(binary), (unzipped / "resources").as_uri(),
                        md.guid], env=env, cwd=work)
    print(f"  C host (tests/c_host), bundled core, empty user cache: load + instantiate + one "
          f"step + exit {seconds:.1f} s wall, {LAST_CPU[0]:.1f} s CPU ({load()})")
    results["c_host"] = run_figures(seconds)
    return results


def fmu_kind(fmu: Path) -> str:
    """self-contained or environment-bound (the FMU's resources/python_environment.txt)."""
    with zipfile.ZipFile(fmu) as archive:
        names = archive.namelist()
        record = "resources/python_environment.txt"
        bundled = record in names and b"runtime=bundled" in archive.read(record)
    return "self-contained" if bundled else "environment-bound"


def compile_host(folder: Path) -> Path:
    import fmpy

    exe = folder / "fmi2_cs_host"
    subprocess.run([shutil.which("gcc") or "cc", "-std=c99", "-O2",
                    f"-I{Path(fmpy.__file__).parent / 'c-code'}", "-o", str(exe),
                    str(ROOT / "tests" / "c_host" / "fmi2_cs_host.c"), "-ldl", "-lm"],
                   check=True)
    return exe


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--wheel", type=Path, default=None, help="reuse this wheel")
    parser.add_argument("--dist", type=Path, default=ROOT / "dist")
    parser.add_argument("--skip-cli", action="store_true")
    parser.add_argument("--skip-fmu", action="store_true")
    parser.add_argument("--json", metavar="FILE",
                        help="also record the figures as FILE's bench_startup entry")
    args = parser.parse_args(argv)
    args.dist = args.dist.resolve()  # the runs below start in a scratch folder
    if args.wheel is not None:
        args.wheel = args.wheel.resolve()
    if not args.skip_fmu and not (args.dist / "wetclutch.fmu").is_file():
        parser.error(f"{args.dist / 'wetclutch.fmu'} not found: run `python build_fmu.py` "
                     "first, or give --dist DIR (or --skip-fmu)")
    if args.wheel is not None and not args.wheel.is_file():
        parser.error(f"--wheel {args.wheel}: no such file")
    parts = {}
    with tempfile.TemporaryDirectory(prefix="bench_startup_") as tmp:
        work = Path(tmp)
        if not args.skip_cli:
            print("CLI: first `wetclutch simulate` after `pip install .`")
            parts["cli"] = bench_cli(args.wheel, work)
        if not args.skip_fmu:
            print("FMU: first instantiation after `python build_fmu.py`, empty per-user cache")
            parts["fmu"] = bench_fmu(args.dist, work)
    if args.json and parts:
        import datetime
        import json

        for part in parts.values():  # a part kept from an earlier run keeps its own date
            part["date"] = datetime.date.today().isoformat()

        sys.path.insert(0, str(ROOT))
        from wetclutch_core.studies.docs_figures import record_measurement

        path = Path(args.json)
        old = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
        entry = {k: v for k, v in old.get("bench_startup", {}).items()
                 if k in ("cli", "fmu")}
        entry.update(parts)
        print(f"figures -> {record_measurement('bench_startup', entry, path)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
