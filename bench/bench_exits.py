"""Exit robustness of the FMUs in non-Python hosts (prints counts, asserts nothing).

    python bench/bench_exits.py [--dist dist] [--runs 50] [--fmucheck PATH]
                                [--env-runs 3] [--other-python-home DIR]

Runs each FMU ``--runs`` times in the C host of tests/c_host (compiled here; 60 resp. 100
steps of 1 ms with a state replay, a refused value and a NaN input) and, if ``--fmucheck``
names an FMU Compliance Checker binary, as many ``fmuCheck -h 1e-3 -s 0.1`` runs; every run's
stdout/stderr go to files, with LD_PRELOAD, PYTHONHOME and PYTHONPATH removed from the
environment.  Prints per FMU and host the number of clean exits (status 0), the distinct exit
statuses, and for the C host how many runs gave the same result line as the first.

With ``--fmucheck``, also the host environments of docs/FMU.md ("What a host needs"), each
``--env-runs`` times per FMU in fmuCheck: ``PYTHONHOME=/nonexistent``, ``PYTHONHOME`` of another
installed Python (``--other-python-home``, default: the first of ~/.pyenv/versions and /usr whose
Python minor version differs from this one's), ``WETCLUTCH_PYTHON_HOME=/nonexistent``, a version
mismatch (``WETCLUTCH_PYTHON_LIBRARY`` = the other Python's libpython) and a deleted build
environment (a copy of the clutch FMU whose record names a removed venv).  Per case: exit
statuses (a crash is a signal, negative), whether the fmuCheck log carries the FMU's message and
the variable that fixes it, and fmuCheck's warnings about '#' in log messages.
"""

from __future__ import annotations

import argparse
import glob
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRUBBED = ("LD_PRELOAD", "PYTHONHOME", "PYTHONPATH")
#: Per FMU: steps, outputs, start values, refused set, NaN input (as in tests/test_fmu_binary).
CASES = {
    "wetclutch": (60, ("torque", "omega_out", "gap[1]"), {}, ("k_s", -1.0), "p_control"),
    "drivetrain_inertia": (100, ("torque", "omega", "twist"), {"omega_hub": 50.0},
                           ("I_load", -1.0), "omega_hub"),
}


def compile_host(folder: Path) -> Path:
    import fmpy

    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        raise SystemExit("no C compiler")
    exe = folder / "fmi2_cs_host"
    subprocess.run([compiler, "-std=c99", "-O2", f"-I{Path(fmpy.__file__).parent / 'c-code'}",
                    "-o", str(exe), str(ROOT / "tests" / "c_host" / "fmi2_cs_host.c"), "-ldl",
                    "-lm"], check=True)
    return exe


def host_command(host: Path, fmu: Path, folder: Path) -> list[str]:
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    unzipped = folder / fmu.stem
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(unzipped)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    steps, outputs, start, (refused, bad), nan_input = CASES[fmu.stem]
    command = [str(host), "-n", str(steps), "-r", "-e", f"{vr[refused]}={bad!r}", "-d",
               str(vr[nan_input])]
    for name in outputs:
        command += ["-o", str(vr[name])]
    for name, value in start.items():
        command += ["-s", f"{vr[name]}={value!r}"]
    binary = unzipped / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    return command + [str(binary), (unzipped / "resources").as_uri(), md.guid]


def run_all(commands: list[list[str]], folder: Path) -> list[tuple[int, str]]:
    env = {k: v for k, v in os.environ.items() if k not in SCRUBBED}

    def one(k: int) -> tuple[int, str]:
        out, err = folder / f"run{k}.out", folder / f"run{k}.err"
        with out.open("w") as stdout, err.open("w") as stderr:
            code = subprocess.run(commands[k], stdout=stdout, stderr=stderr, env=env,
                                  cwd=folder).returncode
        result = next((s for s in out.read_text().splitlines() if s.startswith("RESULT")), "")
        return code, result

    with ThreadPoolExecutor(max_workers=2) as pool:
        return list(pool.map(one, range(len(commands))))


def report(label: str, runs: list[tuple[int, str]]) -> None:
    codes = Counter(code for code, _ in runs)
    same = sum(result == runs[0][1] for _, result in runs)
    agreement = f"   same result as run 1: {same}/{len(runs)}" if runs[0][1] else ""
    print(f"  {label:40s} clean exits {codes.get(0, 0):3d}/{len(runs)}   statuses "
          f"{dict(sorted(codes.items()))}{agreement}")


def other_python_home() -> Path | None:
    """An installed Python whose minor version differs from the running one (its prefix)."""
    mine = f"python{sys.version_info[0]}.{sys.version_info[1]}"
    def version(path: str) -> tuple[int, ...]:
        return tuple(int(x) for x in Path(path).name.split(".") if x.isdigit())

    candidates = sorted(glob.glob(os.path.expanduser("~/.pyenv/versions/3.*")), key=version,
                        reverse=True) + ["/usr"]
    for home in map(Path, candidates):
        versions = [p.name for p in (home / "lib").glob("python3.*") if (p / "os.py").is_file()]
        if versions and mine not in versions and list((home / "lib").glob("libpython3*.so*")):
            return home
    return None


def deleted_environment_copy(fmu: Path, folder: Path) -> Path:
    """A copy of ``fmu`` whose environment record names a venv that does not exist (as after
    ``rm -rf .venv``): executable, prefix and the venv's sys.path entries moved away."""
    copy = folder / fmu.name
    member = "resources/python_environment.txt"
    with zipfile.ZipFile(fmu) as zf:
        record = zf.read(member).decode()
    gone = "/nonexistent/deleted-venv"
    lines = [line.replace(sys.prefix, gone) for line in record.splitlines()
             if not (line.startswith("path=") and sys.prefix in line)]
    shutil.copy2(fmu, copy)
    sys.path.insert(0, str(ROOT / "fmu_src"))
    from fmu_binary import rewrite_zip

    rewrite_zip(copy, {member: ("\n".join(lines) + "\n").encode()})
    return copy


def environment_cases(dist: Path, folder: Path, other: Path | None) -> list[tuple]:
    """(label, FMU, environment overrides, texts the log must carry) of every host
    environment of the docstring."""
    cases = [("PYTHONHOME=/nonexistent", {"PYTHONHOME": "/nonexistent"},
              ("PYTHONHOME=/nonexistent is ignored", "WETCLUTCH_PYTHON_EXECUTABLE")),
             ("WETCLUTCH_PYTHON_HOME=/nonexistent", {"WETCLUTCH_PYTHON_HOME": "/nonexistent"},
              ("did not start", "Unset WETCLUTCH_PYTHON_HOME"))]
    if other is not None:
        library = sorted((other / "lib").glob("libpython3*.so*"))[0]
        cases += [(f"PYTHONHOME={other}", {"PYTHONHOME": str(other)},
                   (f"PYTHONHOME={other} is ignored",)),
                  (f"WETCLUTCH_PYTHON_LIBRARY={library.name}",
                   {"WETCLUTCH_PYTHON_LIBRARY": str(library)},
                   ("but the FMU's environment is Python", "WETCLUTCH_PYTHON_EXECUTABLE"))]
    found = []
    for name in CASES:
        found += [(f"{name}.fmu, {label}", dist / f"{name}.fmu", env, texts)
                  for label, env, texts in cases]
    deleted = folder / "deleted_env"
    deleted.mkdir()
    found.append(("wetclutch.fmu, deleted build venv",
                  deleted_environment_copy(dist / "wetclutch.fmu", deleted), {},
                  ("no longer exists", "WETCLUTCH_PYTHON_EXECUTABLE")))
    return found


def run_environment_cases(fmucheck: Path, dist: Path, folder: Path, runs: int,
                          other: Path | None) -> None:
    print(f"host environments in fmuCheck, {runs} run(s) each (other Python: {other}):")
    base = {k: v for k, v in os.environ.items() if k not in SCRUBBED}
    base.pop("WETCLUTCH_PYTHON_HOME", None)
    for k, (label, fmu, overrides, texts) in enumerate(environment_cases(dist, folder, other)):
        work = folder / f"env{k}"
        work.mkdir()
        codes, carried, hash_warnings = Counter(), 0, 0
        for r in range(runs):
            (work / f"tmp{r}").mkdir()
            log = work / f"log{r}.txt"
            code = subprocess.run([str(fmucheck), "-l", "3", "-h", "1e-3", "-s", "0.05", "-o",
                                   f"out{r}.csv", "-e", log.name, "-t", f"tmp{r}",
                                   str(fmu.resolve())], cwd=work, env={**base, **overrides},
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  timeout=600).returncode
            codes[code] += 1
            text = log.read_text(errors="replace")
            carried += all(t in text for t in texts)
            hash_warnings += sum("LOGGER" in line and "'#'" in line
                                 for line in text.splitlines())
        crashes = sum(n for c, n in codes.items() if c < 0)
        print(f"  {label:58s} statuses {dict(sorted(codes.items()))} crashes {crashes}   "
              f"log carries the FMU's message and fix: {carried}/{runs}   "
              f"'#' warnings: {hash_warnings}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dist", type=Path, default=ROOT / "dist")
    parser.add_argument("--runs", type=int, default=50)
    parser.add_argument("--fmucheck", type=Path, default=None)
    parser.add_argument("--env-runs", type=int, default=3,
                        help="fmuCheck runs per host environment (0: skip them)")
    parser.add_argument("--other-python-home", type=Path, default=None,
                        help="prefix of another installed Python (default: searched)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_exits_") as tmp:
        folder = Path(tmp)
        host = compile_host(folder)
        print(f"{args.runs} runs per FMU and host, output to files, {', '.join(SCRUBBED)} unset")
        for name in CASES:
            fmu = args.dist / f"{name}.fmu"
            if not fmu.is_file():
                print(f"{fmu} not found: run `python build_fmu.py` first", file=sys.stderr)
                return 2
            work = folder / f"{name}_host"
            work.mkdir()
            command = host_command(host, fmu, folder)
            report(f"{name}.fmu in tests/c_host", run_all([command] * args.runs, work))
            if args.fmucheck:
                check = folder / f"{name}_fmucheck"
                check.mkdir()
                commands = []
                for k in range(args.runs):
                    (check / f"tmp{k}").mkdir()
                    commands.append([str(args.fmucheck), "-h", "1e-3", "-s", "0.1", "-o",
                                     f"out{k}.csv", "-e", f"log{k}.txt", "-t", f"tmp{k}",
                                     str(fmu.resolve())])
                runs = run_all(commands, check)
                report(f"{name}.fmu in fmuCheck", runs)
                clean_logs = sum("0 Error(s)" in (check / f"log{k}.txt").read_text()
                                 for k in range(args.runs))
                print(f"  {'':40s} fmuCheck logs with 0 errors: {clean_logs}/{args.runs}")
        if args.fmucheck and args.env_runs > 0:
            run_environment_cases(args.fmucheck, args.dist, folder, args.env_runs,
                                  args.other_python_home or other_python_home())
    return 0


if __name__ == "__main__":
    sys.exit(main())
