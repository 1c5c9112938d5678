"""Issue 29 item 24: the README's example commands run as tests, as written.

Every ``wetclutch ...`` line of the README's bash blocks is one test, run with the README's
own flags (the default ``--t-end`` where it gives none) in a fresh temporary folder, through
the installed console script's module.  A command that reads a file another README command
writes (``plot run.csv``, ``sweep ... --resume``) first runs that command in the same folder
(or, where an earlier test of the session ran it as written, starts from a copy of what it
wrote: the 400-point sweep and the 200-evaluation optimisation run once, not twice);
``cosim`` finds the ``dist/`` that ``python build_fmu.py`` builds (the session's build).
Lines that are templates (``sweep ... --scheduler tcp://HOST:8786``) are named and skipped
with the reason; ``COMMAND --help`` runs for every command.  They are slow (the paper's
4 s scenario, a 600 s run, 400-point sweeps, the full study): ``-m "not slow"`` leaves them
out, the full suite runs them.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"

pytestmark = pytest.mark.slow


def readme_commands() -> list[str]:
    """The ``wetclutch`` lines of the README's bash blocks, comments stripped, in order."""
    commands, in_bash = [], False
    for line in README.read_text(encoding="utf-8").splitlines():
        if line.startswith("```"):
            in_bash = line.strip() == "```bash"
            continue
        text = line.split(" #", 1)[0].strip()
        if in_bash and text.startswith("wetclutch"):
            commands.append(text)
        elif in_bash and "&& wetclutch" in text:  # the quick start: pip install . && ...
            commands.append(text.split("&&", 1)[1].strip())
    return commands


COMMANDS = readme_commands()

#: template lines: what they stand for cannot run here
TEMPLATES = {"wetclutch sweep ... --scheduler tcp://HOST:8786":
             "needs a Dask cluster at HOST (tests/test_sweep.py runs one on a LocalCluster)"}


def _expanded(command: str, index: int) -> list[list[str]]:
    """The argv lists to run for README line ``index``: its prerequisites, then itself."""
    if command == "wetclutch COMMAND --help":
        from wetclutch_core.cli import COMMANDS as NAMES

        return [["wetclutch", name, "--help"] for name in NAMES]
    if command.startswith("wetclutch sweep ... "):  # "the same sweep" with one more flag
        previous = next(c for c in reversed(COMMANDS[:index])
                        if c.startswith("wetclutch sweep ") and "..." not in c)
        return [shlex.split(previous), shlex.split(previous) + shlex.split(command)[3:]]
    argv = shlex.split(command)
    needed = []
    for earlier in COMMANDS[:index]:
        writes = re.findall(r"--out (\S+)", earlier)
        # a later line reading what an earlier one wrote: the file, or a file in its folder
        if any((w in argv[2:] or any(a.startswith(w.rstrip("/") + "/") for a in argv[2:]))
               and f"--out {w}" not in command for w in writes):
            needed.append(shlex.split(earlier))
    return [*needed, argv]


def test_the_readme_has_its_examples():
    assert "wetclutch simulate" in COMMANDS  # the quick start
    assert any(c.startswith("wetclutch sweep ") for c in COMMANDS)
    assert any(c.startswith("wetclutch reproduce ") for c in COMMANDS)


@pytest.mark.parametrize("index", range(len(COMMANDS)), ids=COMMANDS)
def test_a_readme_example_runs_as_written(index, tmp_path, request):
    command = COMMANDS[index]
    if command in TEMPLATES:
        pytest.skip(f"{command!r}: {TEMPLATES[command]}")
    if command.startswith("wetclutch cosim"):
        # the README builds dist/ first (`python build_fmu.py`, its previous block): the
        # session's build of every artefact stands for it, copied to this folder's dist/
        (tmp_path / "dist").mkdir()
        for name, path in request.getfixturevalue("cosim_dist").items():
            shutil.copy(path, tmp_path / "dist" / name)
    *needed, argv = _expanded(command, index)
    for earlier in needed:
        if tuple(earlier) in _DONE:  # an earlier test ran it as written: its files, not a rerun
            shutil.copytree(_DONE[tuple(earlier)], tmp_path, dirs_exist_ok=True, symlinks=True)
        else:
            _run(earlier, tmp_path)
    _run(argv, tmp_path)


#: README lines (argv) that ran to exit 0 in this session -> the folder holding what they wrote
_DONE: dict[tuple[str, ...], Path] = {}


def _run(argv: list[str], folder: Path) -> None:
    """Run one README line in ``folder``; it must exit 0 without a traceback.  A line that
    writes files (``--out``) is remembered in :data:`_DONE` for the lines that read them."""
    done = subprocess.run([sys.executable, "-m", "wetclutch_core.cli", *argv[1:]],
                          cwd=folder, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, (argv, done.stdout[-2000:], done.stderr[-3000:])
    assert "Traceback" not in done.stderr, (argv, done.stderr[-3000:])
    if "--out" in argv:
        kept = folder.parent / f"{folder.name}_as_written"
        shutil.copytree(folder, kept, symlinks=True, dirs_exist_ok=True)
        _DONE[tuple(argv)] = kept
