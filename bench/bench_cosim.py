"""Benchmark the co-simulation master on the paper scenario (prints figures, asserts none).

    python bench/bench_cosim.py [--ssp dist/WetClutchDrivetrain.ssp] [--step 1e-3] [--repeat 3]
                                [--libcosim-only]

First the shipped .ssp in libcosim (stepping only) against the clutch kernel alone doing the
same steps, the ratio of issue 22 (target <= 3).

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


def main(argv: list[str] | None = None) -> int:
    import time

    from wetclutch_core.cosim import coupling as cosim
    from wetclutch_core.cosim import masters
    from wetclutch_core.cosim.study import DEFAULT_SSP
    from wetclutch_core.cosim.system import read_system

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ssp", type=Path, default=ROOT / DEFAULT_SSP)
    parser.add_argument("--step", type=float, default=1e-3)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--libcosim-only", action="store_true",
                        help="only the shipped .ssp in libcosim against the kernel alone")
    args = parser.parse_args(argv)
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
