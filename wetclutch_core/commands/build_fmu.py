"""``wetclutch build-fmu``: the three FMUs and the .ssp from the installed package.

The build code (``build_fmu.py``) and the FMU sources (``fmu_src/``, the C binary's sources
included) ship in the wheel as top-level ``build_fmu`` and ``fmu_src``, so a ``pip install .``
builds the artefacts without a checkout (docs/FMU.md, "Build and check").
"""

from __future__ import annotations

import argparse
import importlib.util
import shutil
from pathlib import Path

#: What the build needs beyond the install's dependencies: importable name -> pip name.
BUILD_NEEDS = {"fmpy": "fmpy", "lxml": "lxml", "pythonfmu": "pythonfmu"}
VALIDATES_ALL_ARGUMENTS = True


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("dist"), metavar="DIR",
                        help="output folder, created if missing (default: ./dist)")
    parser.add_argument("--environment-bound", action="store_true",
                        help="the small FMUs that run this Python environment (it must stay "
                             "where it is) instead of self-contained ones with their own "
                             "Python runtime (the default)")


def missing_requirements() -> list[str]:
    """The build's problems known before any work: packages and tools that are missing."""
    problems = []
    absent = [pip for name, pip in BUILD_NEEDS.items() if importlib.util.find_spec(name) is None]
    if absent:
        problems.append(f"needs {', '.join(absent)}, which {'is' if len(absent) == 1 else 'are'}"
                        " not installed: pip install 'wetclutch[fmu]'")
    if not (shutil.which("gcc") or shutil.which("cc")):
        problems.append("needs a C compiler for the FMU binary (gcc or cc; $CC)")
    if importlib.util.find_spec("build_fmu") is None:
        problems.append("the build code (build_fmu, fmu_src) is not installed with this "
                        "package: reinstall it with `pip install .` from the project")
    return problems


def run(args: argparse.Namespace) -> int:
    """Build wetclutch.fmu, drivetrain_inertia.fmu, pressure_profile.fmu and
    WetClutchDrivetrain.ssp into --out and validate each (FMI 2.0 XSD, fmpy's validation, a
    short simulation; the .ssp against the SSP 1.0 schemas).  Self-contained FMUs by default:
    each carries its own Python runtime and runs on any Linux x86_64 host.  Exit status 1 when
    an artefact has a problem (listed), 2 when the build cannot start."""
    from wetclutch_core.commands.args import output_folder_problems, raise_problems

    problems = list(getattr(args, "unrecognized_arguments_problems", []))
    problems += missing_requirements()
    problems += output_folder_problems(str(args.out), "--out")
    raise_problems(problems, "build-fmu")
    import build_fmu

    args.out.mkdir(parents=True, exist_ok=True)
    _, found = build_fmu.build_all(args.out, self_contained=not args.environment_bound)
    return 1 if found else 0
