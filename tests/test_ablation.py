"""The ablation table (studies/ablation.py, docs/VALIDATION.md "Ablation")."""

from __future__ import annotations

import math

from wetclutch_core.studies import ablation


def _rows():
    base = {("speed", "t_e"): 0.40, ("speed", "t_d"): 0.0, ("speed", "U_gd"): -0.06,
            ("pressure", "t_e"): -0.3, ("pressure", "t_d"): 0.01, ("pressure", "U_gd"): 0.07,
            ("oil", "t_e"): 0.1, ("oil", "t_d"): -0.2, ("oil", "U_gd"): -0.06}
    no_lag = {**base, ("oil", "t_d"): 0.002}  # the lag's viscosity carries t_d(T)
    no_heat = {**base, ("speed", "U_gd"): 0.03}  # pack heating carries U_gd(speed): reversed
    no_lock = {**base, ("pressure", "t_e"): math.nan}
    return [("the set itself", "", base), ("lag without viscosity scaling", "11b", no_lag),
            ("no pack heating", "11i", no_heat), ("no fill resistance", "11b", no_lock)]


def test_carriers_name_the_mechanism_that_removes_or_reverses_a_trend():
    lines = ablation.carriers(_rows())
    oil_td = next(line for line in lines if line.startswith("- t_d over the oil sweep"))
    assert "lag without viscosity scaling" in oil_td and "pack heating" not in oil_td
    speed_u = next(line for line in lines if line.startswith("- U_gd over the speed sweep"))
    assert "no pack heating" in speed_u
    speed_te = next(line for line in lines if line.startswith("- t_e over the speed sweep"))
    assert "no single mechanism" in speed_te
    assert not any(line.startswith("- t_d over the speed") for line in lines)  # no trend


def test_section_has_the_paper_row_every_variant_and_no_lock_cells():
    text = "\n".join(ablation.ablation_section(_rows()))
    assert "| paper | Tables 2-3 | +49.3 % |" in text
    assert "no lock" in text
    assert text.count("\n| ") == 2 + len(_rows())  # header, paper and one row each


def test_json_round_trip_keeps_nan(tmp_path):
    rows = _rows()
    ablation.save(rows, tmp_path / "a.json")
    back = ablation.load(tmp_path / "a.json")
    assert [r[0] for r in back] == [r[0] for r in rows]
    assert math.isnan(back[3][2]["pressure", "t_e"])
    assert back[0][2] == rows[0][2]


def test_every_ablation_applies_to_the_default_set(params):
    for ab in ablation.ABLATIONS:
        change = ab.change(params)
        if change:
            params.replace(**change)  # a valid parameter set (ParameterError otherwise)
    labels = [ab.label for ab in ablation.ABLATIONS if ab.change(params)]
    assert "true stick -> tanh" in labels and "no pack heating" in labels
