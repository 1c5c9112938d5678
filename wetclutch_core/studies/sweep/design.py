"""Sweep designs: full-factorial grids and Latin hypercubes over named axes.

An *axis* is either one of the paper's operating conditions (MODEL.md 8), given in display
units as the paper does (``rpm``, ``pressure_mpa``, ``oil_temp_c``), or any field of
:class:`~wetclutch_core.parameters.ClutchParameters` by name, in SI units.  A *point* is a
plain ``dict`` axis name -> value; every point of a design has the same axes.

Values are checked against the parameter metadata (``bounds``, ``integer``, ``choices``) and
the operating ranges below *before* anything runs; every problem is collected into one
:class:`~wetclutch_core.parameters.ParameterError`.  Relations between parameters
(``R_i < R_o`` ...) can only be checked per point and are reported per point by the engine.

Text syntax of the CLI (:func:`parse_axis_spec`): a comma list ``888,1688,2488``, a range
``start:stop:count`` (``count`` values, both ends included), or both mixed
(``888,1688:2488:3``); for a Latin hypercube a range ``start:stop`` or one fixed value.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from wetclutch_core.parameters import ParameterError, check_value, fields_info

#: significant digits kept of generated values (linspace / hypercube) and used to match points
KEY_DIGITS = 12


@dataclass(frozen=True)
class OperatingCondition:
    """An operating condition of the paper's scenario, in the display unit of its CLI flag."""

    name: str
    unit: str
    description: str
    lower: float
    upper: float
    lower_inclusive: bool = True

    def problems(self, value: Any) -> list[str]:
        if isinstance(value, bool) or not isinstance(value, int | float):
            return [f"{self.name} = {value!r}: must be a number ({self.unit})"]
        if not math.isfinite(value):
            return [f"{self.name} = {value!r}: must be finite"]
        low_ok = value >= self.lower if self.lower_inclusive else value > self.lower
        if not low_ok or value > self.upper:
            rel = ">=" if self.lower_inclusive else ">"
            upper = "" if self.upper == math.inf else f" and <= {self.upper:g}"
            return [f"{self.name} = {value!r} {self.unit}: must be {rel} {self.lower:g}{upper} "
                    f"({self.description})"]
        return []


#: the operating conditions of ``scenarios.paper_scenario`` (same limits as ``wetclutch simulate``)
OPERATING_CONDITIONS: dict[str, OperatingCondition] = {
    "rpm": OperatingCondition("rpm", "rpm", "input speed", 0.0, math.inf),
    "pressure_mpa": OperatingCondition("pressure_mpa", "MPa", "maximum control pressure",
                                       0.0, math.inf),
    "oil_temp_c": OperatingCondition("oil_temp_c", "degC",
                                     "oil temperature, 200..600 K for Roelands' law",
                                     -73.15, 326.85, lower_inclusive=False),
}

#: the paper's operating-condition ranges (MODEL.md 8 and 10), default factors of a sensitivity
PAPER_RANGES: dict[str, tuple[float, float]] = {
    "rpm": (888.0, 2488.0),
    "pressure_mpa": (1.3, 1.7),
    "oil_temp_c": (25.0, 85.0),
}


def envelope_problems(name: str, value: float) -> list[str]:
    """An operating-condition value (display units) outside the model's input envelope, as
    the interface table states it (``interface.operating_point_inputs``: hard limits and
    their sources), said with the flag's value."""
    from wetclutch_core.interface import operating_point_inputs

    var = next(v for v in operating_point_inputs() if v.display_name == name)
    found = var.problems(var.to_si(value))
    return [f"{name} = {value:g} {var.display_unit}: {p}" for p in found]


def axis_names() -> list[str]:
    """Every name an axis may have: the operating conditions, then the parameter fields."""
    return list(OPERATING_CONDITIONS) + [f.name for f in fields_info()]


def parameter_fields() -> dict:
    return {f.name: f for f in fields_info()}


def axis_kind(name: str) -> str:
    """``"float"``, ``"int"`` or ``"str"``: the type of an axis' values."""
    f = parameter_fields().get(name)
    if f is None:
        return "float"
    if "choices" in f.metadata:
        return "str"
    return "int" if f.metadata.get("integer") else "float"


def value_problems(name: str, value: Any) -> list[str]:
    """Problems of one axis value against its metadata (empty if it is allowed)."""
    if name in OPERATING_CONDITIONS:
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not math.isfinite(value):
            return OPERATING_CONDITIONS[name].problems(value)
        return envelope_problems(name, float(value))
    f = parameter_fields().get(name)
    if f is None:
        from wetclutch_core.parameters import nearest_names

        return [f"unknown axis {name!r}: use rpm, pressure_mpa, oil_temp_c or a parameter "
                f"name; {nearest_names(name, [*OPERATING_CONDITIONS, *parameter_fields()])}"]
    return check_value(f, value)


def clean_float(value: float) -> float:
    """``value`` rounded to :data:`KEY_DIGITS` significant digits (1.4000000000000001 -> 1.4)."""
    return float(f"{value:.{KEY_DIGITS}g}")


def point_key(point: Mapping[str, Any], axes: Sequence[str]) -> tuple:
    """Identity of a point for ``--resume``: its axis values, floats to 12 significant digits.

    Robust to the float noise of a CSV round trip through other tools and to ``8`` vs ``8.0``.
    """
    key = []
    for name in axes:
        value = point[name]
        if isinstance(value, str):
            key.append(value)
        else:
            key.append(clean_float(float(value)))
    return tuple(key)


# ---------------------------------------------------------------------------------------
# text specs (CLI)
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class AxisSpec:
    """One axis as given on the command line: a list of values and/or a continuous range."""

    name: str
    values: tuple  # explicit values (grid) or the single fixed value
    span: tuple[float, float] | None = None  # start:stop without a count (hypercube range)


#: a counted range longer than this is counted, not generated, when only its size is needed
#: (``sweep --dry-run``): 1e6 values are 8 MB; 1e8 would be 5 GB of Python floats
COUNT_ONLY_ABOVE = 1_000_000


class CountedValues(Sequence):
    """The values of an axis whose counted ranges are too long to generate for a count
    (``--dry-run``): its length and first value without the values themselves.  Values
    shared by two of its ranges or lists are counted twice (exact for a single range)."""

    def __init__(self, first: Any, count: int) -> None:
        self.first, self.count = first, count

    def __len__(self) -> int:
        return self.count

    def __getitem__(self, index):
        if index in (0, -self.count) and self.count:
            return self.first
        raise IndexError("the values of a counted axis are not generated (--dry-run)")


def _parse_number(name: str, text: str, kind: str) -> tuple[Any, list[str]]:
    if kind == "str":
        return text, []
    try:
        value = float(text)
    except ValueError:
        return None, [f"{name}: {text!r} is not a number"]
    if kind == "int":
        if not value.is_integer():
            return None, [f"{name} = {text}: must be an integer"]
        return int(value), []
    return value, []


def parse_axis_spec(name: str, text: str, max_values: int = 100_000,
                    count_only: bool = False) -> tuple[AxisSpec | None, list[str]]:
    """Parse ``888,1688,2488`` / ``1.3:1.7:5`` / ``888:2488`` for axis ``name``.

    Returns the spec and a list of problems (spec is None when there are problems).  Values
    are checked against the axis' metadata and, for operating conditions, the model's input
    envelope (``interface``); duplicates are dropped (first kept).  A
    count above ``max_values`` is refused before any value is generated.  ``count_only``
    (a dry run): ranges longer than :data:`COUNT_ONLY_ABOVE` are counted, not generated, and
    the spec's values are a :class:`CountedValues`.
    """
    kind = axis_kind(name) if name in axis_names() else None
    if kind is None:
        return None, value_problems(name, 0.0)
    items = [s.strip() for s in text.split(",")]
    problems: list[str] = []
    values: list[Any] = []
    counted = 0  # values of ranges counted, not generated (count_only)
    first_counted = None
    span = None
    if any(not s for s in items):
        return None, [f"{name}={text!r}: empty item; expected a,b,c or start:stop:count"]
    for item in items:
        if ":" not in item:
            value, bad = _parse_number(name, item, kind)
            problems += bad
            if not bad:
                values.append(value)
            continue
        parts = [s.strip() for s in item.split(":")]
        if kind != "float":
            problems.append(f"{name}={item!r}: ranges need a real-valued axis; {name} takes "
                            + ("one of its choices" if kind == "str" else "integers")
                            + ", give them as a list a,b,c")
            continue
        if len(parts) not in (2, 3):
            problems.append(f"{name}={item!r}: a range is start:stop:count (grid) or start:stop "
                            "(Latin hypercube)")
            continue
        start, bad1 = _parse_number(name, parts[0], "float")
        stop, bad2 = _parse_number(name, parts[1], "float")
        problems += bad1 + bad2
        if bad1 or bad2:
            continue
        ends = value_problems(name, start) + value_problems(name, stop)
        if ends:  # nan or out of range: say so rather than "start must be smaller than stop"
            problems += [f"{name}={item!r}: {p}" for p in ends]
            continue
        if len(parts) == 2:
            if span is not None or len(items) > 1:
                problems.append(f"{name}={text!r}: a start:stop range (hypercube) must stand "
                                "alone")
                continue
            if not start < stop:
                problems.append(f"{name}={item!r}: start must be smaller than stop")
                continue
            span = (start, stop)
            continue
        if not parts[2].isdigit() or int(parts[2]) < 1:
            problems.append(f"{name}={item!r}: count {parts[2]!r} must be a whole number >= 1 "
                            "written in digits")
            continue
        count = int(parts[2])
        if count > max_values:  # refused before np.linspace would allocate it
            problems.append(f"{name}={item!r}: {count} values is more than the design "
                            f"allows ({max_values}; raise it with --max-points)")
            continue
        if count_only and count > COUNT_ONLY_ABOVE:  # its ends are checked above
            counted += count
            first_counted = clean_float(start) if first_counted is None else first_counted
            continue
        values += [clean_float(v) for v in np.linspace(start, stop, count)]
    checked = list(values) + (list(span) if span else [])
    for value in checked:
        problems += value_problems(name, value)
    if problems:
        return None, problems
    unique: dict[Any, Any] = {}
    for value in values:
        unique.setdefault(value if isinstance(value, str) else clean_float(value), value)
    if counted:
        first = next(iter(unique.values())) if unique else first_counted
        return AxisSpec(name, CountedValues(first, len(unique) + counted), span), []
    return AxisSpec(name, tuple(unique.values()), span), []


# ---------------------------------------------------------------------------------------
# designs (Python API)
# ---------------------------------------------------------------------------------------
def check_axes(axes: Mapping[str, Sequence[Any]]) -> None:
    """Raise ParameterError listing every unknown name and every value out of its bounds."""
    problems: list[str] = []
    for name, values in axes.items():
        if name not in axis_names():
            problems += value_problems(name, None)
            continue
        if isinstance(values, str) or not isinstance(values, Sequence | np.ndarray):
            problems.append(f"{name}: expected a sequence of values, got {values!r}")
            continue
        if len(values) == 0:
            problems.append(f"{name}: no values")
        for value in values:
            problems += value_problems(name, _native(name, value))
    if problems:
        raise ParameterError(problems, "sweep axes")


def _native(name: str, value: Any) -> Any:
    """numpy scalars -> Python numbers of the axis' kind (so bounds checks and files agree)."""
    kind = axis_kind(name)
    if kind == "str" or isinstance(value, str):
        return value
    if isinstance(value, bool):
        return value
    if kind == "int" and float(value).is_integer():
        return int(value)
    try:
        return float(value)
    except (TypeError, ValueError):
        return value


def grid(**axes: Sequence[Any]) -> list[dict[str, Any]]:
    """Full-factorial design: every combination of the axis values, the last axis fastest.

    ``grid(rpm=[888, 2488], pressure_mpa=[1.3, 1.7], k_s=[1e4])`` -> 4 points.
    """
    if not axes:
        raise ParameterError(["no axes: give at least one, e.g. rpm=[888, 1688, 2488]"],
                             "sweep axes")
    check_axes(axes)
    names = list(axes)
    columns = [[_native(n, v) for v in axes[n]] for n in names]
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*columns)]


def latin_hypercube(samples: int, seed: int = 0, fixed: Mapping[str, Any] | None = None,
                    **ranges: tuple[float, float]) -> list[dict[str, Any]]:
    """Latin hypercube of ``samples`` points over ``ranges`` (name -> (low, high)).

    Each range is cut into ``samples`` equal strata; every stratum of every axis holds exactly
    one point, at a uniform random position inside it; strata are paired across axes by
    independent random permutations (McKay, Beckman & Conover 1979).  The generator is
    ``numpy.random.default_rng(seed)``, so a seed reproduces the design (``--resume``).
    ``fixed`` adds axes held at one value.
    """
    problems = []
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        problems.append(f"samples = {samples!r}: must be an integer >= 1")
    if not ranges:
        problems.append("no ranges: give at least one, e.g. rpm=(888, 2488)")
    for name, span in ranges.items():
        if name in axis_names() and axis_kind(name) != "float":
            problems.append(f"{name}: a hypercube needs a real-valued axis ({name} takes "
                            f"{axis_kind(name)} values; fix it or use a grid)")
            continue
        if len(tuple(span)) != 2 or not float(span[0]) < float(span[1]):
            problems.append(f"{name} = {span!r}: expected (low, high) with low < high")
            continue
        problems += [p for v in span for p in value_problems(name, float(v))]
    for name, value in (fixed or {}).items():
        problems += value_problems(name, _native(name, value))
    if problems:
        raise ParameterError(problems, "latin hypercube")
    rng = np.random.default_rng(seed)
    names = list(ranges)
    unit = np.empty((samples, len(names)))
    for j in range(len(names)):
        unit[:, j] = (rng.permutation(samples) + rng.random(samples)) / samples
    points = []
    for row in unit:
        point = {n: _native(n, v) for n, v in (fixed or {}).items()}
        for j, name in enumerate(names):
            low, high = (float(v) for v in ranges[name])
            point[name] = clean_float(low + row[j] * (high - low))
        points.append(point)
    return points


def design_axes(points: Sequence[Mapping[str, Any]]) -> list[str]:
    """The axes of a design (those of its first point); every point must have the same."""
    if not points:
        return []
    axes = list(points[0])
    problems = [f"point {i} has axes {sorted(p)}, the first point {sorted(axes)}"
                for i, p in enumerate(points) if set(p) != set(axes)]
    if problems:
        raise ParameterError(problems[:10], "sweep points")
    return axes


def check_points(points: Sequence[Mapping[str, Any]]) -> list[str]:
    """Axes of ``points`` after checking every value; raises ParameterError (all problems)."""
    axes = design_axes(points)
    problems: list[str] = []
    seen: set[str] = set()
    for point in points:
        for name, value in point.items():
            for p in value_problems(name, _native(name, value)):
                if p not in seen:
                    seen.add(p)
                    problems.append(p)
    if problems:
        raise ParameterError(problems, "sweep points")
    return axes
