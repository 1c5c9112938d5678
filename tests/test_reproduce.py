"""`wetclutch reproduce` on a reduced grid: files, columns, and the paper's trends (MODEL.md 10)."""

import math

import pytest

from wetclutch_core.cli import main
from wetclutch_core.studies.paper_targets import DISENGAGEMENT_SPREAD_TOLERANCE
from wetclutch_core.studies.reproduce import RESULT_COLUMNS, study_points


def _values(rows, sweep, column):
    return [float(r[column]) for r in rows if r["sweep"] == sweep]


def test_results_csv_has_the_issue_columns_and_the_papers_values(reproduced):
    _, rows, _ = reproduced
    assert list(rows[0]) == list(RESULT_COLUMNS)
    assert {r["sweep"] for r in rows} == {"rotation_speed", "oil_pressure", "oil_temperature"}
    table2 = [r for r in rows if r["sweep"] == "rotation_speed"]
    assert all(r["paper_engagement_time_s"] for r in table2)
    temperature = [r for r in rows if r["sweep"] == "oil_temperature"]
    assert all(r["paper_engagement_time_s"] == "" for r in temperature)  # unpublished
    for r in table2:
        model, paper = float(r["engagement_time_s"]), float(r["paper_engagement_time_s"])
        assert math.isclose(float(r["rel_error_engagement_time"]), (model - paper) / paper,
                            rel_tol=1e-4, abs_tol=1e-5)  # 6 digits written


def test_engagement_time_rises_with_speed(reproduced):
    _, rows, _ = reproduced
    t = _values(rows, "rotation_speed", "engagement_time_s")
    assert t[0] < t[-1]


def test_engagement_time_falls_with_pressure(reproduced):
    _, rows, _ = reproduced
    t = _values(rows, "oil_pressure", "engagement_time_s")
    assert t[0] > t[-1]


@pytest.mark.parametrize("sweep", ["rotation_speed", "oil_pressure"])
def test_disengagement_time_nearly_unchanged_across_the_sweep(reproduced, sweep):
    _, rows, _ = reproduced
    t = _values(rows, sweep, "disengagement_time_s")
    mean = sum(t) / len(t)
    assert all(abs(x - mean) <= DISENGAGEMENT_SPREAD_TOLERANCE * mean for x in t)


def test_figures_and_report_are_written(reproduced):
    out, _, report = reproduced
    for name in ("figure4_rotation_speed.png", "figure5_oil_pressure.png",
                 "figure6_oil_temperature.png", "figure7_summary.png"):
        assert (out / name).stat().st_size > 10_000
    text = report.read_text(encoding="utf-8")
    assert "Trends the paper states" in text and "figure7_summary.png" in text


def test_reduced_grid_keeps_the_end_points_of_each_sweep():
    pts = study_points(("rotation_speed",), 2)
    assert [p.rotation_speed_rpm for p in pts] == [888.0, 2488.0]
    with pytest.raises(ValueError, match="at least 2"):
        study_points(("oil_pressure",), 1)


def test_reproduce_without_out_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["reproduce"])
    assert exc.value.code == 2


def test_table3_across_the_front_runs_each_member_at_table3():
    """The report's front table quotes, per Pareto member, the model's own Table 3 errors."""
    from wetclutch_core import load_parameters
    from wetclutch_core.studies.objective import run_point
    from wetclutch_core.studies.paper_targets import TABLE3
    from wetclutch_core.studies.validation_report import front_validation_lines
    from wetclutch_core.studies.variants import load_variants

    values = {"friction_scale": 1.0, "A_p": 0.0165, "k_s": 5.4e5}
    member = {"engagement_cost": 1.5, "engagement_met": False, "disengagement_cost": 0.5,
              "disengagement_met": True, "U_gd_cost": 2.0, "U_gd_met": False, "values": values}
    record = {"variant": "specified", "base": "paper_table1", "fit": {"pareto_front": [member]}}
    lines = front_validation_lines(record)
    row = next(line for line in lines if line.startswith("| 1.5 |"))
    params = load_variants()["specified"].parameters(load_parameters("paper_table1"), values)
    for pt in TABLE3:
        error = run_point(params, pt, False).t_e / pt.engagement_time_s - 1.0
        assert f"{100 * error:+.1f} %" in row
    assert "| 0.5 * |" in row  # the disengagement group met
    assert lines[-2].startswith("Over the front the 1.3 MPa engagement error runs from")
    assert front_validation_lines({"variant": "specified", "fit": {}}) == []


def test_tables_2_and_3_run_at_the_sets_base_oil_temperature():
    """The paper does not state the oil temperature of Tables 2-3: they run at the set's
    T_oil_nominal; the temperature sweep keeps its own 25/55/85 degC."""
    from wetclutch_core import compute_metrics, load_parameters, paper_scenario, simulate
    from wetclutch_core.studies.paper_targets import TABLE2, TEMPERATURE_SWEEP, evaluate_point

    hot = load_parameters("paper_table1").replace(T_oil_nominal=353.15)
    row, _ = evaluate_point(hot, TABLE2[0])
    assert row.oil_temperature_C == pytest.approx(80.0)
    assert row.as_row()["oil_temperature_C"] == pytest.approx(80.0)
    direct = compute_metrics(simulate(hot, paper_scenario(rpm=888.0, oil_temp_c=80.0)))
    assert row.engagement_time_s == direct.engagement_time_s
    assert evaluate_point(hot, TEMPERATURE_SWEEP[0])[0].oil_temperature_C == 25.0
