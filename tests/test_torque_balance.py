"""The rigid-shaft reading of engagement times (studies/torque_balance.py)."""

from types import SimpleNamespace

import numpy as np
import pytest

from wetclutch_core import load_parameters
from wetclutch_core.studies.paper_targets import TABLE2, TABLE3
from wetclutch_core.studies.torque_balance import read_engagement_times, torque_balance_lines
from wetclutch_core.units import rpm_to_rad_s

I_F, T_R = 0.3, 460.0


def _times(t0, torque_of_p, speeds, pressures, p_speed, speed_rpm):
    """Engagement times of a shaft with a constant slipping torque: t0 + I w / (T - T_r)."""
    net = lambda p: torque_of_p(p) - T_R  # noqa: E731
    ts = [t0 + I_F * rpm_to_rad_s(n) / net(p_speed) for n in speeds]
    tp = [t0 + I_F * rpm_to_rad_s(speed_rpm) / net(p) for p in pressures]
    return ts, tp


def test_the_reading_recovers_a_known_shaft_and_torque_law():
    law = lambda p: 600.0 * (p / 1.6e6) ** 0.35  # noqa: E731
    speeds, pressures = [888.0, 1688.0, 2488.0], [1.3e6, 1.5e6, 1.7e6]
    ts, tp = _times(0.55, law, speeds, pressures, 1.6e6, 2488.0)
    r = read_engagement_times(speeds, ts, 1.6e6, pressures, tp, 2488.0, I_F, T_R)
    assert r.dead_time == pytest.approx(0.55, rel=1e-12)
    assert r.pressures == (1.3e6, 1.5e6, 1.6e6, 1.7e6)
    assert np.allclose(r.slipping_torque, [law(p) for p in r.pressures], rtol=1e-10)
    assert r.exponent == pytest.approx(0.35, rel=1e-9)
    assert r.friction_exponent == pytest.approx(-0.65, rel=1e-9)
    assert r.torque_ratio == pytest.approx((1.7 / 1.3) ** 0.35, rel=1e-10)


def test_the_reading_refuses_times_it_cannot_read():
    with pytest.raises(ValueError, match="does not rise"):
        read_engagement_times([888, 2488], [1.0, 0.9], 1.6e6, [1.3e6], [1.4], 2488, I_F, T_R)
    with pytest.raises(ValueError, match="not after t_0"):
        read_engagement_times([888, 2488], [0.8, 1.2], 1.6e6, [1.3e6], [0.2], 2488, I_F, T_R)
    with pytest.raises(ValueError, match="not after t_0"):
        read_engagement_times([888, 2488], [0.8, 1.2], 1.6e6, [1.3e6], [float("nan")], 2488,
                              I_F, T_R)


def test_the_papers_times_ask_for_a_flatter_torque_than_its_friction_law():
    """The finding of docs/VALIDATION.md section 4, derived from the published numbers: a
    slipping torque that changes less with the pressure than paper Eq. 16's p^0.6."""
    p = load_parameters("paper_table1")
    r = read_engagement_times([x.rotation_speed_rpm for x in TABLE2],
                              [x.engagement_time_s for x in TABLE2], 1.6e6,
                              [1e6 * x.oil_pressure_MPa for x in TABLE3],
                              [x.engagement_time_s for x in TABLE3], 2488.0, p.I_f, p.T_r)
    assert 0 < r.exponent < 0.6
    assert all(d < p.T_r for d in r.net_torque)
    assert list(r.net_torque) == sorted(r.net_torque)


def _row(sweep, rpm, mpa, t_model):
    pt = next(x for x in (*TABLE2, *TABLE3)
              if x.rotation_speed_rpm == rpm and x.oil_pressure_MPa == mpa and x.sweep == sweep)
    return SimpleNamespace(sweep=sweep, point=pt, engagement_time_s=t_model)


def test_the_report_shows_both_readings_and_says_when_the_models_does_not_apply():
    p = load_parameters("paper_table1")
    rows = [_row("rotation_speed", x.rotation_speed_rpm, 1.6, 1.05 * x.engagement_time_s)
            for x in TABLE2]
    rows += [_row("oil_pressure", 2488.0, x.oil_pressure_MPa, 1.05 * x.engagement_time_s)
             for x in TABLE3]
    text = "\n".join(torque_balance_lines(rows, p))
    assert "| 1.3 |" in text and "model's own times read" in text
    rows[-3] = _row("oil_pressure", 2488.0, 1.3, float("inf"))
    text = "\n".join(torque_balance_lines(rows, p))
    assert "cannot be read this way" in text and "| 1.3 |" in text
    assert torque_balance_lines([r for r in rows if r.sweep != "oil_pressure"], p) == []


# --- the free values' physical ranges (variants.toml [physical], MODEL.md 10) ----------------

def test_every_shipped_free_value_of_a_converged_variant_has_a_physical_range():
    from wetclutch_core.studies.variants import load_variants, physical_ranges

    ranges = physical_ranges()
    for v in load_variants().values():
        if dict(v.fixed).get("stick_friction") == 1:
            assert {fp.name for fp in v.free} <= set(ranges), v.name


def test_a_bad_physical_range_is_refused_naming_it():
    from wetclutch_core.studies.variants import VariantError, parse_variants

    with pytest.raises(VariantError) as exc:
        parse_variants('[physical]\nk_s = { lower = 2.0, upper = 1.0, reason = "x" }\n'
                       'nosuch = { lower = 0, upper = 1, reason = "y" }\n'
                       'A_p = { lower = 0.01 }\n[variants.a]\nfree = { A_p = {} }\n')
    text = "\n".join(exc.value.problems)
    assert "physical.k_s" in text and "physical.nosuch" in text and "physical.A_p" in text


def test_the_report_names_a_fitted_value_outside_its_physical_range():
    from wetclutch_core.studies.discrimination_report import outside_physical
    from wetclutch_core.studies.variants import physical_ranges

    rng = physical_ranges()["friction_dynamic"]
    inside = {"free": [{"name": "friction_dynamic", "value": 0.5 * (rng.lower + rng.upper)}]}
    below = {"free": [{"name": "friction_dynamic", "value": 0.5 * rng.lower}]}
    unknown = {"free": [{"name": "cooling_time", "value": 6.0}]}
    assert outside_physical(inside) == ""
    assert "friction_dynamic" in outside_physical(below) and "range" in outside_physical(below)
    assert "no range written" in outside_physical(unknown)
