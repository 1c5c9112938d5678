"""The variants file and ``wetclutch calibrate`` (a fit of the variant 'specified'); no full
fit."""

import math
import tomllib

import pytest

from wetclutch_core.cli import main
from wetclutch_core.parameters import fields_info, load_parameters
from wetclutch_core.studies.fitting import FitSettings, evaluate_values, settings_for
from wetclutch_core.studies.paper_targets import TABLE2
from wetclutch_core.studies.variants import VariantError, load_variants, parse_variants


def test_every_variant_has_at_most_ten_free_parameters_inside_their_field_bounds():
    by_name = {f.name: f for f in fields_info()}
    for v in load_variants().values():
        assert 1 <= len(v.free) <= 10, v.name
        for fp in v.free:
            lower, upper = by_name[fp.name].metadata["bounds"]
            assert lower <= fp.lower < fp.upper <= upper, (v.name, fp.name)
            mid = 0.5 * (fp.lower + fp.upper)
            assert math.isclose(fp.from_unit(fp.to_unit(mid)), mid)
        v.parameters(load_parameters("paper_table1"),
                     {fp.name: 0.5 * (fp.lower + fp.upper) for fp in v.free})  # validates


def test_a_free_parameter_without_bounds_searches_its_fields_own_bounds():
    variants = parse_variants('[variants.x]\nfree = { pressure_lag = {} }\n')
    fp = variants["x"].free[0]
    md = {f.name: f.metadata for f in fields_info()}["pressure_lag"]
    assert (fp.lower, fp.upper) == md["bounds"] and not fp.log_scale
    assert fp.reason == md["description"]


def test_a_shared_box_serves_every_variant_that_frees_the_field():
    text = ('[boxes]\nA_p = { lower = 0.01, upper = 0.03 }\n'
            '[variants.a]\nfree = { A_p = {} }\n'
            '[variants.b]\nfree = { A_p = { upper = 0.02, log = true } }\n')
    a, b = (v.free[0] for v in parse_variants(text).values())
    assert (a.lower, a.upper, a.log_scale) == (0.01, 0.03, False)
    assert (b.lower, b.upper, b.log_scale) == (0.01, 0.02, True)  # the variant narrows it
    with pytest.raises(VariantError) as exc:
        parse_variants('[boxes]\nk_s = { lower = -1.0, upper = 1.0 }\n[other]\nx = 1\n')
    assert "boxes.k_s" in str(exc.value) and "unknown table [other]" in str(exc.value)


def test_a_bad_variant_is_refused_naming_every_problem():
    text = ('[variants.bad]\nmystery = 1\nsettings = { popsize = 0, speed = 2 }\n'
            '[variants.bad.free]\nnosuch = {}\npressure_lag = { upper = 0.5 }\n'
            'A_p = { log = true }\n'
            '[variants.bad.fixed]\npressure_lag = 0.1\nfriction_law = "wet"\n')
    with pytest.raises(VariantError) as exc:
        parse_variants(text)
    problems = "\n".join(exc.value.problems)
    for part in ("mystery", "speed", "popsize = 0: must be a whole number >= 1", "nosuch",
                 "leaves the field's bounds", "A_p", "both fixed and free", "friction_law"):
        assert part in problems, part


def test_settings_come_from_the_variant_and_flags_override_them():
    specified = load_variants()["specified"]
    s = settings_for(specified)
    assert (s.u_gd_weight, s.maxiter, s.seed) == (0.2, 15, 20240902)
    assert settings_for(specified, maxiter=3, seed=None).maxiter == 3
    assert settings_for(specified, seed=None).seed == 20240902
    assert FitSettings().u_gd_weight == 1.0


def test_the_u_gd_weight_scales_only_the_u_gd_residuals():
    base = load_parameters("paper_table1")
    specified = load_variants()["specified"]
    values = {fp.name: getattr(base, fp.name) for fp in specified.free}
    record, full = evaluate_values(specified, base, values, FitSettings(points=TABLE2[-1:]))
    light = FitSettings(points=TABLE2[-1:], u_gd_weight=0.2).residuals(record)
    assert light["2488 rpm U_gd"] == pytest.approx(0.2 * full["2488 rpm U_gd"])
    assert light["2488 rpm t_e"] == full["2488 rpm t_e"]


def test_a_clutch_that_cannot_hold_T_r_is_penalised():
    base = load_parameters("paper_table1")
    specified = load_variants()["specified"]
    settings = FitSettings(points=TABLE2[:1])
    values = {fp.name: getattr(base, fp.name) for fp in specified.free}
    weak_rec, weak = evaluate_values(specified, base, values | {"friction_scale": 0.5},
                                     settings)
    strong_rec, strong = evaluate_values(specified, base, values, settings)
    assert weak_rec.points[0].holding_ratio < 1.0 < strong_rec.points[0].holding_ratio
    assert weak["holding at 1.3 MPa"] > strong["holding at 1.3 MPa"]


def test_tiny_calibration_writes_a_loadable_set(tmp_path, capsys):
    path = tmp_path / "fitted.toml"
    status = main(["calibrate", "--maxiter", "1", "--popsize", "1", "--workers", "0",
                   "--points", "2488", "--out", str(path)])
    assert status in (0, 1)  # 1: the holding margin is missed, and the header says so
    loaded = load_parameters(path)
    doc = tomllib.loads(path.read_text(encoding="utf-8"))
    free = [fp.name for fp in load_variants()["specified"].free]
    assert doc["meta"]["free_parameters"] == free
    assert doc["meta"]["variant"] == "specified"
    assert len(doc["meta"]["residual_names"]) == len(doc["meta"]["residuals"])
    for fp in load_variants()["specified"].free:
        assert fp.lower <= getattr(loaded, fp.name) <= fp.upper
    assert "Fit residuals" in path.read_text(encoding="utf-8")
    capsys.readouterr()
    assert main(["calibrate", "--out", str(path), "--maxiter", "1"]) == 2  # exists
    assert "--force" in capsys.readouterr().err
    assert main(["calibrate", "--points", "999", "--dry-run"]) == 2
    assert "Table 2 has no point at 999" in capsys.readouterr().err
