"""The clutch FMU's metric outputs at several master steps against ``simulate`` (prints
figures, asserts none; tests/test_fmu_metrics.py holds the bounds).

    python bench/bench_fmu_metrics.py [--fmu dist/wetclutch.fmu] [--repeat 5] [--json FILE]

Runs the pressure-step schedule of ``wetclutch_core.studies.fmu_metric_outputs`` through
``fmpy.simulate_fmu`` at 1, 10 and 25 ms master steps and prints, per step, the FMU's
``lockup_time``, ``peak_torque``, ``lockup_energy``, ``lockup_overshoot`` against ``simulate``'s
metrics on the same schedule, beside what a master reads from the communication points; then
what tracking costs the core per 1 ms step (``fmu_metrics.advance_stepper`` against
``Stepper.advance``, medians of --repeat alternating runs).  ``--json docs/measurements.json``
records it all as the ``bench_fmu_metrics`` entry, which docs/FMU.md's "Metric outputs"
renders (``python -m wetclutch_core.commands.docs_figures``).  The machine is shared: the
times move with the load, the metrics do not.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--fmu", type=Path, default=ROOT / "dist" / "wetclutch.fmu")
    parser.add_argument("--repeat", type=int, default=5,
                        help="runs of the tracking-cost timing (default 5; at least 1)")
    parser.add_argument("--json", metavar="FILE",
                        help="also record the figures as FILE's bench_fmu_metrics entry")
    args = parser.parse_args(argv)
    if not args.fmu.is_file():
        print(f"{args.fmu} not found: run `python build_fmu.py` first", file=sys.stderr)
        return 2
    if args.repeat < 1:
        parser.error(f"--repeat {args.repeat}: must be at least 1")
    from wetclutch_core.studies.fmu_metric_outputs import measure

    entry = measure(args.fmu, repeat=args.repeat)
    ref = entry["reference"]
    print(f"simulate: t_e {ref['lockup_time']:.5f} s, peak {ref['peak_torque']:.2f} N m, "
          f"E {ref['lockup_energy']:.0f} J, overshoot {ref['lockup_overshoot']:.2f} N m")
    for r in entry["rows"]:
        print(f"  {1e3 * r['master_step_s']:4g} ms: lockup_time {r['lockup_time']:.5f} s, "
              f"peak_torque {r['peak_torque']:.2f}, lockup_energy {r['lockup_energy']:.0f}, "
              f"lockup_overshoot {r['lockup_overshoot']:.2f}; sampled lock-up "
              f"{r['sampled_lockup_time']:.3f} s, largest sampled torque "
              f"{r['sampled_peak_torque']:.1f} N m")
    cost = entry["cost"]
    print(f"tracking: {cost['accepted_per_step']:.2f} accepted steps per 1 ms step, "
          f"{1e6 * cost['plain_per_step_s']:.1f} -> {1e6 * cost['tracked_per_step_s']:.1f} us "
          "per step")
    if args.json:
        from wetclutch_core.studies.docs_figures import record_measurement

        print(f"figures -> {record_measurement('bench_fmu_metrics', entry, args.json)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
