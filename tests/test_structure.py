"""The kernel's shape: light import, short modules and functions, no dependency on the studies
or the FMI layer (issue criteria: 700 lines a module, 120 a function)."""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

CORE = Path(__file__).resolve().parents[1] / "wetclutch_core"
KERNEL_FILES = sorted(list(CORE.glob("*.py")) + list((CORE / "physics").glob("*.py")))
HEAVY = ("dask", "distributed", "SALib", "lxml", "fmpy", "matplotlib", "pyarrow")


def test_importing_the_kernel_loads_no_study_or_fmi_dependency():
    code = ("import sys, wetclutch_core; "
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == ""


def test_kernel_modules_and_functions_are_short():
    for path in KERNEL_FILES:
        text = path.read_text(encoding="utf-8")
        assert text.count("\n") <= 700, path.name
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef):
                length = node.end_lineno - node.lineno + 1
                assert length <= 120, f"{path.name}:{node.name} has {length} lines"


def test_kernel_imports_nothing_from_studies_commands_cosim_or_the_solver_in_scenarios():
    for path in KERNEL_FILES:
        if path.name == "cli.py":
            continue  # the dispatcher, not the kernel
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module:
                for part in ("studies", "commands", "cosim", "fmu"):
                    assert part not in node.module.split("."), f"{path.name}: {node.module}"
                if path.name in ("scenarios.py", "interface.py", "units.py"):
                    assert node.module != "wetclutch_core.solver", path.name


#: the fitting studies whose command line moves into commands/ with the fitting framework
#: (issue 20 item 1, another change)
_CLI_NOT_YET_MOVED = ("calibration.py", "discrimination_study.py")


def test_the_command_line_lives_in_commands_and_the_studies_are_plain_functions():
    """No argparse in the studies or the co-simulation: flags are parsed in commands/ only."""
    offenders = []
    for path in sorted((CORE / "studies").rglob("*.py")) + sorted((CORE / "cosim").glob("*.py")):
        if path.name in _CLI_NOT_YET_MOVED or path.name == "ssp_package.py":
            continue  # ssp_package: the build script's own __main__
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module] if isinstance(node, ast.ImportFrom) else [])
            if "argparse" in names:
                offenders.append(str(path.relative_to(CORE)))
    assert offenders == []


def test_the_studies_and_the_cosimulation_import_nothing_from_the_commands():
    """Issue 29 item 26: what both need (the progress display, json_safe) lives below both
    (wetclutch_core.progress, wetclutch_core.jsonsafe); the imports point down only."""
    offenders = []
    for path in sorted((CORE / "studies").rglob("*.py")) + sorted((CORE / "cosim").glob("*.py")):
        if path.name in _CLI_NOT_YET_MOVED:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and (
                    node.module.startswith("wetclutch_core.commands")):
                offenders.append(f"{path.relative_to(CORE)}: {node.module}")
    assert offenders == []


#: pairs the machine's `duplicates` tool may list at the most (issue 29 item 26)
MAX_DUPLICATE_PAIRS = 6


def test_duplicated_code_is_at_most_six_pairs():
    """Issue 29 item 26: `duplicates` (the development machine's tool, not shipped: skipped
    where it is not on PATH or could not read the whole tree) lists 6 pairs or fewer.  Those
    kept are look-alikes, not one logic twice (the report of the change that cut them)."""
    tool = shutil.which("duplicates")
    if tool is None:
        pytest.skip("the `duplicates` tool is not installed here")
    root = CORE.parent
    done = subprocess.run([tool, "--most", "40", "--seconds", "120"], cwd=root,
                          capture_output=True, text=True, timeout=300)
    if "incomplete:" in done.stdout:
        pytest.skip(f"`duplicates` did not read the whole tree: {done.stdout[-300:]}")
    found = re.match(r"(\d+) pairs? of places", done.stdout)
    count = int(found.group(1)) if found else 0
    assert found or done.stdout.startswith("no duplicates"), done.stdout[:300]
    assert count <= MAX_DUPLICATE_PAIRS, done.stdout


def test_the_c_runtime_starts_cpython_in_one_place():
    """Both ways the FMU binary starts Python (the recorded environment's interpreter and a
    self-contained FMU's own runtime) go through one isolated initialization
    (fmu_src/c/python_runtime.c, initialize_isolated)."""
    source = (CORE.parent / "fmu_src" / "c" / "python_runtime.c").read_text(encoding="utf-8")
    for call in ("api.Py_PreInitialize(", "api.Py_InitializeFromConfig(",
                 "api.PyConfig_InitIsolatedConfig(", "api.Py_SetPythonHome("):
        assert source.count(call) == 1, call
    assert source.count("initialize_isolated(") == 3  # the definition and its two callers
