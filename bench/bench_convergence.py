"""Convergence of the reported metrics (MODEL.md 8, 11k): are they stable to their printed digits?

For the default set (or ``--params``) at the default point and the predicted oil temperatures
(``--full``: also Table 2's speeds and 1.3 MPa), each metric is recomputed under every
numerical parameter tightened, as a user would change it (``wetclutch simulate --json``):

* ``--rtol 1e-6`` (every tolerance 100x tighter: ``SolverOptions.tightened``);
* ``--output-interval 0.1`` (the metrics are read from the solver's steps, not the samples);
* ``--t-end 8`` (a run continued past the settling time);
* the splines' stick band / 10 (``spline_velocity_eps``) and the lock-up's / 10
  (``slip_eps``): the Karnopp bands of MODEL.md 11k;
* a last-digit change of the inputs (oil temperature +1e-13 degC, pressure +1e-12 MPa).

The table prints the largest change of each metric against its printed resolution
(``metrics.PRINTED_RESOLUTION``: t_e 1 ms, t_d 10 ms, U_gd 1e-3, the overshoot's width 1 ms;
``metrics.RELATIVE_RESOLUTION``: the torques and the energy 1 %) and the solver steps of each
run, so that a band's cost is seen as well.  A metric is converged when no change exceeds its
resolution.

    python bench/bench_convergence.py [--params NAME] [--full] [--json docs/measurements.json]

``--json FILE`` also writes the summary (the variations, the points, each metric's resolution
and largest change, the verdict) into FILE's ``bench_convergence`` entry: README.md's
convergence bullet is rendered from it (``python -m wetclutch_core.commands.docs_figures``).
"""

from __future__ import annotations

import argparse
import math
import time

from wetclutch_core import compute_metrics, load_parameters, paper_scenario, simulate
from wetclutch_core.metrics import PRINTED_RESOLUTION, RELATIVE_RESOLUTION
from wetclutch_core.solver import SolverOptions
from wetclutch_core.units import kelvin_to_celsius

#: (metric attribute, label)
METRICS = (("engagement_time_s", "t_e [s]"), ("disengagement_time_s", "t_d [s]"),
           ("gap_deviation_coefficient", "U_gd"),
           ("gap_deviation_coefficient_pairs", "U_gd pairs"),
           ("peak_torque_Nm", "peak torque [N m]"),
           ("lockup_overshoot_Nm", "overshoot [N m]"),
           ("lockup_overshoot_duration_s", "overshoot width [s]"),
           ("energy_dissipated_J", "energy [J]"))


def resolution(name: str, value: float) -> float:
    """The metric's printed resolution, absolute (relative ones scaled by ``value``)."""
    if name in RELATIVE_RESOLUTION:
        return RELATIVE_RESOLUTION[name] * abs(value)
    return PRINTED_RESOLUTION[name]


def variations(params) -> list[tuple[str, dict]]:
    """(label, change of the run) of every variation."""
    return [("--rtol 1e-6", {"tighten": 100.0}), ("--output-interval 0.1", {"interval": 0.1}),
            ("--t-end 8", {"t_end": 8.0}),
            ("stick band / 10", {"set": {"spline_velocity_eps": params.spline_velocity_eps / 10}}),
            ("lock-up band / 10", {"set": {"slip_eps": params.slip_eps / 10}}),
            ("T_oil + 1e-13 degC", {"d_oil": 1e-13}), ("p + 1e-12 MPa", {"d_p": 1e-12})]


def metrics_at(params, rpm: float, pressure: float, oil: float, tighten: float = 1.0,
               d_oil: float = 0.0, d_p: float = 0.0, t_end: float = 4.0,
               interval: float | None = None, set: dict | None = None):
    """(metrics, accepted steps, wall time) of one run."""
    options = SolverOptions().tightened(tighten) if tighten != 1.0 else None
    run_params = params.replace(**set) if set else params
    scenario = paper_scenario(rpm=rpm, pressure_mpa=pressure + d_p, oil_temp_c=oil + d_oil,
                              t_end=t_end, params=run_params)
    result = simulate(run_params, scenario, options, output_interval=interval)
    return compute_metrics(result), result.counters["accepted_steps"], result.wall_time_s


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--params", default=None, help="parameter set (default: the default)")
    parser.add_argument("--full", action="store_true",
                        help="also 888 / 1688 rpm and 1.3 MPa (Tables 2-3)")
    parser.add_argument("--json", metavar="FILE",
                        help="also the summary into FILE's bench_convergence entry")
    args = parser.parse_args()
    params = load_parameters(args.params)
    base_oil = float(kelvin_to_celsius(params.T_oil_nominal))
    rpm0 = params.omega_in_nominal * 30.0 / math.pi
    points = [(rpm0, 1.6, base_oil), (rpm0, 1.6, 25.0), (rpm0, 1.6, 85.0)]
    if args.full:
        points += [(888.0, 1.6, base_oil), (1688.0, 1.6, base_oil), (2488.0, 1.6, base_oil),
                   (2488.0, 1.3, base_oil)]
    worst = {m: (-1.0, 0.0, "", 0.0) for m, _ in METRICS}  # (change / resolution, ...)
    print(f"parameter set: {params_name(args.params)}")
    header = "| point | variation | steps | wall [s] | " + " | ".join(lab for _, lab in METRICS)
    print(header + " |")
    print("|---" * (4 + len(METRICS)) + "|")
    t0 = time.perf_counter()
    references = []
    for rpm, p, oil in points:
        ref, steps, wall = metrics_at(params, rpm, p, oil)
        references.append({name: getattr(ref, name) for name, _ in METRICS})
        label = f"{rpm:.0f} rpm {p:g} MPa {oil:g} degC"
        print(f"| {label} | reference | {steps} | {wall:.3f} | " + " | ".join(
            f"{getattr(ref, m):.5g}" for m, _ in METRICS) + " |", flush=True)
        for vlabel, change in variations(params):
            m, steps, wall = metrics_at(params, rpm, p, oil, **change)
            cells = []
            for name, _ in METRICS:
                a, b = getattr(m, name), getattr(ref, name)
                d = abs(a - b) if math.isfinite(a) and math.isfinite(b) else (
                    0.0 if math.isfinite(a) == math.isfinite(b) else math.inf)
                res = resolution(name, b)
                if d / res > worst[name][0]:
                    worst[name] = (d / res, d, f"{label}, {vlabel}", res)
                cells.append(f"{d:.1e}")
            print(f"| | {vlabel} | {steps} | {wall:.3f} | " + " | ".join(cells) + " |",
                  flush=True)
    print()
    print("| metric | resolution | largest change | where | converged |")
    print("|---|---|---|---|---|")
    converged = True
    for name, lab in METRICS:
        _, d, where, res = worst[name]
        ok = d <= res
        converged &= ok
        print(f"| {lab} | {res:.3g} | {d:.1e} | {where or '-'} | {'yes' if ok else 'NO'} |")
    runs, seconds = len(points) * (1 + len(variations(params))), time.perf_counter() - t0
    print(f"\n{runs} runs in {seconds:.0f} s; converged: {'yes' if converged else 'NO'}")
    if args.json:
        from wetclutch_core.studies.docs_figures import record_measurement

        path = record_measurement("bench_convergence", {
            "parameter_set": params_name(args.params), "converged": converged,
            "variations": [label for label, _ in variations(params)],
            "points": [{"rpm": rpm, "pressure_mpa": p, "oil_temperature_c": oil,
                        "reference": reference}
                       for (rpm, p, oil), reference in zip(points, references, strict=True)],
            "metrics": [{"metric": name, "label": lab, "resolution": worst[name][3],
                         "relative_resolution": RELATIVE_RESOLUTION.get(name),
                         "largest_change": worst[name][1], "where": worst[name][2]}
                        for name, lab in METRICS],
            "runs": runs, "wall_s": seconds}, args.json)
        print(f"figures -> {path}")
    return 0 if converged else 1


def params_name(name: str | None) -> str:
    from wetclutch_core.parameters import default_parameter_set_name

    return name or default_parameter_set_name()


if __name__ == "__main__":
    raise SystemExit(main())
