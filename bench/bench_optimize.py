"""Benchmark of `wetclutch optimize`: evaluations per second of a design run at one point, and
the method's reliability over seeds.

Runs the default design problem (engagement time, no more overshoot or heat than the paper's
scenario, no re-slip) at 2488 rpm, 40 degC with ``--budget`` candidates (default 200) on
``--workers`` local processes (default: the usable CPUs) and prints the wall time, the start-up
time (spawning and warming up the workers), the evaluations done and the evaluations
(simulations) per second over the run after start-up, and the load average (other users of
the machine only ever slow a run down).  ``--seeds 0-11`` repeats it for every seed and prints
a table of seed -> gain, overshoot, heat, wall time; ``--record FILE`` writes that table as
JSON (docs/optimize/seeds.json is rendered into docs/OPTIMIZE.md).

    python bench/bench_optimize.py                 # the acceptance: 200 at one point
    python bench/bench_optimize.py --budget 40 --workers 1
    python bench/bench_optimize.py --seeds 0-23 --record docs/optimize/seeds.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

#: the acceptance's gain: the optimum engages at least this much sooner than the paper's
TARGET_GAIN = 0.25


def seed_list(text: str) -> list[int]:
    """``0-5,8`` -> [0, 1, 2, 3, 4, 5, 8]; raises ValueError naming what is wrong."""
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.strip().partition("-")
        try:
            a, b = int(lo), int(hi or lo)
        except ValueError:
            raise ValueError(f"--seeds {text!r}: {part!r} is not N or N-M") from None
        if a < 0 or b < a:
            raise ValueError(f"--seeds {text!r}: {part!r} must be N >= 0 or N-M with M >= N")
        out += range(a, b + 1)
    return out


def run_seed(seed: int, budget: int, workers: int | None) -> dict:
    """One design run; its row of the seed table (SI, the gain as a fraction)."""
    from wetclutch_core import load_parameters
    from wetclutch_core.studies.optimize.run import make_problem, run_optimize

    problem, bad = make_problem(points=[{"rpm": 2488.0, "oil_temp_c": 40.0}], budget=budget,
                                seed=seed)
    if bad:
        raise ValueError("; ".join(bad))
    t0 = time.perf_counter()
    res = run_optimize(problem, load_parameters(), workers=workers, progress=False)
    wall = time.perf_counter() - t0
    base = res.baseline[0]
    best = res.best.rows[0] if res.best else {}
    row = {"seed": seed, "budget": budget, "evaluations": res.evaluations,
           "simulations": res.simulations_computed, "workers": res.workers,
           "wall_time_s": wall, "startup_time_s": res.startup_time_s,
           "feasible": res.best is not None}
    for key in ("engagement_time_s", "lockup_overshoot_Nm", "energy_dissipated_J",
                "hold_slip_fraction"):
        row[f"baseline_{key}"] = base.get(key)
        row[f"optimum_{key}"] = best.get(key)
    if res.best:
        row["gain"] = 1 - best["engagement_time_s"] / base["engagement_time_s"]
        row["meets_acceptance"] = bool(
            row["gain"] >= TARGET_GAIN
            and best["lockup_overshoot_Nm"] <= base["lockup_overshoot_Nm"]
            and best["energy_dissipated_J"] <= base["energy_dissipated_J"]
            and best["hold_slip_fraction"] <= 0.01)
        row["parameters"] = dict(res.best.values)
    else:
        row["gain"], row["meets_acceptance"] = None, False
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Benchmark of `wetclutch optimize`: evaluations per second of a design run "
                    "at 2488 rpm, 40 degC, and the method's reliability over seeds (--seeds).")
    parser.add_argument("--budget", type=int, default=200,
                        help="candidates of the design run (>= 5; default 200, the acceptance)")
    parser.add_argument("--workers", type=int, default=None,
                        help="local worker processes (default: the usable CPUs; 0 = here)")
    parser.add_argument("--seed", type=int, default=0,
                        help="random seed of the one run (default 0, optimize's default)")
    parser.add_argument("--seeds", default=None, help="seeds to run, e.g. 0-11 (a table)")
    parser.add_argument("--record", default=None, help="write the seed table to this JSON")
    args = parser.parse_args(argv)
    if args.budget < 5 or (args.workers is not None and args.workers < 0):
        parser.error("--budget must be >= 5 and --workers >= 0")
    try:
        seeds = seed_list(args.seeds) if args.seeds is not None else [args.seed]
    except ValueError as exc:
        parser.error(str(exc))
    load = os.getloadavg()[0]
    rows = []
    for seed in seeds:
        row = run_seed(seed, args.budget, args.workers)
        rows.append(row)
        if args.seeds is None:
            work = row["wall_time_s"] - row["startup_time_s"]
            print(f"bench_optimize: budget {args.budget}, {row['workers']} worker(s), "
                  f"load average {load:.2f} at the start, {os.getloadavg()[0]:.2f} at the end")
            print(f"  wall time            {row['wall_time_s']:.1f} s (start-up "
                  f"{row['startup_time_s']:.1f} s)")
            print(f"  evaluations          {row['evaluations']} candidates, "
                  f"{row['simulations']} simulations")
            print(f"  evaluations per s    {row['simulations'] / work:.2f} (after start-up)")
        gain = row["gain"]
        print(f"  seed {seed:3d}: engagement "
              + (f"{-100 * gain:+.1f} %" if gain is not None else "none feasible")
              + (f", overshoot {row['optimum_lockup_overshoot_Nm']:.2f} N m (paper "
                 f"{row['baseline_lockup_overshoot_Nm']:.2f}), heat "
                 f"{row['optimum_energy_dissipated_J'] / 1e3:.2f} kJ (paper "
                 f"{row['baseline_energy_dissipated_J'] / 1e3:.2f})" if gain is not None else "")
              + f", {row['wall_time_s']:.1f} s, "
              + ("meets" if row["meets_acceptance"] else "misses") + " the acceptance",
              flush=True)
    if args.record:
        from wetclutch_core.io import write_text_atomic

        meta = {"command": "python bench/bench_optimize.py --seeds " + (args.seeds or
                                                                         str(args.seed))
                + f" --budget {args.budget}", "target_gain": TARGET_GAIN,
                "cpus": os.cpu_count(), "machine": platform.machine(),
                "load_average_start": load, "load_average_end": os.getloadavg()[0]}
        write_text_atomic(args.record, json.dumps({**meta, "runs": rows}, indent=1) + "\n")
        print(f"seed table -> {args.record}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
