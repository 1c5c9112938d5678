"""Benchmark the co-simulation master on the paper scenario (prints figures, asserts none).

    python bench/bench_cosim.py [--ssp dist/WetClutchDrivetrain.ssp] [--step 1e-3] [--repeat 3]
                                [--libcosim-only | --profile]

First the shipped .ssp in libcosim (stepping only) against the clutch kernel alone doing the
same steps, the ratio of issue 22 (target <= 3).

``--profile``: what that time is made of. The package again, with every FMU's binary swapped
for the profiling build (fmu_src/c/fmi2_instance.h, ``-DWETCLUTCH_PROFILE``; compiled into a
temporary copy, never shipped): per FMU, the calls and microseconds per call of the compiled
and the Python doSteps, fmi2GetReal and fmi2SetReal inside libcosim; and the same package with
every doStep answered without work (``WETCLUTCH_PROFILE_NULL_STEP``): libcosim's own cost for
this system (its connections, transfers and thread hand-offs).

For each coupling method of the project's master and for the monolithic clutch FMU: best-of
wall time of the stepping loop (instantiation excluded), FMU doSteps per communication step,
time per communication step, the ratio to the monolithic run (the machine is shared: compare
ratios); then one run of each installed third-party master (libcosim, ecos, fmpy.ssp) on the
package, whole run including loading.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def libcosim_versus_kernel(system, step: float, repeat: int) -> None:
    """The shipped .ssp in libcosim (stepping only: steps 2..n, loading, instantiation and the
    first step, in which libcosim initialises the system, excluded) against the clutch kernel
    alone doing the same steps (Stepper.advance at every communication point, the pressure
    set per step), and libcosim stepping three trivial FMUs (its own cost), back to back in
    ``repeat`` rounds (``study.speed_rounds``); prints every round's ratio, their median, the
    median round's figures (target <= 3) and the first step."""
    from wetclutch_core.cosim.study import speed_rounds

    try:
        speed = speed_rounds(system, step, repeat)
    except ImportError as exc:
        print(f"libcosim not installed ({exc})")
        return
    n = speed["timed_steps"]
    print(f"shipped .ssp in libcosim, h = {step:g} s, steps 2..{n + 1}, against the kernel "
          f"alone (Stepper.advance x {n}), {repeat} rounds back to back: ratio per round "
          + ", ".join(f"{r['ratio']:.2f}" for r in speed["rounds"])
          + f"; median {speed['ratio']:.2f} (target <= 3)")
    wall, kernel, floor = (speed[k] for k in ("libcosim_wall_s", "kernel_wall_s",
                                              "libcosim_floor_wall_s"))
    print(f"the median round: libcosim {wall:.3f} s, kernel alone {kernel:.3f} s "
          f"(ratio {wall / kernel:.2f}); libcosim alone (three trivial FMUs, the master's own "
          f"stepping) {floor:.3f} s = {floor / kernel:.2f} x the kernel alone; the three FMUs' "
          f"steps and exchange {wall - floor:.3f} s = {(wall - floor) / kernel:.2f} x")
    firsts = ", ".join(f"{r['first_step_s']:.3f}" for r in speed["rounds"])
    print("first step (libcosim initialises the system: start values, parameter bindings, "
          f"initial-value iterations, and the FMUs' first step): per round {firsts} s")


def profiling_copy(ssp: Path, binary: bytes, target: Path) -> None:
    """``ssp`` copied to ``target`` with every FMU's ``binaries/linux64/*.so`` replaced by
    ``binary`` (the FMU binary is one program for every model identifier)."""
    import io
    import zipfile

    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            blob = zin.read(item)
            if item.filename.endswith(".fmu"):
                buffer = io.BytesIO()
                with zipfile.ZipFile(io.BytesIO(blob)) as fin, \
                        zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as fout:
                    for entry in fin.infolist():
                        data = fin.read(entry)
                        if entry.filename.startswith("binaries/linux64/") \
                                and entry.filename.endswith(".so"):
                            data = binary
                        fout.writestr(entry, data)
                blob = buffer.getvalue()
            zout.writestr(item, blob)


def profile_package(system, step: float, repeat: int) -> None:
    """Per-FMU costs inside libcosim and libcosim's own cost for the package (module
    docstring, ``--profile``), ``repeat`` rounds with the kernel alone in each."""
    import json
    import os
    import tempfile

    sys.path.insert(0, str(ROOT / "fmu_src"))
    import fmu_binary

    from wetclutch_core.cosim import masters
    from wetclutch_core.cosim.study import kernel_alone_time

    n = round(system.stop_time / step) - 1
    with tempfile.TemporaryDirectory(prefix="wetclutch-profile-") as tmp:
        build = fmu_binary.compile_binary("profile", Path(tmp), ("WETCLUTCH_PROFILE",))
        if build.path is None:
            print(f"no profiling build: {build.note}")
            return
        ssp = Path(tmp) / "profiled.ssp"
        profiling_copy(system.path, build.path.read_bytes(), ssp)
        log = Path(tmp) / "profile.jsonl"
        os.environ["WETCLUTCH_PROFILE_FILE"] = str(log)  # read at fmi2FreeInstance
        try:
            for k in range(repeat):
                kernel = kernel_alone_time(system, step, repeat=1)
                run = masters.run_libcosim(ssp, step, system.stop_time)
                lines = [json.loads(x) for x in log.read_text().splitlines()]
                log.unlink()
                os.environ["WETCLUTCH_PROFILE_NULL_STEP"] = "1"  # read at fmi2Instantiate
                try:
                    null = masters.run_libcosim(ssp, step, system.stop_time)
                finally:
                    del os.environ["WETCLUTCH_PROFILE_NULL_STEP"]
                log.unlink(missing_ok=True)
                print(f"round {k + 1}: package (profiling build) {run.wall_time_s:.3f} s, the "
                      f"same with every doStep answered without work (libcosim's own cost for "
                      f"this system) {null.wall_time_s:.3f} s, kernel alone {kernel:.3f} s "
                      f"(steps 2..{n + 1}; {kernel / n * 1e6:.1f} us a step)")
                for entry in lines:
                    cells = [f"{key} {c['calls']} x {1e6 * c['seconds'] / c['calls']:.2f} us"
                             for key, c in entry.items()
                             if isinstance(c, dict) and c["calls"]]
                    print(f"  {entry['instance']:12s} " + ", ".join(cells))
        finally:
            del os.environ["WETCLUTCH_PROFILE_FILE"]


def _positive(kind):
    """An argparse type: a finite ``kind`` > 0 (an argparse error otherwise, before any work)."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            what = "a whole number" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if not (value > 0 and value < float("inf")):
            raise argparse.ArgumentTypeError(f"{text!r}: must be > 0")
        return value

    return parse


def main(argv: list[str] | None = None) -> int:
    import time

    from wetclutch_core.cosim import coupling as cosim
    from wetclutch_core.cosim import masters
    from wetclutch_core.cosim.study import DEFAULT_SSP
    from wetclutch_core.cosim.system import read_system

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ssp", type=Path, default=ROOT / DEFAULT_SSP)
    parser.add_argument("--step", type=_positive(float), default=1e-3,
                        help="communication step [s]")
    parser.add_argument("--repeat", type=_positive(int), default=3,
                        help="rounds (each measured back to back)")
    parser.add_argument("--libcosim-only", action="store_true",
                        help="only the shipped .ssp in libcosim against the kernel alone")
    parser.add_argument("--profile", action="store_true",
                        help="per-FMU call costs inside libcosim and libcosim's own cost, with "
                             "a profiling build of the FMU binary (needs gcc)")
    args = parser.parse_args(argv)
    if args.profile:
        with read_system(args.ssp) as system:
            profile_package(system, args.step, args.repeat)
        return 0
    with read_system(args.ssp) as system:
        libcosim_versus_kernel(system, args.step, args.repeat)
    if args.libcosim_only:
        return 0
    with read_system(args.ssp) as system:
        cosim.run_monolithic(system, args.step, 0.05)  # warm-up: numba cache, FMU loading
        best = {}
        for _ in range(args.repeat):
            runs = {"monolithic": cosim.run_monolithic(system, args.step)}
            for method in cosim.METHODS:
                runs[method] = cosim.run_coupled(system, cosim.CouplingOptions(method,
                                                                               args.step))
            for name, run in runs.items():
                if name not in best or run.wall_time_s < best[name].wall_time_s:
                    best[name] = run
        bound = system.parameter_set  # the set the ssd binds (the default)
    base = best["monolithic"].wall_time_s
    print(f"paper scenario, h = {args.step:g} s, best of {args.repeat}")
    print(f"{'run':14s} {'wall [s]':>9s} {'doSteps/step':>13s} {'us/step':>9s} {'x mono':>7s}")
    for name, run in best.items():
        steps = run.counters["steps"]
        print(f"{name:14s} {run.wall_time_s:9.3f} {run.counters['fmu_steps'] / steps:13.2f} "
              f"{1e6 * run.wall_time_s / steps:9.1f} {run.wall_time_s / base:7.2f}")
    runners = {"libcosim": lambda: masters.run_libcosim(args.ssp, args.step, 4.0),
               "ecos": lambda: masters.run_ecos(args.ssp, args.step, 4.0, bound),
               "fmpy.ssp": lambda: masters.run_fmpy_ssp(args.ssp, args.step, 4.0, bound)}
    for name, runner in runners.items():
        try:
            t0 = time.perf_counter()
            runner()
            print(f"{name:14s} {time.perf_counter() - t0:9.3f} s whole run (loading included)")
        except ImportError as exc:
            print(f"{name:14s} not installed ({exc})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
