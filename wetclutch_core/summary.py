"""The summary of one run that ``wetclutch simulate --json`` prints (and the studies report):
metrics, operating point, times, solver counters."""

from __future__ import annotations

import math


def unreached_after_separation(result, scenario, metrics) -> dict:
    """The U_gd values that do not exist: after the release of a clutch that never engaged
    there is no separation (the text says "not reached"; --json gives null)."""
    released = result.times[-1] > scenario.release_time
    if released and not math.isfinite(metrics.engagement_time_s):
        return {"gap_deviation_coefficient": None, "gap_deviation_coefficient_pairs": None}
    return {}



def run_summary(result, scenario, metrics, named: dict | None = None) -> dict:
    """What ``simulate --json`` prints: the metrics, ``named`` (the command's parameter-set
    name and overrides), the operating point (display units, under the names of its flags),
    the run's times and solver counters."""
    named = named or {}
    return {
        **metrics.as_dict(),
        **unreached_after_separation(result, scenario, metrics),
        **named,
        # the operating point under the names of its flags (interface.INPUTS' display names)
        **scenario.meta,
        "simulated_time_s": float(result.times[-1]),
        "wall_time_s": result.wall_time_s,
        # simulated seconds per wall-clock second of the integration (> 1: faster than real time)
        "real_time_factor": (float(result.times[-1]) / result.wall_time_s
                             if result.wall_time_s > 0 else None),
        "startup_time_s": result.startup_time_s,
        **result.counters,
    }
