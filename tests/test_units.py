"""Units: SI exponents, display units and converters (wetclutch_core/units.py)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from wetclutch_core import units

ROOT = Path(__file__).resolve().parents[1]


def test_derived_units_resolve_to_si_base_exponents():
    assert units.base_unit_exponents("N*m") == {"kg": 1, "m": 2, "s": -2}
    assert units.base_unit_exponents("N*s/m") == {"kg": 1, "s": -1}
    assert units.base_unit_exponents("1/m2") == {"m": -2}
    assert units.base_unit_exponents("N*m*s/rad") == {"kg": 1, "m": 2, "s": -1, "rad": -1}
    assert units.base_unit_exponents("1") == {}


@pytest.mark.parametrize("bad, fragment", [("furlong/s", "unknown symbol 'furlong'"),
                                           ("m/s/s", "at most one '/'"),
                                           ("m^2", "cannot read the factor")])
def test_unreadable_units_are_named(bad, fragment):
    with pytest.raises(units.UnitError, match=fragment):
        units.base_unit_exponents(bad)


def test_display_conversions_invert_and_match_the_definitions():
    assert units.celsius_to_kelvin(40.0) == 313.15
    assert units.kelvin_to_celsius(units.ZERO_CELSIUS_K) == 0.0
    assert units.rpm_to_rad_s(60.0) == pytest.approx(2.0 * math.pi, rel=1e-15)
    assert units.mpa_to_pa(1.6) == 1.6e6 and units.pa_to_mpa(2e6) == 2.0
    for d in units.DISPLAY_UNITS.values():
        assert d.from_si(d.to_si(12.5)) == pytest.approx(12.5, rel=1e-14)
        factor, offset = d.fmi_factor_offset()  # FMI: display = factor * si + offset
        assert factor * d.to_si(12.5) + offset == pytest.approx(12.5, rel=1e-12)


def test_fmi_display_units_give_degc_with_the_celsius_offset():
    table = units.fmi_display_units()
    assert table["K"]["degC"] == (1.0, -273.15)
    assert table["rad/s"]["rpm"] == (60.0 / (2.0 * math.pi), 0.0)


def test_zero_celsius_is_written_once_in_the_code():
    files = list((ROOT / "wetclutch_core").rglob("*.py")) + list((ROOT / "fmu_src").glob("*.py"))
    files.append(ROOT / "build_fmu.py")
    holders = [p.relative_to(ROOT).as_posix() for p in files
               if "273.15" in p.read_text(encoding="utf-8")]
    assert holders == ["wetclutch_core/units.py"]
