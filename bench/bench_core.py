"""Benchmark of the core solver on the paper scenario (prints figures; asserts nothing).

Targets: after warm-up the 4 s scenario at n = 8 runs >= 40x faster than real
time (<= 0.1 s); a cold process (import, cache load, one run) within 3 s; n = 32 costs at most
5x n = 8; the default set >= 100x real time, every variant of the model
discrimination (MODEL.md 11, at its fitted values in docs/discrimination) >= 30x.
The solver is Rodas3 (solver.py; ode23s before: 5870 accepted + 921 rejected steps at n = 8,
65x real time on a quiet machine).  ``--profile`` also prints where the steps and the time go
at n = 8: the accepted steps per phase of the scenario and the cost of one call of each kernel
(the right-hand side with and without the Jacobian, the factorisation, a solve).
Run: ``python bench/bench_core.py [--repeat 5] [--profile] [--variants docs/discrimination]
[--json docs/measurements.json]`` (``--json``: the figures also into that file's
``bench_core`` entry, which docs/DESIGN.md renders: ``python -m
wetclutch_core.commands.docs_figures``).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from wetclutch_core import load_parameters, paper_scenario, simulate
from wetclutch_core.units import kelvin_to_celsius

COLD_SNIPPET = (
    "import time; t0 = time.perf_counter();"
    "from wetclutch_core import load_parameters, paper_scenario, simulate;"
    "simulate(load_parameters(), paper_scenario(rpm=2488));"
    "print(time.perf_counter() - t0)"
)


def cold_process_seconds(env: dict | None = None) -> float:
    """Wall time of a fresh interpreter: import + cache load (or compile) + one run."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", COLD_SNIPPET], check=True, env=env,
                   capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--skip-compile", action="store_true",
                        help="skip the from-scratch compilation measurement (~10 s)")
    parser.add_argument("--variants", metavar="FOLDER", default=None,
                        help="also time every MODEL.md 11 variant of a discrimination study "
                             "(its JSON records) at its fitted values, 2488 rpm")
    parser.add_argument("--json", metavar="FILE", help="also into FILE's bench_core entry")
    parser.add_argument("--profile", action="store_true",
                        help="also the steps per phase and the cost of each kernel at n = 8")
    args = parser.parse_args()
    if args.variants:
        variant_speeds(args.variants, args.repeat)
    base = load_parameters()
    oil_c = kelvin_to_celsius(base.T_oil_nominal)  # the set's operating point
    scenario = paper_scenario(rpm=2488, oil_temp_c=oil_c)
    print(f"paper scenario, {scenario.t_end:g} s simulated, 2488 rpm, 1.6 MPa, oil at "
          f"{oil_c:.1f} degC, parameter set default; best of {args.repeat} runs after warm-up")
    print("(return spring scaled as k_r * 8 / n: the same force at full stroke, since the piston")
    print(" stroke grows with the pack; see the unscaled n = 32 line below)")
    print("(cpu: the process's CPU time over the same run, best of the runs: on a shared machine")
    print(" the wall time also counts the waits for a core, the CPU time does not)")
    print(f"{'n':>4} {'wall [s]':>10} {'x real time':>12} {'cpu [s]':>8} {'x (cpu)':>8} "
          f"{'steps':>7} {'rejected':>9} {'rhs':>7} {'jac':>6} {'us/step':>8}")
    walls = {}
    rows = []
    for n in (4, 8, 16, 32):
        params = base.replace(n_pairs=n, k_r=base.k_r * 8 / n)
        simulate(params, scenario)  # warm-up (cache load)
        runs = [simulate(params, scenario) for _ in range(args.repeat)]
        wall = min(r.wall_time_s for r in runs)
        cpu = min(r.cpu_time_s for r in runs)
        c = runs[0].counters
        steps = c["accepted_steps"] + c["rejected_steps"]
        walls[n] = wall
        rows.append({"n": n, "wall_s": wall, "x_real_time": scenario.t_end / wall,
                     "cpu_s": cpu, "x_real_time_cpu": scenario.t_end / cpu,
                     "steps": c["accepted_steps"], "rejected": c["rejected_steps"],
                     "us_per_step": 1e6 * wall / steps})
        print(f"{n:>4} {wall:>10.4f} {scenario.t_end / wall:>12.1f} {cpu:>8.4f} "
              f"{scenario.t_end / cpu:>8.1f} {c['accepted_steps']:>7} "
              f"{c['rejected_steps']:>9} {c['rhs_evaluations']:>7} "
              f"{c['jacobian_evaluations']:>6} {1e6 * wall / steps:>8.1f}")
    print(f"cost ratio n=32 / n=8: {walls[32] / walls[8]:.2f} (target <= 5)")
    unscaled = base.replace(n_pairs=32)
    simulate(unscaled, scenario)
    wall = min(simulate(unscaled, scenario).wall_time_s for _ in range(args.repeat))
    print(f"n=32 with the n=8 return spring (k_r = {base.k_r:.3g} N/m, 24 kN at full stroke, "
          f"the piston rings on release): {wall:.4f} s, ratio {wall / walls[8]:.2f}")
    print(f"real-time factor n=8: {scenario.t_end / walls[8]:.0f}x (target >= 40x; the default "
          f"set >= 100x)")
    if args.profile:
        profile(base, scenario)
    cold = statistics.median(cold_process_seconds() for _ in range(3))
    print(f"cold process with the compiled cache present: {cold:.2f} s (target <= 3 s)")
    compile_s = None
    if not args.skip_compile:
        with tempfile.TemporaryDirectory() as cache:
            env = dict(os.environ, NUMBA_CACHE_DIR=cache)
            compile_s = cold_process_seconds(env)
            print(f"cold process compiling from scratch (empty NUMBA_CACHE_DIR): "
                  f"{compile_s:.2f} s (once per install)")
    if args.json:
        from wetclutch_core.parameters import default_parameter_set_name
        from wetclutch_core.studies.docs_figures import record_measurement

        path = record_measurement("bench_core", {
            "repeat": args.repeat, "parameter_set": default_parameter_set_name(),
            "oil_temperature_c": oil_c, "rows": rows,
            "ratio_32_8": walls[32] / walls[8], "ratio_32_unscaled_8": wall / walls[8],
            "cold_process_s": cold, "compile_process_s": compile_s}, Path(args.json))
        print(f"figures -> {path}")


def profile(params, scenario) -> None:
    """The accepted steps per phase of one run (fill: to the first contact torque; slip: to
    t_e; lock: to the release; release: the pressure's fall; separation: the rest) and the cost
    of one call of each kernel at a state of the slip phase (best of 5 x 2000 calls)."""
    import numpy as np
    from numba import njit

    from wetclutch_core import compute_metrics
    from wetclutch_core.linalg import factor_w, solve_w
    from wetclutch_core.model import evaluate, make_inputs
    from wetclutch_core.solver import KernelSetup, allocate_workspace

    run = simulate(params, scenario)
    m = compute_metrics(run)
    t = run.times
    onset = float(t[np.argmax(run["torque_friction"] > 1.0)])
    release_end = max(t1 for t0, t1, _, slope in scenario.segments() if slope < 0.0)
    bounds = [("fill", 0.0, onset), ("slip", onset, m.engagement_time_s),
              ("lock", m.engagement_time_s, scenario.release_time),
              ("release", scenario.release_time, release_end),
              ("separation", release_end, scenario.t_end)]
    h = np.diff(t)
    print(f"steps per phase at n = {params.n_pairs} ({run.counters['accepted_steps']} accepted, "
          f"{run.counters['rejected_steps']} rejected in all):")
    print(f"{'phase':>11} {'from [s]':>9} {'to [s]':>7} {'steps':>6} {'median h [s]':>13}")
    for name, a, b in bounds:
        sel = (t[1:] > a) & (t[1:] <= b)
        med = float(np.median(h[sel])) if sel.any() else float("nan")
        print(f"{name:>11} {a:>9.3f} {b:>7.3f} {int(sel.sum()):>6} {med:>13.2e}")

    setup = KernelSetup.build(params)
    k = int(np.searchsorted(t, 0.5 * (onset + m.engagement_time_s)))
    y = run.states[k].copy()
    U = make_inputs(float(scenario.pressure(t[k])), scenario.omega_in, scenario.T_oil)
    ne = params.n_pairs + 1

    @njit
    def calls(what, n, y, U, P, ne):
        jac, lu, stages, ws = allocate_workspace(y.shape[0], ne)
        Jvx, Jvv, Jvw, Jwx = jac
        M, piv, z, border, schur, rhs = lu
        F, out = stages[0], stages[1]
        J_ww, _ = evaluate(0.5, y, U, P, F, True, Jvx, Jvv, Jvw, Jwx, ws)
        factor_w(1e-6, Jvx, Jvv, Jvw, Jwx, J_ww, M, piv, z, border, schur)
        for _ in range(n):
            if what == 0:
                evaluate(0.5, y, U, P, F, True, Jvx, Jvv, Jvw, Jwx, ws)
            elif what == 1:
                evaluate(0.5, y, U, P, F, False, Jvx, Jvv, Jvw, Jwx, ws)
            elif what == 2:
                factor_w(1e-6, Jvx, Jvv, Jvw, Jwx, J_ww, M, piv, z, border, schur)
            else:
                solve_w(1e-6, Jvx, Jwx, M, piv, z, border, schur, F, out, rhs)
        return F[0]

    print("cost of one call [us] (a step: one rhs with the Jacobian after an accepted step; "
          "per trial: two rhs, one factorisation, four solves):")
    for what, name in enumerate(("rhs + Jacobian", "rhs", "factor W", "solve W")):
        calls(what, 1, y, U, setup.P, ne)
        best = math.inf
        for _ in range(5):
            t0 = time.perf_counter()
            calls(what, 2000, y, U, setup.P, ne)
            best = min(best, (time.perf_counter() - t0) / 2000)
        print(f"{name:>15}: {1e6 * best:6.2f}")


def variant_speeds(folder: str, repeat: int) -> None:
    """Real-time factor of each variant of the study in ``folder`` (target >= 30x)."""
    from wetclutch_core.studies.discrimination_study import load_records
    from wetclutch_core.studies.variants import load_variants

    scenario = paper_scenario(rpm=2488)
    base = load_parameters("paper_table1")
    print(f"{'variant':>24} {'wall [s]':>10} {'x real time':>12} {'steps':>7}  (target >= 30x)")
    for rec in load_records(folder):
        params = load_variants()[rec["variant"]].parameters(
            load_parameters(rec.get("base", "paper_table1")) if rec.get("base") else base,
            {p["name"]: p["value"] for p in rec["free"]})
        simulate(params, scenario)
        runs = [simulate(params, scenario) for _ in range(repeat)]
        wall = min(r.wall_time_s for r in runs)
        print(f"{rec['variant']:>24} {wall:>10.4f} {scenario.t_end / wall:>12.1f} "
              f"{runs[0].counters['accepted_steps']:>7}")


if __name__ == "__main__":
    main()
