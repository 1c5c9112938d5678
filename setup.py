"""Build hook of ``pip install .``: the wheel carries numba's cache of the compiled kernels.

Without it the first ``wetclutch simulate`` after an install compiles every kernel (12-45 s,
measured); with it the first run loads them (docs/FMU.md, "First start").  After setuptools has
copied the package into ``build_lib``, :func:`wetclutch_core._jit.warm_cache` runs there in a
child interpreter, which writes numba's index and object files into ``build_lib``'s
``__pycache__`` folders; bdist_wheel packs them with the sources.  numba keys the cache on the
sources' content, its own version and the CPU, so it is valid wherever the wheel is installed
on a machine like the one that built it (``pip install .`` builds on the target machine), and
ignored (the kernels compile as before) anywhere else.  A failed warm-up only costs the first
start: the build goes on with a message.  Editable installs compile into the checkout on first
use instead.  The rest of the configuration is in pyproject.toml.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

#: The warm-up, run in ``build_lib`` by a child interpreter (argv[1] = build_lib).
WARM_UP = ("import sys; sys.path.insert(0, sys.argv[1]); "
           "from wetclutch_core._jit import warm_cache; "
           "print('wetclutch: numba kernels compiled into the wheel', warm_cache())")


#: the model-discrimination study (docs/discrimination: records, summary, history, ablation)
#: ships read-only in the wheel, for reports run away from the checkout (issue 29 item 21)
STUDY = Path(__file__).resolve().parent / "docs" / "discrimination"
SHIPPED_STUDY = Path("wetclutch_core") / "study_data" / "discrimination"


def ship_study(build_lib: Path) -> None:
    """Copy the checkout's study into ``build_lib`` (studies.discrimination_study reads it
    when the package is installed without a checkout)."""
    if not STUDY.is_dir():
        return
    dest = build_lib / SHIPPED_STUDY
    dest.mkdir(parents=True, exist_ok=True)
    for f in sorted(STUDY.iterdir()):
        if f.is_file() and f.suffix in (".json", ".csv"):
            (dest / f.name).write_bytes(f.read_bytes())


class BuildPyWithKernels(build_py):
    """build_py, then numba's cache of every kernel written into build_lib."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return
        build_lib = str(Path(self.build_lib).resolve())
        ship_study(Path(build_lib))
        env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_CACHE")}
        try:
            done = subprocess.run([sys.executable, "-c", WARM_UP, build_lib], env=env,
                                  capture_output=True, text=True, timeout=1800)
        except (OSError, subprocess.TimeoutExpired) as exc:
            print(f"wetclutch: numba kernels not compiled at build time ({exc}); the first run "
                  "compiles them", file=sys.stderr)
            return
        if done.returncode != 0:
            print("wetclutch: numba kernels not compiled at build time; the first run compiles "
                  f"them:\n{done.stderr.strip()[-2000:]}", file=sys.stderr)
        else:
            print(done.stdout.strip())


setup(cmdclass={"build_py": BuildPyWithKernels})
