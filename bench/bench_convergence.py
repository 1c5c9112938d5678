"""Convergence of the reported metrics (MODEL.md 8): are they stable to their printed digits?

For the default set (or ``--params``) at Table 2's points and the predicted temperature
sweep, each metric is recomputed under

* the solver's tolerances divided by 10 and by 100 (``SolverOptions.tightened``),
* a perturbation of the inputs in their last digit (oil temperature +1e-13 degC, pressure
  +1e-12 MPa, speed +1e-10 rpm: the last digits a user could type),
* a run continued past the settling time (``--t-end`` 8 s and 30 s),

and the table prints the largest change of each against the printed resolution of
``wetclutch simulate`` (t_e 1 ms, t_d 10 ms, U_gd 1e-3: ``metrics.PRINTED_RESOLUTION``).
t_d is the crossing of a slowly settling U_gd into a 1 % band: an error of U_gd moves it by
that error over U_gd's slope there, ~0.5 ms at the default tolerances, so it is printed to
10 ms.  A
metric is converged when every change is below half a unit of its last printed digit.

    python bench/bench_convergence.py [--params NAME] [--quick]
"""

from __future__ import annotations

import argparse
import math

from wetclutch_core import compute_metrics, load_parameters, paper_scenario, simulate
from wetclutch_core.solver import SolverOptions
from wetclutch_core.units import kelvin_to_celsius

#: (metric attribute, label, printed resolution: metrics.PRINTED_RESOLUTION)
METRICS = (("engagement_time_s", "t_e [s]", 1e-3), ("disengagement_time_s", "t_d [s]", 1e-2),
           ("gap_deviation_coefficient", "U_gd", 1e-3),
           ("gap_deviation_coefficient_pairs", "U_gd pairs", 1e-3))


def variations() -> list[tuple[str, dict]]:
    """(label, change of the run) of every variation."""
    return [("rtol / 10", {"tighten": 10.0}), ("rtol / 100", {"tighten": 100.0}),
            ("T_oil + 1e-13 degC", {"d_oil": 1e-13}), ("p + 1e-12 MPa", {"d_p": 1e-12}),
            ("rpm + 1e-10", {"d_rpm": 1e-10}), ("t_end 8 s", {"t_end": 8.0}),
            ("t_end 30 s", {"t_end": 30.0})]


def metrics_at(params, rpm: float, pressure: float, oil: float, tighten: float = 1.0,
               d_oil: float = 0.0, d_p: float = 0.0, d_rpm: float = 0.0, t_end: float = 4.0):
    options = SolverOptions().tightened(tighten) if tighten != 1.0 else None
    scenario = paper_scenario(rpm=rpm + d_rpm, pressure_mpa=pressure + d_p,
                              oil_temp_c=oil + d_oil, t_end=t_end)
    return compute_metrics(simulate(params, scenario, options))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--params", default=None, help="parameter set (default: the default)")
    parser.add_argument("--quick", action="store_true", help="2488 rpm at 40 degC only")
    args = parser.parse_args()
    params = load_parameters(args.params)
    base_oil = float(kelvin_to_celsius(params.T_oil_nominal))
    points = [(2488.0, 1.6, base_oil)] if args.quick else [
        (888.0, 1.6, base_oil), (1688.0, 1.6, base_oil), (2488.0, 1.6, base_oil),
        (2488.0, 1.3, base_oil), (2488.0, 1.6, 25.0), (2488.0, 1.6, 85.0)]
    worst = {m: (0.0, "") for m, _, _ in METRICS}
    print(f"parameter set: {args.params or 'default'}")
    header = "| point | variation | " + " | ".join(f"change of {lab}" for _, lab, _ in METRICS)
    print(header + " |")
    print("|---" * (2 + len(METRICS)) + "|")
    for rpm, p, oil in points:
        ref = metrics_at(params, rpm, p, oil)
        label = f"{rpm:g} rpm {p:g} MPa {oil:g} degC"
        print(f"| {label} | reference | " + " | ".join(
            f"{getattr(ref, m):.5f}" for m, _, _ in METRICS) + " |")
        for vlabel, change in variations():
            m = metrics_at(params, rpm, p, oil, **change)
            cells = []
            for name, _, _ in METRICS:
                d = abs(getattr(m, name) - getattr(ref, name))
                if not math.isfinite(d):
                    d = math.inf if math.isfinite(getattr(ref, name)) or math.isfinite(
                        getattr(m, name)) else 0.0
                if d > worst[name][0]:
                    worst[name] = (d, f"{label}, {vlabel}")
                cells.append(f"{d:.1e}")
            print(f"| | {vlabel} | " + " | ".join(cells) + " |")
    print()
    print("| metric | printed resolution | largest change | where | converged |")
    print("|---|---|---|---|---|")
    for name, lab, res in METRICS:
        d, where = worst[name]
        print(f"| {lab} | {res:g} | {d:.1e} | {where or '-'} | "
              f"{'yes' if d < 0.5 * res else 'NO'} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
