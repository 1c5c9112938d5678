"""Objectives and constraints of `wetclutch optimize`, from the converged metrics.

Every quantity is a metric of ``compute_metrics`` (the keys of ``wetclutch simulate --json``,
read from the solver's accepted steps, so they do not move with the output interval or the
stick bands) or one of :data:`EXTRA_METRICS`, computed from the same per-step trace:

- ``hold_slip_fraction``: the largest |slip| / w1 between the engagement and the release.  The
  engagement is the first time the slip falls to 1 % of w1 (MODEL.md 8); a value above that
  1 % means the clutch slipped again during the hold ("no re-slip": ``<= 0.01``).
- ``lockup_jerk_Nm_per_s``: the lock-up spike's mean torque rate, its overshoot over half of
  its width at half height (the drivetrain's jerk is proportional to the torque rate).

A constraint is ``NAME<=BOUND`` or ``NAME>=BOUND``; BOUND is a number in the metric's SI unit,
``baseline`` (the paper scenario's value at the same operating point) or ``baseline*F``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from wetclutch_core.metrics import Metrics

#: metrics a design may minimise or bound: the numeric fields of Metrics (with their units)
SIMULATE_METRICS: dict[str, str] = {
    "engagement_time_s": "s", "disengagement_time_s": "s",
    "gap_deviation_coefficient": "1", "gap_deviation_coefficient_pairs": "1",
    "peak_torque_Nm": "N*m", "energy_dissipated_J": "J", "settling_time_s": "s",
    "lockup_overshoot_Nm": "N*m", "lockup_overshoot_duration_s": "s",
}
#: computed here from the solver's trace (module doc)
EXTRA_METRICS: dict[str, str] = {"hold_slip_fraction": "1", "lockup_jerk_Nm_per_s": "N*m/s"}
METRIC_UNITS: dict[str, str] = {**SIMULATE_METRICS, **EXTRA_METRICS}

assert set(SIMULATE_METRICS) <= set(Metrics.__dataclass_fields__)


def hold_metrics(result, metrics: Metrics) -> dict[str, float]:
    """:data:`EXTRA_METRICS` of a run (nan where the clutch did not engage before the
    release)."""
    from wetclutch_core.metrics import metric_trace

    sc = result.scenario
    t_e, t_rel = metrics.engagement_time_s, sc.release_time
    slip_fraction = math.nan
    if math.isfinite(t_e) and math.isfinite(t_rel) and t_e < t_rel and sc.omega_in > 0:
        tr = metric_trace(result)
        inside = (tr.times >= t_e) & (tr.times <= t_rel)
        held = np.abs(tr.slip[inside])
        slip_fraction = float(held.max() / sc.omega_in) if held.size else math.nan
    over, width = metrics.lockup_overshoot_Nm, metrics.lockup_overshoot_duration_s
    if math.isfinite(over) and math.isfinite(width):
        jerk = over / (0.5 * width) if width > 0 else 0.0
    else:
        jerk = math.nan
    return {"hold_slip_fraction": slip_fraction, "lockup_jerk_Nm_per_s": float(jerk)}


@dataclass(frozen=True)
class Constraint:
    """``metric`` ``op`` (``<=`` or ``>=``) a bound: ``value`` [SI], or ``factor`` x the
    baseline's value at the same operating point (``value`` None)."""

    metric: str
    op: str
    value: float | None = None
    factor: float | None = None

    def bound(self, baseline: dict) -> float:
        if self.value is not None:
            return self.value
        return float(self.factor) * float(baseline[self.metric])

    def margin(self, row: dict, baseline: dict) -> float:
        """How far inside the bound the row is, in the metric's unit (>= 0: met; nan: the
        metric was not reached)."""
        value = float(row.get(self.metric, math.nan))
        bound = self.bound(baseline)
        return bound - value if self.op == "<=" else value - bound

    def text(self) -> str:
        if self.value is not None:
            return f"{self.metric}{self.op}{self.value:g}"
        return f"{self.metric}{self.op}baseline" + ("" if self.factor == 1 else
                                                    f"*{self.factor:g}")


_CONSTRAINT = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(<=|>=)\s*(.+?)\s*$")


def metric_problems(name: str, what: str) -> list[str]:
    if name in METRIC_UNITS:
        return []
    return [f"{what} {name!r} is not a metric; use one of {', '.join(METRIC_UNITS)}"]


def parse_constraint(text: str) -> tuple[Constraint | None, list[str]]:
    """``"lockup_overshoot_Nm<=baseline"`` -> Constraint, or None and the problems."""
    m = _CONSTRAINT.match(str(text))
    if not m:
        return None, [f"constraint {text!r}: write NAME<=BOUND or NAME>=BOUND (BOUND a number, "
                      "baseline or baseline*FACTOR)"]
    name, op, bound = m.groups()
    problems = metric_problems(name, f"constraint {text!r}:")
    value = factor = None
    b = re.fullmatch(r"baseline(?:\s*\*\s*(.+))?", bound)
    try:
        if b:
            factor = float(b.group(1)) if b.group(1) else 1.0
            if not (math.isfinite(factor) and factor > 0):
                problems.append(f"constraint {text!r}: the factor must be finite and > 0")
        else:
            value = float(bound)
            if not math.isfinite(value):
                problems.append(f"constraint {text!r}: the bound must be finite")
    except ValueError:
        problems.append(f"constraint {text!r}: {bound!r} is not a number, baseline or "
                        "baseline*FACTOR")
    if problems:
        return None, problems
    return Constraint(name, op, value, factor), []


#: the default design problem (the issue's acceptance): engage soonest without more lock-up
#: overshoot or heat than the paper scenario, and without slipping again during the hold
DEFAULT_OBJECTIVE = "engagement_time_s"
DEFAULT_CONSTRAINTS = ("lockup_overshoot_Nm<=baseline", "energy_dissipated_J<=baseline",
                       "hold_slip_fraction<=0.01")
