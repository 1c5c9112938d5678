"""Control-pressure profiles as data (wetclutch_core/profiles.py) and `simulate --profile`."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from wetclutch_core import compute_metrics, load_parameters, simulate
from wetclutch_core.cli import main
from wetclutch_core.profiles import (
    Profile,
    ProfileError,
    bounds_problems,
    default_bounds,
    load_profile,
    make_profile,
    paper_profile,
    paper_values,
    profile_axes,
    profile_from_axes,
    write_profile_csv,
    write_profile_toml,
)
from wetclutch_core.scenarios import paper_scenario

FILL = dict(paper_values(1.6e6), fill_pressure=3.0e6, fill_duration=0.5,
            ramp_start_pressure=1.3e6, ramp_duration=0.3)


def test_the_paper_scenario_is_a_point_of_the_family():
    sc = paper_scenario(rpm=2488, pressure_mpa=1.6, oil_temp_c=40)
    p = paper_profile(1.6e6)
    assert p.times == tuple(sc.pressure_times) and p.pressures == tuple(sc.pressure_values)
    assert (p.onset_time, p.release_time) == (sc.onset_time, sc.release_time)


def test_parametric_table_has_the_fill_pulse_ramp_hold_and_release():
    p = make_profile(FILL)
    assert p.times == (0.0, 0.2, 0.2, 0.7, 0.7, 1.0, 2.0, 2.3)
    assert p.pressures == (0.0, 0.0, 3e6, 3e6, 1.3e6, 1.6e6, 1.6e6, 0.0)
    assert p.pressure(0.45) == 3e6 and p.pressure(0.85) == pytest.approx(1.45e6)
    knots = make_profile({"knot1_dt": 0.1, "knot1_pressure": 2e6, "knot2_dt": 0.2,
                          "knot2_pressure": 1.5e6, "release_start": 2.0,
                          "release_duration": 0.3}, "knots")
    assert knots.times == (0.0, 0.2, pytest.approx(0.3), pytest.approx(0.5), 2.0, 2.3)
    assert knots.pressures == (0.0, 0.0, 2e6, 1.5e6, 1.5e6, 0.0)


@pytest.mark.parametrize("change, message", [
    ({"fill_pressure": -1.0}, "must be a finite number >= 0"),
    ({"hold_pressure": math.nan}, "must be a finite number >= 0"),
    ({"fill_pressure": 25e6}, "above the envelope 20 MPa"),
    ({"fill_duration": 1.9}, "after the release starts"),
    ({"nonsense": 1.0}, "unknown parameter"),
])
def test_bad_profiles_are_refused_with_the_reason(change, message):
    with pytest.raises(ProfileError, match=message):
        make_profile({**FILL, **change})


def test_toml_and_csv_round_trip_exactly(tmp_path):
    p = make_profile({**FILL, "fill_pressure": 2.9876543210987e6})
    write_profile_toml(p, tmp_path / "p.toml")
    write_profile_csv(p, tmp_path / "p.csv")
    back = load_profile(tmp_path / "p.toml")
    assert back == p
    table = load_profile(tmp_path / "p.csv")
    assert (table.times, table.pressures) == (p.times, p.pressures)
    assert (table.onset_time, table.release_time) == (0.2, 2.0)
    # the SSP's input table (header without units, extra columns) reads as the paper's profile
    src = tmp_path / "inputs.csv"
    src.write_text("time,p_control,omega_in\n0,0,1\n0.2,0,1\n0.35,1.6e6,1\n2,1.6e6,1\n"
                   "2.3,0,1\n4,0,1\n")
    ssp = load_profile(src)
    assert (ssp.onset_time, ssp.release_time, ssp.peak) == (0.2, 2.0, 1.6e6)
    assert profile_from_axes(profile_axes(p)) == p
    assert profile_from_axes(profile_axes(table)) == table


@pytest.mark.parametrize("text, suffix, message", [
    ("time [s],p_control [Pa]\n0,0\n0.2,-5\n", ".csv", "goes negative"),
    ("time [s],p_control [Pa]\n0,0\n0.2,3e7\n", ".csv", "above the envelope"),
    ("time [s],p_control [Pa]\n0,0\n0.2,x\n", ".csv", "is not two numbers"),
    ("[table]\ntime = [0, 1]\np_control = [0]\n", ".toml", "1 pressures"),
    ('kind = "parametric"\n[parameters]\nfill_pressure = 1\n', ".toml", "missing"),
    ("colour = 1\n[table]\ntime=[0,1]\np_control=[0,1]\n", ".toml", "unknown key"),
])
def test_bad_profile_files_are_refused_naming_the_file(tmp_path, text, suffix, message):
    path = tmp_path / f"bad{suffix}"
    path.write_text(text)
    with pytest.raises(ProfileError, match=message) as info:
        load_profile(path)
    assert str(path) in str(info.value)


def test_bounds_problems():
    assert bounds_problems(default_bounds()) == []
    assert "empty" in bounds_problems({})[0]
    bad = default_bounds()
    bad.update(fill_pressure=(0.0, 30e6), ramp_duration=(0.5, 0.1), colour=(0, 1))
    text = " ".join(bounds_problems(bad))
    assert "above the pressure limit" in text and "lower > upper" in text
    assert "unknown parameter 'colour'" in text
    late = dict(default_bounds(), fill_duration=(0.0, 1.5))
    assert "after the earliest release_start" in bounds_problems(late)[0]
    fixed = {n: (v, v) for n, v in paper_values(1.6e6).items()}
    assert "no free parameter" in bounds_problems(fixed)[0]


def test_a_profile_scenario_runs_as_the_paper_scenario_bit_for_bit():
    params = load_parameters()
    sc = paper_scenario(rpm=2488, pressure_mpa=1.6, oil_temp_c=40)
    prof = paper_profile(1.6e6).scenario(sc.omega_in, sc.T_oil, sc.t_end)
    assert compute_metrics(simulate(params, prof)) == compute_metrics(simulate(params, sc))


def _json_run(capsys, *argv) -> dict:
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def test_simulate_profile_runs_the_file(tmp_path, capsys):
    write_profile_toml(paper_profile(1.6e6), tmp_path / "paper.toml")
    write_profile_csv(make_profile(FILL), tmp_path / "fill.csv")
    paper = _json_run(capsys, "simulate", "--rpm", "2488", "--oil-temp-c", "40",
                      "--pressure-mpa", "1.6", "--json")
    same = _json_run(capsys, "simulate", "--rpm", "2488", "--oil-temp-c", "40", "--profile",
                     str(tmp_path / "paper.toml"), "--json")
    for key in ("engagement_time_s", "lockup_overshoot_Nm", "energy_dissipated_J",
                "disengagement_time_s", "pressure_mpa", "rpm"):
        assert same[key] == paper[key], key
    fill = _json_run(capsys, "simulate", "--rpm", "2488", "--oil-temp-c", "40", "--profile",
                     str(tmp_path / "fill.csv"), "--json")
    assert fill["pressure_mpa"] == 3.0
    assert fill["engagement_time_s"] < paper["engagement_time_s"]


def test_simulate_profile_refusals(tmp_path, capsys):
    bad = tmp_path / "neg.csv"
    bad.write_text("time [s],p_control [Pa]\n0,0\n0.3,-1\n")
    assert main(["simulate", "--profile", str(bad), "--pressure-mpa", "1.6"]) == 2
    err = capsys.readouterr().err
    assert "goes negative" in err and "give one of them" in err


def test_profile_is_a_frozen_value():
    p = Profile((0.0, 1.0), (0.0, 1.0), 0.0, math.inf)
    assert p.problems() == [] and np.isclose(p.pressure(0.5), 0.5)
    with pytest.raises(AttributeError):
        p.kind = "x"
