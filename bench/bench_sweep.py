"""Benchmark of the sweep engine: 16 points of the paper scenario, 2 workers vs 1 worker.

Prints, for each configuration, the compute time (after every worker has warmed up: the
Numba cache load is excluded), the throughput in points per second and the start-up time;
then the speed-up of 2 workers over 1 (target >= 1.7 on a 2-core machine).  Each
configuration runs ``--repeats`` times, interleaved, and the best is kept: other processes
sharing the machine only ever slow a run down.  The load average is printed so that a low
ratio can be told apart from a busy machine.

    python bench/bench_sweep.py                # local processes, 1 vs 2 workers
    python bench/bench_sweep.py --dask         # also a Dask LocalCluster with 2 workers
    python bench/bench_sweep.py --json docs/measurements.json  # also into docs (SWEEPS.md)
"""

from __future__ import annotations

import argparse
import os

from wetclutch_core.studies.sweep.run import grid, run_sweep


def sixteen_points() -> list[dict]:
    """4 speeds x 4 pressures over the paper's ranges (MODEL.md 8, 10), full 4 s each."""
    return grid(rpm=[888.0, 1421.0, 1955.0, 2488.0], pressure_mpa=[1.3, 1.433, 1.567, 1.7])


def measure(points, **where) -> dict:
    result = run_sweep(points, progress=False, **where)
    if result.n_failed:
        raise SystemExit(f"{result.n_failed} point(s) failed: {result.failures()[0]['error']}")
    return {"compute_s": result.compute_time_s, "startup_s": result.startup_time_s,
            "throughput": result.throughput_points_per_s,
            "point_work_s": sum(r["wall_time_s"] for r in result.rows)}


def best_runs(points, repeats: int, configurations: dict[str, dict]) -> dict[str, dict]:
    """Best (shortest compute) of ``repeats`` runs of each configuration, interleaved so
    that every configuration sees the same share of the other users' load."""
    best: dict[str, dict] = {}
    for _ in range(repeats):
        for label, where in configurations.items():
            run = measure(points, **where)
            if label not in best or run["compute_s"] < best[label]["compute_s"]:
                best[label] = run
    return best


def report(label: str, run: dict) -> None:
    print(f"{label:34s} compute {run['compute_s']:6.3f} s   {run['throughput']:6.1f} points/s"
          f"   start-up {run['startup_s']:5.2f} s   sum of per-point work "
          f"{run['point_work_s']:6.3f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--t-end", type=float, default=4.0)
    parser.add_argument("--dask", action="store_true", help="also a Dask LocalCluster")
    parser.add_argument("--json", metavar="FILE", help="also into FILE's bench_sweep entry")
    args = parser.parse_args()
    points = sixteen_points()
    load_before = os.getloadavg()[0]
    print(f"bench_sweep: {len(points)} points, t_end {args.t_end:g} s, {os.cpu_count()} cores, "
          f"load average {load_before:.2f} (before)")
    configurations = {
        "in this process": {"workers": 0, "t_end": args.t_end},
        "local processes, 1 worker": {"workers": 1, "t_end": args.t_end},
        "local processes, 2 workers": {"workers": 2, "t_end": args.t_end},
    }
    best = best_runs(points, args.repeats, configurations)
    if args.dask:
        # measured on its own: an idle cluster's scheduler and nannies also take CPU time,
        # which would slow the local runs down if they were interleaved with it
        from distributed import LocalCluster

        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          host="127.0.0.1", dashboard_address=None) as cluster:
            best.update(best_runs(points, args.repeats, {"dask LocalCluster, 2 workers": {
                "scheduler": cluster.scheduler_address, "t_end": args.t_end}}))
    for label, run in best.items():
        report(label, run)
    one = best["local processes, 1 worker"]["compute_s"]
    if args.dask:
        print(f"speed-up dask 2 workers / local 1 worker: "
              f"{one / best['dask LocalCluster, 2 workers']['compute_s']:.2f}x")
    ratio = one / best["local processes, 2 workers"]["compute_s"]
    print(f"speed-up 2 workers / 1 worker: {ratio:.2f}x (target >= 1.7x)   "
          f"load average {os.getloadavg()[0]:.2f} (after)")
    if args.json:
        from wetclutch_core.studies.docs_figures import record_measurement

        path = record_measurement("bench_sweep", {
            "points": len(points), "t_end_s": args.t_end, "repeats": args.repeats,
            "cores": os.cpu_count(), "load_average_before": load_before,
            "speedup_2_over_1": ratio, "configurations": best}, args.json)
        print(f"figures -> {path}")


if __name__ == "__main__":
    main()
