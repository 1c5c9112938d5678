"""The step table of docs/COSIMULATION.md ("The step limit"): the shipped .ssp in libcosim, ecos
and fmpy.ssp (default arguments) at each communication step, with the engagement time against
the converged run, the energy account and the load's speed at rest, or where the run stopped.

    python bench/cosim_step_table.py [dist/WetClutchDrivetrain.ssp] [--converged 1.2273]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from wetclutch_core.cosim import compare, masters

STEPS = (1e-4, 1e-3, 5e-3, 1e-2, 1.5e-2, 2e-2, 5e-2, 1e-1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("ssp", nargs="?", type=Path, default=Path("dist/WetClutchDrivetrain.ssp"))
    parser.add_argument("--converged", type=float, default=1.2083,
                        help="engagement time of the converged run [s] (implicit at 0.1 ms)")
    args = parser.parse_args()
    runners = {"libcosim": lambda h: masters.run_libcosim(args.ssp, h, 4.0),
               "ecos": lambda h: masters.run_ecos(args.ssp, h, 4.0, None),
               "fmpy.ssp": lambda h: masters.run_fmpy_ssp(args.ssp, h, 4.0, None)}
    print("| master | h [ms] | reached [s] | t_e [s] | vs converged | energy account max / W_in "
          "| load at rest max abs omega [rad/s] |")
    print("|---|---|---|---|---|---|---|")
    for master, run_at in runners.items():
        for h in STEPS:
            try:
                run = run_at(h)
            except Exception as exc:  # a master that stops on an FMU's fmi2Error
                print(f"| {master} | {h * 1e3:g} | stopped at its first step | - | - | - | "
                      f"{str(exc).splitlines()[0]} |", flush=True)
                continue
            slip = np.abs(run["clutch.slip"])
            hits = np.nonzero((run.times > 0.2) & (slip <= 0.01 * 250.07))[0]
            t_e = float(run.times[hits[0]]) if hits.size else math.nan
            found, _ = compare.energy_acceptance(run.times, run.series)
            e = found["energy_account"]["account_max_abs_rel"]
            print(f"| {master} | {h * 1e3:g} | {run.times[-1]:.3f} | {t_e:.4f} | "
                  f"{(t_e / args.converged - 1) * 100:+.2f} % | {e * 100:.3f} % | "
                  f"{found['load_speed_at_rest_rad_s']:.2g} |", flush=True)


if __name__ == "__main__":
    main()
