"""`wetclutch sensitivity`: Sobol indices from a Saltelli design run by the sweep engine."""

from __future__ import annotations

import csv
import json

import pytest

from wetclutch_core.cli import main
from wetclutch_core.parameters import ParameterError
from wetclutch_core.studies.sensitivity import analyse, saltelli_points, sobol_indices


def test_indices_of_a_linear_function_match_their_closed_form():
    """Y = a X1 + b X2 with X uniform: S1_i = ST_i = a_i^2 w_i^2 / sum_j a_j^2 w_j^2."""
    pytest.importorskip("SALib")
    factors = {"rpm": (888.0, 2488.0), "pressure_mpa": (1.3, 1.7)}
    slopes = {"rpm": 1e-4, "pressure_mpa": 1.0}
    points = saltelli_points(factors, 512, seed=1)
    rows = [{"status": "ok", "engagement_time_s": sum(slopes[n] * p[n] for n in factors)}
            for p in points]
    indices, skipped = analyse(factors, rows, ["engagement_time_s"], 512, resamples=50)
    assert not skipped
    variance = {n: (slopes[n] * (hi - lo)) ** 2 for n, (lo, hi) in factors.items()}
    for name in factors:
        share = variance[name] / sum(variance.values())
        assert indices["engagement_time_s"]["S1"][name] == pytest.approx(share, abs=0.03)
        assert indices["engagement_time_s"]["ST"][name] == pytest.approx(share, abs=0.03)


def test_failed_runs_leave_the_metric_without_indices():
    pytest.importorskip("SALib")
    # R_i >= R_o = 0.094 m is an invalid set: part of the design fails
    result = sobol_indices({"R_i": (0.05, 0.1)}, samples=2, workers=0, t_end=0.3,
                           metrics=["peak_torque_Nm"], progress=False)
    assert result.sweep.n_failed > 0
    assert not result.indices
    assert "failed" in result.skipped["peak_torque_Nm"]


def test_bad_factors_are_all_reported():
    with pytest.raises(ParameterError) as info:
        sobol_indices({"rpm": (2488.0, 888.0), "n_pairs": (2, 8), "nope": (0, 1)}, samples=6)
    assert len(info.value.problems) == 4  # order, integer factor, unknown name, not 2^k


def test_cli_rejects_lists_bad_sample_sizes_and_unknown_metrics(capsys):
    assert main(["sensitivity", "--rpm", "888,1688,2488", "--samples", "10",
                 "--metrics", "engagement_time_s,speed"]) == 2
    err = capsys.readouterr().err
    assert "not a list of 3" in err and "power of 2" in err and "unknown speed" in err


def test_cli_runs_the_model_and_writes_indices_and_a_bar_chart(capsys, tmp_path):
    pytest.importorskip("SALib")
    out, plot = tmp_path / "indices.csv", tmp_path / "sobol.png"
    points = tmp_path / "runs.csv"
    args = ["sensitivity", "--rpm", "888:2488", "--pressure-mpa", "1.4:1.7",
            "--oil-temp-c", "40", "--samples", "4", "--t-end", "2.0", "--workers", "0",
            "--metrics", "engagement_time_s,peak_torque_Nm", "--resamples", "20",
            "--points-out", str(points), "--out", str(out), "--plot", str(plot), "--json"]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["runs"] == 4 * (2 + 2) and summary["failed"] == 0
    assert set(summary["indices"]) == {"engagement_time_s", "peak_torque_Nm"}
    assert set(summary["indices"]["peak_torque_Nm"]["ST"]) == {"rpm", "pressure_mpa"}
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {(r["metric"], r["factor"]) for r in rows} == {
        (m, f) for m in ("engagement_time_s", "peak_torque_Nm") for f in ("rpm", "pressure_mpa")}
    assert plot.stat().st_size > 0
    # the same study again reuses every run
    assert main(args + ["--resume"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["computed"] == 0 and again["indices"] == summary["indices"]
