"""Issue 29 (edges, round 3): no file touched that the user did not name, no traceback.

Each test is named after the item of the issue it pins (``item_N``)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest

from wetclutch_core.cli import main

#: a short sweep point: the pressure has risen and the clutch is slipping (seconds of CPU)
SHORT = ["--t-end", "0.4", "--workers", "0", "--no-progress"]


def _out_err(capsys) -> tuple[str, str]:
    captured = capsys.readouterr()
    return captured.out, captured.err


# -- 1: the text summary of a sweep whose points settle ----------------------------------------
def test_item_1_a_settled_sweep_prints_every_metric_and_names_its_file(tmp_path, capsys):
    from wetclutch_core.studies.sweep.metric_names import NUMERIC_METRICS, metric_display
    from wetclutch_core.studies.sweep.store import read_rows

    out = tmp_path / "s.csv"
    # the default --t-end (4 s): the plates come to rest, so every metric has a value
    assert main(["sweep", "--rpm", "2488", "--workers", "0", "--no-progress",
                 "--out", str(out)]) == 0
    text, err = _out_err(capsys)
    rows, _ = read_rows(out)
    assert rows[0]["settled"] is True and math.isfinite(rows[0]["settling_time_s"])
    assert "Traceback" not in err
    for name in NUMERIC_METRICS:
        assert metric_display(name)[0] in text
    assert f"results -> {out}" in text


def test_item_1_a_metric_without_a_label_is_summarised_from_its_name(capsys):
    from wetclutch_core.commands.sweep import print_summary

    summary = {"points": 1, "axes": ["rpm"], "computed": 0, "skipped_existing": 1, "ok": 1,
               "failed": 0, "failures": [], "out": None, "figures": [],
               "metrics": {"lockup_overshoot_rad_s": {"min": 1.0, "max": 2.0, "finite": 1}}}
    print_summary(summary)
    text = capsys.readouterr().out
    assert "lockup overshoot" in text and "1 .. 2 rad/s" in text


def test_item_1_sensitivity_offers_and_analyses_the_settling_time(capsys):
    from wetclutch_core.commands.sensitivity import print_summary
    from wetclutch_core.studies.sweep.metric_names import NUMERIC_METRICS

    assert main(["sensitivity", "--metrics", "nonsense", "--samples", "2"]) == 2
    _, err = _out_err(capsys)
    for name in NUMERIC_METRICS:  # the choices offered are the metrics a row has
        assert name in err
    entry = {"S1": {"rpm": 0.5}, "S1_conf": {"rpm": 0.1}, "ST": {"rpm": 0.6},
             "ST_conf": {"rpm": 0.1}}
    print_summary({"factors": {"rpm": (888.0, 2488.0)}, "samples": 2, "runs": 6,
                   "computed": 6, "failed": 0, "indices": {name: entry
                                                           for name in NUMERIC_METRICS},
                   "skipped_metrics": {}, "out": None, "plot": None, "points_out": None})
    assert "settling time" in capsys.readouterr().out
