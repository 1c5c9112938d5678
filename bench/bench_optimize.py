"""Benchmark of `wetclutch optimize`: evaluations per second of a design run at one point.

Runs the default design problem (engagement time, no more overshoot or heat than the paper's
scenario, no re-slip) at 2488 rpm, 40 degC with ``--budget`` candidates (default 200) on
``--workers`` local processes (default: the usable CPUs) and prints the wall time, the start-up
time (spawning and warming up the workers), the evaluations done and the evaluations
(simulations) per second over the run after start-up, and the load average (other users of
the machine only ever slow a run down).

    python bench/bench_optimize.py                 # the acceptance: 200 at one point
    python bench/bench_optimize.py --budget 40 --workers 1
"""

from __future__ import annotations

import argparse
import os
import time


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=200)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.budget < 5 or (args.workers is not None and args.workers < 0):
        parser.error("--budget must be >= 5 and --workers >= 0")
    from wetclutch_core import load_parameters
    from wetclutch_core.studies.optimize.run import make_problem, run_optimize

    problem, bad = make_problem(points=[{"rpm": 2488.0, "oil_temp_c": 40.0}],
                                budget=args.budget, seed=args.seed)
    if bad:
        parser.error("; ".join(bad))
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    res = run_optimize(problem, load_parameters(), workers=args.workers, progress=False)
    wall = time.perf_counter() - t0
    work = wall - res.startup_time_s
    base = res.baseline[0]["engagement_time_s"]
    best = res.best.objective if res.best else float("nan")
    print(f"bench_optimize: budget {args.budget}, {res.workers} {res.backend} worker(s), "
          f"load average {load:.2f} at the start, {os.getloadavg()[0]:.2f} at the end")
    print(f"  wall time            {wall:.1f} s (start-up {res.startup_time_s:.1f} s)")
    print(f"  evaluations          {res.evaluations} candidates, {res.simulations_computed} "
          f"simulations, {res.generations} generations")
    print(f"  evaluations per s    {res.simulations_computed / work:.2f} (after start-up)")
    print(f"  engagement time      {base:.4f} s (paper) -> {best:.4f} s "
          f"({100 * (best / base - 1):+.1f} %)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
