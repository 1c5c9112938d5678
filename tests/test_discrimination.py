"""The model-discrimination machinery (MODEL.md 11): variants, residuals, Pareto
front, a tiny end-to-end study through the CLI, the report section and the written set."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from wetclutch_core.cli import main
from wetclutch_core.parameters import fields_info, load_parameters
from wetclutch_core.studies.discrimination import (
    GROUPS,
    NOT_ENGAGED_RESIDUAL,
    NOT_SETTLED_RESIDUAL,
    VARIANTS,
    friction_range,
    group_summary,
    member_residuals,
    pareto_front,
)
from wetclutch_core.studies.discrimination_report import discrimination_section
from wetclutch_core.studies.discrimination_study import load_records, write_reproduction_set
from wetclutch_core.studies.paper_targets import TABLE2


def test_every_variant_has_at_most_ten_free_parameters_inside_their_field_bounds():
    by_name = {f.name: f for f in fields_info()}
    for v in VARIANTS.values():
        assert 1 <= len(v.free) <= 10, v.name
        for fp in v.free:
            lower, upper = by_name[fp.name].metadata["bounds"]
            assert lower <= fp.lower < fp.upper <= upper, (v.name, fp.name)
        v.parameters(load_parameters("paper_table1"),
                     {fp.name: 0.5 * (fp.lower + fp.upper) for fp in v.free})  # validates


def _record(te_scale=1.0, settled=True, engages=True, behaviours=True):
    rows = []
    for p in TABLE2:
        rows.append({"t_e": te_scale * p.engagement_time_s, "t_d": p.disengagement_time_s,
                     "U_gd": p.gap_deviation_coefficient, "U_gd_pairs": 0.0,
                     "settled": settled})
    rows[-1].update(behaviours={k: behaviours for k in range(5)}, holding_ratio_1p3MPa=2.0)
    return {"error": "", "points": rows, "engages_at_lowest_pressure": engages}


def test_residuals_vanish_at_the_papers_numbers_and_penalties_apply():
    exact = member_residuals(_record(), TABLE2, "printed")
    assert np.all(exact == 0.0)
    off = member_residuals(_record(te_scale=1.1), TABLE2, "printed")
    assert off[0::4][:3] == pytest.approx([1.0, 1.0, 1.0])
    assert NOT_SETTLED_RESIDUAL in member_residuals(_record(settled=False), TABLE2, "printed")
    assert member_residuals(_record(engages=False), TABLE2, "printed")[-2] == \
        NOT_ENGAGED_RESIDUAL
    too_high = {**_record(), "friction_range": (0.02, 0.6)}  # MODEL.md 5: 0.01..0.3
    assert member_residuals(too_high, TABLE2, "printed")[-1] > 0.0
    summary = group_summary(member_residuals(_record(behaviours=False), TABLE2, "printed"), 3)
    assert not summary["admissible"] and summary["engagement_met"]


def test_u_gd_trend_residual_measures_the_speed_trend_and_joins_the_u_gd_group():
    rec = _record()  # U_gd (printed) at the paper's values: the paper's trend exactly
    plain = member_residuals(rec, TABLE2, "printed")
    with_trend = member_residuals(rec, TABLE2, "printed", u_gd_trend=True)
    n = 4 * len(TABLE2)
    assert with_trend.size == plain.size + 1
    assert with_trend[n] == pytest.approx(0.0, abs=1e-12)
    assert np.array_equal(np.delete(with_trend, n), plain)  # the rest unchanged
    # the same levels within tolerance, but U_gd falling 11 % from 888 to 2488 rpm
    u0 = TABLE2[0].gap_deviation_coefficient
    steep = _record()
    for row, u in zip(steep["points"], (u0 + 0.03, u0, u0 + 0.03 - 0.11 * (u0 + 0.03)),
                      strict=True):
        row["U_gd"] = u
    r = member_residuals(steep, TABLE2, "printed", u_gd_trend=True)
    paper = (TABLE2[-1].gap_deviation_coefficient - u0) / u0
    assert r[n] == pytest.approx((-0.11 - paper) / 0.05)
    assert np.all(np.abs(r[2:n:4]) <= 1.0)  # each level met ...
    summary = group_summary(r, len(TABLE2), u_gd_trend=True)
    assert not summary["U_gd_met"] and summary["admissible"]  # ... the trend not
    assert group_summary(member_residuals(steep, TABLE2, "printed"), len(TABLE2))["U_gd_met"]
    failed = member_residuals({"error": "boom", "points": []}, TABLE2, "printed", True)
    assert failed.size == with_trend.size


def test_check_all_counts_behaviours_at_every_point_and_settling_at_1p3_mpa():
    from wetclutch_core.studies.discrimination import BEHAVIOUR_RESIDUAL, FitSettings

    assert FitSettings().check_index == len(TABLE2) - 1
    assert FitSettings(check_all=True).check_index is None
    rec = _record()
    for row in rec["points"]:
        row.update(behaviours={k: True for k in range(5)}, holding_ratio_1p3MPa=2.0)
    rec["settles_at_lowest_pressure"] = True
    assert np.all(member_residuals(rec, TABLE2, "printed") == 0.0)
    rec["points"][0]["behaviours"][3] = False  # a behaviour fails at 888 rpm only
    r = member_residuals(rec, TABLE2, "printed")
    assert r[-3] == BEHAVIOUR_RESIDUAL and not group_summary(r, 3)["admissible"]
    rec["points"][0]["behaviours"][3] = True
    rec["settles_at_lowest_pressure"] = False
    assert member_residuals(rec, TABLE2, "printed")[-2] == NOT_SETTLED_RESIDUAL
    rec["settles_at_lowest_pressure"] = True
    rec["nominal_behaviours_failed"] = 2  # e.g. a behaviour and settling at 2388 rpm
    assert member_residuals(rec, TABLE2, "printed")[-3] == 2 * BEHAVIOUR_RESIDUAL


def test_friction_range_covers_the_factors_of_the_sub_models():
    base = load_parameters("paper_table1")
    low, high = friction_range(base)
    assert 0.01 <= low < high <= 0.3  # the paper-fit reading (MODEL.md 5)
    strong = base.replace(friction_law="stribeck", friction_static=0.12,
                          friction_pressure_exponent=0.8, friction_pressure_reference=2e4)
    assert friction_range(strong)[1] > 0.3  # light contact: the factor runs away


def test_pareto_front_keeps_only_non_dominated_admissible_members():
    def m(e, d, u, ok=True):
        return {"engagement_cost": e, "disengagement_cost": d, "U_gd_cost": u,
                "admissible": ok}
    members = [m(1, 5, 5), m(5, 1, 5), m(2, 6, 6), m(0, 0, 0, ok=False), m(1, 5, 4)]
    front = pareto_front(members)
    assert [(f["engagement_cost"], f["U_gd_cost"]) for f in front] == [(1, 4), (5, 5)]
    assert set(GROUPS) == {"engagement", "disengagement", "U_gd"}


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("discrimination")
    status = main(["discriminate", "--variant", "specified", "--maxiter", "1", "--popsize", "1",
                   "--workers", "0", "--out", str(out)])
    assert status == 0
    return out


def test_discriminate_writes_a_record_with_fit_assessment_and_identifiability(tiny_study):
    records = load_records(tiny_study)
    assert [r["variant"] for r in records] == ["specified"]
    rec = records[0]
    assert rec["fit"]["evaluations"] >= 3 and math.isfinite(rec["fit"]["cost"])
    a = rec["assessment"]
    assert len(a["table2"]) == 3 and len(a["table3"]) == 3 and len(a["temperature"]) == 3
    assert set(a["behaviours_nominal"]) >= {"four_phases", "gap_deviation_profile"}
    assert a["targets"] == len(a["acceptance"])
    ident = rec["identifiability"]["parameters"]
    assert set(ident) == {p["name"] for p in rec["free"]}
    assert all(len(d["profile"]) == 5 for d in ident.values())
    assert (tiny_study / "summary.csv").read_text(encoding="utf-8").startswith("variant,")
    json.dumps(rec)  # plain data


def test_report_section_quotes_the_study(tiny_study):
    records = load_records(tiny_study)
    text = "\n".join(discrimination_section(records, "## Model discrimination"))
    assert "specified" in text and "Identifiability" in text and "Pareto" in text
    cost = records[0]["fit"]["cost"]
    assert f"{cost:.4g}" in text


def test_the_best_variant_is_written_as_a_loadable_parameter_set(tiny_study, tmp_path):
    rec = load_records(tiny_study)[0]
    base = load_parameters("paper_table1")
    path = write_reproduction_set(rec, base, "paper_table1", tmp_path / "repro.toml")
    loaded = load_parameters(path)
    for p in rec["free"]:
        assert getattr(loaded, p["name"]) == pytest.approx(p["value"])


def test_discriminate_refuses_bad_options(capsys):
    assert main(["discriminate", "--maxiter", "0", "--workers", "0"]) == 2
    assert "maxiter" in capsys.readouterr().err


def test_reproduction_set_is_the_default_only_when_it_meets_the_acceptance(tmp_path,
                                                                          monkeypatch):
    from wetclutch_core import parameters

    monkeypatch.setattr(parameters, "PARAMETER_SET_DIR", tmp_path)
    (tmp_path / "paper_calibrated.toml").write_text("[parameters]\n", encoding="utf-8")
    repro = tmp_path / "paper_reproduction.toml"
    repro.write_text("[meta]\nmeets_acceptance = false\n[parameters]\n", encoding="utf-8")
    assert parameters.default_parameter_set_name() == "paper_calibrated"
    repro.write_text("[meta]\nmeets_acceptance = true\n[parameters]\n", encoding="utf-8")
    assert parameters.default_parameter_set_name() == "paper_reproduction"


def test_records_only_rebuilds_the_summary_and_writes_the_best_set(tiny_study, tmp_path):
    target = tmp_path / "paper_reproduction.toml"
    assert main(["discriminate", "--records-only", "--out", str(tiny_study),
                 "--write-set", str(target)]) == 0
    assert load_parameters(target).friction_law == load_parameters("paper_table1").friction_law
    assert main(["discriminate", "--records-only", "--out", str(tmp_path / "empty")]) == 2


def test_report_judges_the_u_gd_variant_the_set_was_fitted_to():
    from wetclutch_core.studies.paper_targets import PointResult
    from wetclutch_core.studies.validation_report import acceptance_rows

    p = TABLE2[0]
    row = PointResult(p, p.engagement_time_s, p.disengagement_time_s,
                      p.gap_deviation_coefficient + 0.2, p.gap_deviation_coefficient, True)
    u_item = {variant: next(a for a in acceptance_rows([row], variant) if "U_gd" in a[0])
              for variant in ("printed", "pairs")}
    assert not u_item["printed"][3] and u_item["pairs"][3]
    assert "pairs" in u_item["pairs"][0]


def test_checked_fits_are_reported_with_what_each_missed():
    from pathlib import Path

    from wetclutch_core.studies.discrimination_report import checked_fit_lines

    folder = Path(__file__).resolve().parents[1] / "docs" / "discrimination_checked"
    records = load_records(folder)
    assert records
    lines = checked_fit_lines(records)
    for rec in records:
        a = rec["assessment"]
        row = next(line for line in lines if line.startswith(f"| {rec['variant']} | yes")
                   or line.startswith(f"| {rec['variant']} | no"))
        assert f"{a['targets_met']} of {a['targets']}" in row
        for name, item in a["acceptance"].items():
            assert (name in row) is (not item["met"])
    complete = [r for r in records if r["assessment"]["targets_met"] == r["assessment"]["targets"]
                and r["assessment"]["behaviours_all_points"]]
    assert ("No fit here meets every" in "\n".join(lines)) is (not complete)


def test_refine_continues_a_fit_locally_from_its_values(tiny_study, tmp_path, capsys):
    """--start-from: Nelder-Mead from another record's values; the start is the first member,
    so the result is never worse than the start, and the record says how it was found."""
    start = tiny_study / "specified.json"
    out = tmp_path / "refined"
    assert main(["discriminate", "--variant", "specified", "--start-from", str(start),
                 "--refine-evaluations", "6", "--workers", "0", "--out", str(out)]) == 0
    before = json.loads(start.read_text(encoding="utf-8"))
    after = load_records(out)[0]
    assert after["fit"]["evaluations"] <= 6
    assert after["fit"]["method"].startswith("Nelder-Mead from ")
    assert str(start) in after["fit"]["method"]
    start_values = {p["name"]: p["value"] for p in before["free"]}
    first = VARIANTS["specified"].free
    assert after["fit"]["cost"] <= cost_at(start_values, first) + 1e-12
    capsys.readouterr()
    assert main(["discriminate", "--start-from", str(start), "--out", str(tmp_path / "x")]) == 2
    assert "exactly one --variant" in capsys.readouterr().err


def cost_at(values, free):
    """Cost of a member of the 'specified' variant (the fit's objective, FitSettings())."""
    from wetclutch_core.studies.discrimination import FitSettings, refine_variant

    fit = refine_variant(VARIANTS["specified"], load_parameters("paper_table1"), FitSettings(),
                         values, 1, "test")
    assert fit.evaluations == 1 and set(fit.values) == {fp.name for fp in free}
    return fit.cost
