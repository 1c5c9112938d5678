"""The calibration machinery (residuals, bounds, constraint, writing the set); no full fit."""

import math
import tomllib

import pytest

from wetclutch_core.parameters import fields_info, load_parameters
from wetclutch_core.studies.calibration import (
    FREE_PARAMETERS,
    NOT_ENGAGED_RESIDUAL,
    CalibrationSettings,
    PointResult,
    calibrate,
    evaluate,
    point_residuals,
    write_calibrated_set,
)
from wetclutch_core.studies.paper_targets import TABLE2


def test_at_most_four_free_parameters_within_their_field_bounds():
    assert 1 <= len(FREE_PARAMETERS) <= 4
    by_name = {f.name: f for f in fields_info()}
    for fp in FREE_PARAMETERS:
        lower, upper = by_name[fp.name].metadata["bounds"]
        assert lower <= fp.lower < fp.upper <= upper
        assert math.isclose(fp.from_unit(fp.to_unit(0.5 * (fp.lower + fp.upper))),
                            0.5 * (fp.lower + fp.upper))


def test_residuals_are_errors_over_the_acceptance_tolerances():
    p = TABLE2[0]
    exact = PointResult(p, p.engagement_time_s, p.disengagement_time_s,
                        p.gap_deviation_coefficient, 0.0, True)
    assert point_residuals(exact, "printed") == pytest.approx([0.0, 0.0, 0.0])
    off = PointResult(p, 1.1 * p.engagement_time_s, 0.95 * p.disengagement_time_s,
                      p.gap_deviation_coefficient + 0.05, 0.0, True)
    assert point_residuals(off, "printed") == pytest.approx([1.0, -1.0, 1.0])
    never = PointResult(p, math.nan, p.disengagement_time_s, p.gap_deviation_coefficient,
                        0.0, True)
    assert point_residuals(never, "printed")[0] == NOT_ENGAGED_RESIDUAL


def test_a_clutch_that_cannot_hold_T_r_is_penalised():
    base = load_parameters("paper_table1")
    settings = CalibrationSettings(points=TABLE2[:1])
    weak = evaluate(base, {"friction_scale": 0.5}, settings)
    strong = evaluate(base, {"friction_scale": 1.0}, settings)
    assert weak.holding_ratio < 1.0 < strong.holding_ratio
    assert weak.residuals[-1] > 0.0


def test_tiny_calibration_improves_on_its_start_and_writes_a_loadable_set(tmp_path):
    base = load_parameters("paper_table1")
    settings = CalibrationSettings(maxiter=1, popsize=1, points=TABLE2[-1:])
    start = evaluate(base, {fp.name: getattr(base, fp.name) for fp in FREE_PARAMETERS},
                     settings)
    best = calibrate(base, settings)
    assert best.cost <= start.cost
    for fp in FREE_PARAMETERS:
        assert fp.lower <= best.values[fp.name] <= fp.upper
    path = tmp_path / "fitted.toml"
    params = base.replace(**best.values)
    write_calibrated_set(params, best, settings, path, base, "paper_table1")
    loaded = load_parameters(path)
    assert loaded == params
    doc = tomllib.loads(path.read_text(encoding="utf-8"))
    assert doc["meta"]["free_parameters"] == [fp.name for fp in FREE_PARAMETERS]
    assert "Fit residuals" in path.read_text(encoding="utf-8")
