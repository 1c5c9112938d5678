"""Units: SI base-unit exponents, display units and their converters (the only place of each).

Inside the project every quantity is SI (MODEL.md; STYLE.md "SI inside, display units only at
the edges").  This module holds the facts about units that the edges need:

- :func:`base_unit_exponents` reads a unit string of the grammar the project writes (``N*m``,
  ``kg*m2``, ``1/m2``, ``N*s/m``) into its exponents of the FMI 2.0 / SSP 1.0 base units
  ``kg m s A K mol cd rad`` (FMI 2.0 section 2.2.2);
- :data:`DISPLAY_UNITS`: the display units shown to people (rpm, degC, MPa, mm), each with
  its SI unit, ``scale`` and ``offset``: ``si = display * scale + offset``.  FMI writes the
  inverse, ``display = factor * si + offset_fmi`` (:meth:`DisplayUnit.fmi_factor_offset`);
- converters for the operating point: :func:`rpm_to_rad_s`, :func:`celsius_to_kelvin` and
  back.  :data:`ZERO_CELSIUS_K` is the one place 273.15 is written.

Importing this module loads nothing but the standard library (the compiled kernels read
:data:`ZERO_CELSIUS_K`, so this file is part of the kernel-cache key in ``_jit.py``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

#: 0 degC in kelvin (ITS-90 / SI definition of the Celsius scale).
ZERO_CELSIUS_K = 273.15
#: rad/s per rpm.
RAD_S_PER_RPM = 2.0 * math.pi / 60.0
#: Pa per MPa.
PA_PER_MPA = 1e6

#: The base units of FMI 2.0 (section 2.2.2) and SSP 1.0, in their order.
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
#: Derived SI units the project's unit strings use, as base-unit exponents.
DERIVED_UNITS: dict[str, dict[str, int]] = {
    "N": {"kg": 1, "m": 1, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
}


class UnitError(ValueError):
    """A unit string that cannot be read (the message names the string and the bad factor)."""


def base_unit_exponents(unit: str) -> dict[str, int]:
    """SI base-unit exponents of a unit string such as ``N*m*s/rad``, ``kg*m2``, ``1/m2``.

    Grammar: factors joined by ``*``, at most one ``/`` (everything after it is divided);
    a factor is ``1``, a base unit or one of :data:`DERIVED_UNITS`, followed by an optional
    integer exponent.  Zero exponents are left out; ``"1"`` (dimensionless) gives ``{}``.
    """
    exponents: dict[str, int] = {}
    num, _, den = unit.partition("/")
    if "/" in den:
        raise UnitError(f"unit {unit!r}: at most one '/' is allowed")
    for sign, part in ((1, num), (-1, den)):
        if not part:
            continue
        for factor in part.split("*"):
            text = factor.strip()
            if text == "1":
                continue
            match = re.fullmatch(r"([A-Za-z]+)(-?\d+)?", text)
            if match is None:
                raise UnitError(f"unit {unit!r}: cannot read the factor {factor!r}")
            symbol, power = match.group(1), int(match.group(2) or 1)
            parts = {symbol: 1} if symbol in BASE_UNITS else DERIVED_UNITS.get(symbol)
            if parts is None:
                raise UnitError(f"unit {unit!r}: unknown symbol {symbol!r} (known: "
                                f"{', '.join(BASE_UNITS + tuple(DERIVED_UNITS))})")
            for base, e in parts.items():
                exponents[base] = exponents.get(base, 0) + sign * power * e
    return {k: v for k, v in exponents.items() if v}


def unit_definitions(units) -> dict[str, dict[str, int]]:
    """``{unit: base-unit exponents}`` for every unit string in ``units`` (sorted by name)."""
    return {u: base_unit_exponents(u) for u in sorted(set(units))}


@dataclass(frozen=True)
class DisplayUnit:
    """A unit shown to people: ``si = display * scale + offset`` (e.g. degC: 1, 273.15)."""

    name: str
    si_unit: str
    scale: float
    offset: float = 0.0

    def to_si(self, value: float) -> float:
        """The SI value of ``value`` given in this display unit."""
        return value * self.scale + self.offset

    def from_si(self, value: float) -> float:
        """``value`` (SI) in this display unit."""
        return (value - self.offset) / self.scale

    def fmi_factor_offset(self) -> tuple[float, float]:
        """FMI 2.0 DisplayUnit attributes: ``display = factor * si + offset``."""
        return 1.0 / self.scale, -self.offset / self.scale


#: Display units by name (FMI DisplayUnit, CLI flags, report tables).
DISPLAY_UNITS: dict[str, DisplayUnit] = {
    d.name: d for d in (
        DisplayUnit("rpm", "rad/s", RAD_S_PER_RPM),
        DisplayUnit("degC", "K", 1.0, ZERO_CELSIUS_K),
        DisplayUnit("MPa", "Pa", PA_PER_MPA),
        DisplayUnit("mm", "m", 1e-3),
    )
}


def display_units_of(si_unit: str) -> list[DisplayUnit]:
    """Display units defined for an SI unit (empty if none)."""
    return [d for d in DISPLAY_UNITS.values() if d.si_unit == si_unit]


def fmi_display_units() -> dict[str, dict[str, tuple[float, float]]]:
    """``{si_unit: {display name: (factor, offset)}}`` in FMI 2.0's convention."""
    table: dict[str, dict[str, tuple[float, float]]] = {}
    for d in DISPLAY_UNITS.values():
        table.setdefault(d.si_unit, {})[d.name] = d.fmi_factor_offset()
    return table


# display <-> SI conversions of one float (DisplayUnit.to_si / from_si of the table above)
rpm_to_rad_s = DISPLAY_UNITS["rpm"].to_si  # speed: rpm -> rad/s
rad_s_to_rpm = DISPLAY_UNITS["rpm"].from_si  # speed: rad/s -> rpm
celsius_to_kelvin = DISPLAY_UNITS["degC"].to_si  # temperature: degC -> K
kelvin_to_celsius = DISPLAY_UNITS["degC"].from_si  # temperature: K -> degC
mpa_to_pa = DISPLAY_UNITS["MPa"].to_si  # pressure: MPa -> Pa
pa_to_mpa = DISPLAY_UNITS["MPa"].from_si  # pressure: Pa -> MPa
