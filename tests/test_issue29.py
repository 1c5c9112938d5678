"""Issue 29 (edges, round 3): no file touched that the user did not name, no traceback.

Each test is named after the item of the issue it pins (``item_N``)."""

from __future__ import annotations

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


# -- 2 and 9: the lock and the journal are the sweep's own regular files -----------------------
def _planted(tmp_path, kind: str, target_name: str) -> tuple[Path, Path | None]:
    """A sweep's lock or journal path planted as ``kind`` (link / dangling / fifo)."""
    from wetclutch_core.studies.sweep.store import journal_path, lock_path

    out = tmp_path / "R.csv"
    own = lock_path(out) if target_name == "lock" else journal_path(out)
    victim = tmp_path / "victim.txt"
    if kind == "link":
        victim.write_text("precious\n")
        own.symlink_to(victim)
    elif kind == "dangling":
        own.symlink_to(victim)
    else:
        os.mkfifo(own)
    return out, victim


@pytest.mark.parametrize("which", ["lock", "journal"])
@pytest.mark.parametrize("kind", ["link", "dangling", "fifo"])
@pytest.mark.parametrize("mode", [[], ["--force"], ["--resume"]])
def test_item_2_9_a_planted_lock_or_journal_is_refused_and_its_target_untouched(
        tmp_path, capsys, which, kind, mode):
    out, victim = _planted(tmp_path, kind, which)
    assert main(["sweep", "--rpm", "888", "--out", str(out), *mode, *SHORT]) == 2
    _, err = _out_err(capsys)
    assert ("symbolic link" if kind != "fifo" else "FIFO") in err and which in err
    assert "Traceback" not in err and not out.exists()
    if kind == "link":
        assert victim.read_text() == "precious\n"
    else:
        assert not victim.exists()


@pytest.mark.parametrize("kind", ["link", "dangling", "fifo"])
def test_item_2_9_the_store_itself_refuses_a_planted_journal_or_lock(tmp_path, kind):
    from wetclutch_core.studies.sweep.store import ResultFileError, ResultStore

    for which in ("lock", "journal"):
        folder = tmp_path / which
        folder.mkdir()
        out, victim = _planted(folder, kind, which)
        # planted after the command's checks (a race): the store refuses it at once
        with pytest.raises(ResultFileError, match="symbolic link|FIFO"):
            ResultStore(out, ["rpm"], "cid", resume=True)
        if kind == "link":
            assert victim.read_text() == "precious\n"
        else:
            assert not victim.exists()


# -- 12: journal lines and result cells that are no sweep row ---------------------------------
@pytest.mark.parametrize("line", ["42", "null", "NaN", '{"status": "ok"}',
                                  '{"point": "7", "status": "ok"}', '{"point": 1.5}'])
def test_item_12_a_journal_line_that_is_no_row_is_refused_before_any_point(
        tmp_path, capsys, monkeypatch, line):
    import wetclutch_core.studies.sweep.engine as engine
    from wetclutch_core.studies.sweep.store import journal_path

    out = tmp_path / "j.csv"
    journal_path(out).write_text(line + "\n")
    monkeypatch.setattr(engine, "evaluate_point", lambda *_: pytest.fail("a point ran"))
    assert main(["sweep", "--rpm", "888", "--out", str(out), "--resume", *SHORT]) == 2
    _, err = _out_err(capsys)
    assert "line 1" in err and "not a sweep row" in err and "Traceback" not in err


@pytest.mark.parametrize("cell", ["inf", "nan", "1.5", "-1"])
def test_item_12_a_point_that_is_no_whole_number_in_a_result_file_is_a_message(
        tmp_path, capsys, cell):
    out = tmp_path / "r.csv"
    assert main(["sweep", "--rpm", "888", "--out", str(out), *SHORT]) == 0
    lines = out.read_text().splitlines()
    lines[1] = cell + lines[1][lines[1].index(","):]
    out.write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    assert main(["sweep", "--rpm", "888", "--out", str(out), "--resume", *SHORT]) == 2
    _, err = _out_err(capsys)
    assert "point" in err and "whole number" in err and "Traceback" not in err


# -- 3: no command writes a file a running sweep holds ----------------------------------------
def test_item_3_simulate_refuses_an_out_that_a_sweep_is_writing(tmp_path, capsys):
    from wetclutch_core.studies.sweep.store import ResultLock, lock_path

    out = tmp_path / "F.csv"
    lock = ResultLock(out)  # a sweep on F.csv that has not reached its first checkpoint
    try:
        assert main(["simulate", "--t-end", "0.3", "--out", str(out)]) == 2
        _, err = _out_err(capsys)
        assert str(lock_path(out)) in err and "being written by a sweep" in err
        assert not out.exists()
        assert main(["plot", str(tmp_path / "none.csv"), "--out", str(out)]) == 2
        assert "being written by a sweep" in _out_err(capsys)[1]
    finally:
        lock.release()


def test_item_3_a_sweep_that_starts_during_simulate_keeps_its_file(tmp_path, capsys,
                                                                   monkeypatch):
    import wetclutch_core.metrics as metrics_module  # simulate imports it inside run()
    from wetclutch_core.studies.sweep.store import ResultLock

    out = tmp_path / "F.csv"
    taken = []

    original = metrics_module.compute_metrics

    def sweep_starts(result):  # the sweep takes the lock while simulate integrates
        taken.append(ResultLock(out))
        return original(result)

    monkeypatch.setattr(metrics_module, "compute_metrics", sweep_starts)
    try:
        assert main(["simulate", "--t-end", "0.3", "--out", str(out)]) == 1
        text, err = _out_err(capsys)
        assert "NOT written" in text and "being written by a sweep" in err
        assert not out.exists()
    finally:
        taken[0].release()


# -- 4: nothing replaced without --force ------------------------------------------------------
def test_item_4_sweep_figures_are_not_replaced_without_force(tmp_path, capsys):
    out = tmp_path / "s.csv"
    figure = tmp_path / "s_figure7.png"
    figure.write_bytes(b"mine")
    base = ["sweep", "--rpm", "888,2488", "--out", str(out), "--figure7", *SHORT]
    assert main(base) == 2
    _, err = _out_err(capsys)
    assert str(figure) in err and "--force" in err
    assert figure.read_bytes() == b"mine" and not out.exists()
    assert main([*base, "--force"]) == 0
    assert figure.read_bytes()[:4] == b"\x89PNG"


def test_item_4_reproduce_refuses_a_folder_holding_its_results(tmp_path, capsys):
    folder = tmp_path / "repro"
    folder.mkdir()
    (folder / "results.csv").write_text("mine\n")
    (folder / "VALIDATION.md").write_text("mine\n")
    assert main(["reproduce", "--out", str(folder), "--report", str(folder / "VALIDATION.md"),
                 "--points-per-sweep", "2", "--no-progress"]) == 2
    _, err = _out_err(capsys)
    assert "results.csv" in err and "VALIDATION.md" in err and "--force" in err
    assert (folder / "results.csv").read_text() == "mine\n"


def test_item_4_sensitivity_refuses_existing_out_and_plot(tmp_path, capsys):
    out, plot = tmp_path / "i.csv", tmp_path / "b.png"
    out.write_text("mine\n")
    plot.write_bytes(b"mine")
    assert main(["sensitivity", "--samples", "2", "--out", str(out), "--plot", str(plot),
                 *SHORT]) == 2
    _, err = _out_err(capsys)
    assert f"--out {str(out)!r} exists" in err and f"--plot {str(plot)!r} exists" in err
    assert "--force" in err
    assert out.read_text() == "mine\n" and plot.read_bytes() == b"mine"


@pytest.mark.parametrize("command", [["simulate", "--t-end", "0.3"],
                                     ["sweep", "--rpm", "888", *SHORT]])
def test_item_4_a_fifo_given_as_out_is_refused_and_kept(tmp_path, capsys, command):
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    assert main([*command, "--out", str(fifo), "--force"]) == 2
    _, err = _out_err(capsys)
    assert "FIFO" in err and "regular file" in err
    import stat

    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
