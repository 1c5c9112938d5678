"""The one list of metric names every summary, figure and sensitivity choice ranges over.

The names are the fields of :class:`wetclutch_core.metrics.Metrics`, read from the dataclass
itself, so that a metric added there (a lock-up overshoot, ...) appears in the sweep's
summary, its ``--json`` ranges and the choices of ``sensitivity --metrics`` without a second
copy to keep in step.  Display labels: :data:`METRIC_LABELS` for the known ones, and for any
other a label derived from its name's unit suffix (:func:`metric_display`).
"""

from __future__ import annotations

import typing

from wetclutch_core.metrics import Metrics

#: every metric column of a sweep row, in the order of the fields of metrics.Metrics
METRIC_COLUMNS: tuple[str, ...] = tuple(Metrics.__dataclass_fields__)

#: the numeric metrics (every metric column that is a float, i.e. not ``settled``): the ones
#: a summary gives ranges of, a map draws and a sensitivity study may analyse
NUMERIC_METRICS: tuple[str, ...] = tuple(
    name for name, kind in typing.get_type_hints(Metrics).items() if kind is float)

#: metric column -> (label, display scale, display unit) of the metrics known by name
METRIC_LABELS: dict[str, tuple[str, float, str]] = {
    "engagement_time_s": ("engagement time", 1.0, "s"),
    "disengagement_time_s": ("disengagement time", 1.0, "s"),
    "gap_deviation_coefficient": ("U_gd after separation (Eq. 18, gaps 0..n)", 1.0, "-"),
    "gap_deviation_coefficient_pairs": ("U_gd after separation (pairs 1..n)", 1.0, "-"),
    "peak_torque_Nm": ("peak torque", 1.0, "N m"),
    "energy_dissipated_J": ("energy dissipated", 1e-3, "kJ"),
    "settling_time_s": ("settling time (every element at rest)", 1.0, "s"),
}

#: unit suffix of a column name -> its display unit (longest suffixes first)
_SUFFIX_UNITS = (("_rad_s", "rad/s"), ("_Nm", "N m"), ("_mm", "mm"), ("_J", "J"),
                 ("_W", "W"), ("_N", "N"), ("_Pa", "Pa"), ("_m", "m"), ("_s", "s"))


def metric_display(name: str) -> tuple[str, float, str]:
    """(label, display scale, display unit) of a metric column: :data:`METRIC_LABELS`, else
    derived from the name (``lockup_overshoot_rad_s`` -> ``("lockup overshoot", 1, "rad/s")``;
    no known suffix: the unit ``-``).  Never raises for a name it does not know."""
    if name in METRIC_LABELS:
        return METRIC_LABELS[name]
    for suffix, unit in _SUFFIX_UNITS:
        if name.endswith(suffix) and len(name) > len(suffix):
            return name[: -len(suffix)].replace("_", " "), 1.0, unit
    return name.replace("_", " "), 1.0, "-"


def metric_unit(name: str) -> str:
    """The SI unit of a metric column as written in files (``s``, ``N*m``, ``1``)."""
    _, scale, unit = metric_display(name)
    if scale != 1.0:  # a display unit (kJ): the file holds the base of the name's suffix
        unit = next((u for s, u in _SUFFIX_UNITS if name.endswith(s)), unit)
    return {"-": "1", "N m": "N*m"}.get(unit, unit)
