"""`wetclutch sweep`: designs, execution backends, failures, the result file and --resume.

Points are simulated to t_end = 0.8 s: the engagement (~0.42-0.62 s) is complete, and the
checks here compare runs with each other (bit for bit), which needs no settled plates.
"""

from __future__ import annotations

import json
import math
import os

import pytest

from wetclutch_core import compute_metrics, paper_scenario, simulate
from wetclutch_core.cli import main
from wetclutch_core.parameters import ParameterError
from wetclutch_core.solver import SolverOptions
from wetclutch_core.studies.sweep.design import parse_axis_spec
from wetclutch_core.studies.sweep.engine import METRIC_COLUMNS, PointTask, evaluate_point
from wetclutch_core.studies.sweep.run import grid, latin_hypercube, run_sweep
from wetclutch_core.studies.sweep.store import (
    ResultFileError,
    journal_path,
    read_rows,
    write_rows,
)

T_END = 0.8
#: columns that describe where and how fast a point ran, not what it computed
RUN_COLUMNS = {"worker", "wall_time_s", "solver_time_s"}


def same_value(a, b) -> bool:
    """Bit-identical floats (NaN equal to NaN), equal otherwise."""
    if isinstance(a, float) and isinstance(b, float):
        return a.hex() == b.hex()
    return a == b


def assert_rows_identical(rows_a, rows_b):
    assert len(rows_a) == len(rows_b)
    for a, b in zip(rows_a, rows_b, strict=True):
        assert a.keys() == b.keys()
        different = {k: (a[k], b[k]) for k in a if k not in RUN_COLUMNS
                     and not same_value(a[k], b[k])}
        assert not different, f"point {a['point']}: {different}"


@pytest.fixture(scope="module")
def points():
    """8 points; R_i = 0.1 m > R_o makes half of them invalid parameter sets."""
    return grid(rpm=[888.0, 2488.0], pressure_mpa=[1.3, 1.7], R_i=[0.06, 0.1])


@pytest.fixture(scope="module")
def in_process_sweep(points):
    return run_sweep(points, workers=0, t_end=T_END, progress=False)


@pytest.fixture(scope="module")
def local_sweep(points):
    return run_sweep(points, workers=2, t_end=T_END, progress=False)


@pytest.fixture(scope="module")
def dask_cluster():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address=None)
    yield cluster
    cluster.close()


@pytest.fixture(scope="module")
def dask_sweep(points, dask_cluster):
    return run_sweep(points, scheduler=dask_cluster.scheduler_address, t_end=T_END,
                     progress=False)


# ---------------------------------------------------------------------------------------
# designs
# ---------------------------------------------------------------------------------------
def test_grid_is_the_full_factorial_with_the_last_axis_fastest():
    pts = grid(rpm=[888, 2488], k_s=[1e4, 2e4, 3e4])
    assert len(pts) == 6
    assert [p["k_s"] for p in pts[:3]] == [1e4, 2e4, 3e4]
    assert {(p["rpm"], p["k_s"]) for p in pts} == {(r, k) for r in (888.0, 2488.0)
                                                    for k in (1e4, 2e4, 3e4)}


def test_latin_hypercube_has_one_point_in_every_stratum_of_every_axis():
    n = 12
    pts = latin_hypercube(n, seed=3, rpm=(888.0, 2488.0), k_s=(1e4, 5e4))
    for name, (lo, hi) in (("rpm", (888.0, 2488.0)), ("k_s", (1e4, 5e4))):
        strata = sorted(math.floor((p[name] - lo) / (hi - lo) * n) for p in pts)
        assert strata == list(range(n))
    assert latin_hypercube(n, seed=3, rpm=(888.0, 2488.0), k_s=(1e4, 5e4)) == pts
    assert latin_hypercube(n, seed=4, rpm=(888.0, 2488.0), k_s=(1e4, 5e4)) != pts


def test_axis_spec_accepts_lists_counted_ranges_and_mixes():
    spec, problems = parse_axis_spec("pressure_mpa", "1.3:1.7:5")
    assert not problems and spec.values == (1.3, 1.4, 1.5, 1.6, 1.7)
    spec, _ = parse_axis_spec("rpm", "888, 1688:2488:3, 888")
    assert spec.values == (888.0, 1688.0, 2088.0, 2488.0)  # duplicate dropped
    spec, _ = parse_axis_spec("rpm", "888:2488")
    assert spec.span == (888.0, 2488.0) and spec.values == ()


def test_every_bad_axis_value_is_reported_before_anything_runs():
    with pytest.raises(ParameterError) as info:
        grid(rpm=[-5.0], k_s=[-1.0], n_pairs=[2.5], not_a_parameter=[1.0])
    text = str(info.value)
    assert len(info.value.problems) == 4
    for name in ("rpm", "k_s", "n_pairs", "not_a_parameter"):
        assert name in text


# ---------------------------------------------------------------------------------------
# execution
# ---------------------------------------------------------------------------------------
def test_local_processes_dask_and_in_process_give_bit_identical_rows(
        in_process_sweep, local_sweep, dask_sweep):
    assert local_sweep.backend == "local processes" and local_sweep.workers == 2
    assert dask_sweep.backend == "dask"
    assert len({r["worker"] for r in local_sweep.rows}) == 2  # both processes worked
    assert_rows_identical(in_process_sweep.rows, local_sweep.rows)
    assert_rows_identical(in_process_sweep.rows, dask_sweep.rows)


def test_sweep_metrics_equal_single_runs_of_the_same_points(params, local_sweep):
    ok = [r for r in local_sweep.rows if r["status"] == "ok"]
    assert len(ok) == 4
    for row in ok:
        # the oil temperature is not an axis: the point runs at the set's own T_oil_nominal,
        # as `wetclutch simulate` does (its rounded display value is only the row's label)
        point_params = params.replace(R_i=row["R_i"])
        scenario = paper_scenario(rpm=row["rpm"], pressure_mpa=row["pressure_mpa"],
                                  t_end=T_END, params=point_params)
        single = compute_metrics(simulate(point_params, scenario)).as_dict()
        for name in METRIC_COLUMNS:
            assert same_value(row[name], single[name]), (row["point"], name)
        # not a comparison of NaNs: the pack has been clamped (whether it has locked by
        # T_END depends on the set and the point)
        assert math.isfinite(row["peak_torque_Nm"]) and row["peak_torque_Nm"] > 100.0


def test_a_failing_point_is_recorded_and_the_others_complete(local_sweep, dask_sweep):
    for sweep in (local_sweep, dask_sweep):
        failed = [r for r in sweep.rows if r["status"] != "ok"]
        assert [r["R_i"] for r in failed] == [0.1] * 4
        assert all(r["status"] == "bad_parameters" and "R_i" in r["error"] for r in failed)
        assert all(math.isnan(r["engagement_time_s"]) for r in failed)
        assert sum(r["status"] == "ok" for r in sweep.rows) == 4


def test_a_solver_failure_is_a_row_not_an_exception(params):
    task = PointTask(0, {"rpm": 2488.0}, params, 4.0, SolverOptions(max_steps=50))
    row = evaluate_point(task)
    assert row["status"] == "solver_failed"
    assert "t =" in row["error"] and row["wall_time_s"] >= 0


class KillsItsWorker:
    """Parameters whose unpickling ends the worker process (a stand-in for a segfault)."""

    def __reduce__(self):
        return (os._exit, (3,))


def test_a_point_that_kills_its_worker_is_recorded_and_the_others_complete(params, local_rows):
    tasks = [PointTask(i, {"rpm": rpm}, params, 0.3) for i, rpm in enumerate((888.0, 2488.0))]
    tasks.insert(1, PointTask(9, {"rpm": 1688.0}, KillsItsWorker(), 0.3))
    rows = local_rows(tasks, 2)
    assert sorted(rows) == [0, 1, 9]
    assert rows[9]["status"] == "worker_lost" and "died" in rows[9]["error"]
    assert rows[0]["status"] == rows[1]["status"] == "ok"


# ---------------------------------------------------------------------------------------
# result file and --resume
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_result_file_round_trips_every_value_exactly(tmp_path, in_process_sweep, suffix):
    if suffix == ".parquet":
        pytest.importorskip("pyarrow")
    rows = [dict(r) for r in in_process_sweep.rows]
    rows[0]["error"] = 'a "quoted", multi-line\nmessage'
    path = tmp_path / f"rows{suffix}"
    write_rows(path, rows, in_process_sweep.axes)
    back, axes = read_rows(path)
    assert axes == in_process_sweep.axes
    assert_rows_identical(rows, back)


def test_resume_computes_only_the_missing_points(tmp_path):
    out = tmp_path / "sweep.csv"
    first = run_sweep(grid(rpm=[888.0, 2488.0]), workers=0, t_end=T_END, out=out,
                      progress=False)
    assert first.n_computed == 2 and not journal_path(out).exists()
    more = run_sweep(grid(rpm=[888.0, 1688.0, 2488.0]), workers=0, t_end=T_END, out=out,
                     resume=True, progress=False)
    assert (more.n_computed, more.n_skipped) == (1, 2)
    rows, _ = read_rows(out)
    assert sorted(r["rpm"] for r in rows) == [888.0, 1688.0, 2488.0]
    kept = {r["rpm"]: r for r in rows}
    # every row has the index of its point in the resumed design: none shared (issue 29.6)
    assert [r["point"] for r in rows] == [0, 1, 2]
    assert [kept[rpm]["point"] for rpm in (888.0, 1688.0, 2488.0)] == [0, 1, 2]
    for row in first.rows:  # untouched but for the index: same timing, worker and values
        assert_rows_identical([{**row, "point": None}], [{**kept[row["rpm"]], "point": None}])
        assert row["wall_time_s"] == kept[row["rpm"]]["wall_time_s"]


def test_an_interrupted_sweep_keeps_its_finished_points_and_resumes(tmp_path, monkeypatch):
    from wetclutch_core.studies.sweep import store as sweep_store

    pytest.importorskip("pyarrow")
    out = tmp_path / "sweep.parquet"
    pts = grid(rpm=[888.0, 1688.0, 2488.0])
    original_add = sweep_store.ResultStore.add
    calls = []

    def add_then_interrupt(self, row):
        original_add(self, row)
        calls.append(row["point"])
        if len(calls) == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(sweep_store.ResultStore, "add", add_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(pts, workers=0, t_end=T_END, out=out, progress=False)
    monkeypatch.undo()
    assert len(read_rows(out)[0]) == 2
    rest = run_sweep(pts, workers=0, t_end=T_END, out=out, resume=True, progress=False)
    assert (rest.n_computed, rest.n_skipped) == (1, 2)
    assert [r["point"] for r in rest.rows] == [0, 1, 2]


def test_resume_reads_the_journal_of_a_killed_run_and_skips_a_torn_line(tmp_path):
    out = tmp_path / "sweep.csv"
    pts = grid(rpm=[888.0, 2488.0])
    done = run_sweep(pts[:1], workers=0, t_end=T_END, progress=False)
    # what a kill -9 leaves: no result file, a journal with one row and half a line
    journal_path(out).write_text(json.dumps(done.rows[0]) + '\n{"point": 1, "rp')
    rest = run_sweep(pts, workers=0, t_end=T_END, out=out, resume=True, progress=False)
    assert (rest.n_computed, rest.n_skipped) == (1, 1)
    assert len(read_rows(out)[0]) == 2


def test_resume_refuses_rows_computed_with_other_settings(tmp_path):
    out = tmp_path / "sweep.csv"
    run_sweep(grid(rpm=[888.0]), workers=0, t_end=T_END, out=out, progress=False)
    with pytest.raises(ResultFileError, match="other fixed settings"):
        run_sweep(grid(rpm=[888.0]), workers=0, t_end=0.5, out=out, resume=True,
                  progress=False)
    with pytest.raises(ResultFileError, match="holds a sweep over"):
        run_sweep(grid(rpm=[888.0], k_s=[1e5]), workers=0, t_end=T_END, out=out,
                  resume=True, progress=False)


# ---------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------
def test_cli_reports_every_problem_of_a_bad_sweep_at_once(capsys, tmp_path):
    status = main(["sweep", "--rpm", "888:2488", "--pressure-mpa", "1.3:x:5",
                   "--oil-temp-c", "-300", "--set", "k_s=-1,2e4", "--set", "bogus=1",
                   "--set", "n_pairs=2:8:3", "--out", str(tmp_path / "r.xlsx"),
                   "--map", "rpm,k_r"])
    err = capsys.readouterr().err
    assert status == 2
    for fragment in ("888:2488", "needs --samples", "'x' is not a number", "oil_temp_c",
                     "k_s = -1", "unknown axis 'bogus'", "n_pairs", ".xlsx"):
        assert fragment in err, fragment
    assert not (tmp_path / "r.xlsx").exists()


def test_cli_rejects_lists_in_a_hypercube_and_resume_without_a_file(capsys):
    assert main(["sweep", "--samples", "4", "--rpm", "888,2488", "--resume"]) == 2
    err = capsys.readouterr().err
    assert "Latin hypercube takes a range" in err and "--resume needs --out" in err


def test_cli_grid_sweep_writes_results_figures_and_resumes(capsys, tmp_path):
    out = tmp_path / "grid.csv"
    args = ["sweep", "--rpm", "888,2488", "--pressure-mpa", "1.3,1.7", "--t-end", str(T_END),
            "--workers", "0", "--out", str(out), "--json"]
    assert main(args + ["--map", "rpm,pressure_mpa", "--figure7"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["computed"], summary["ok"], summary["failed"]) == (4, 4, 0)
    assert len(read_rows(out)[0]) == 4
    assert sorted(p.name for p in tmp_path.glob("*.png")) == [
        "grid_figure7.png", "grid_map_rpm_pressure_mpa.png"]
    assert main(args + ["--resume"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["computed"], summary["skipped_existing"]) == (0, 4)


def test_cli_hypercube_on_the_dask_cluster(capsys, tmp_path, dask_cluster):
    pytest.importorskip("pyarrow")
    out = tmp_path / "lhs.parquet"
    assert main(["sweep", "--samples", "3", "--seed", "1", "--rpm", "888:2488",
                 "--set", "k_s=2e5:8e5", "--t-end", str(T_END), "--out", str(out),
                 "--scheduler", dask_cluster.scheduler_address, "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["backend"] == "dask" and summary["ok"] == 3
    rows, axes = read_rows(out)
    assert axes == ["rpm", "pressure_mpa", "oil_temp_c", "k_s"]
    assert all(2e5 <= r["k_s"] <= 8e5 for r in rows)


# ---------------------------------------------------------------------------------------
# per-point journaling, limits and refusals
# ---------------------------------------------------------------------------------------
def test_local_workers_return_each_row_as_its_point_finishes(params):
    import time

    from wetclutch_core.studies.sweep.engine import LocalProcessBackend

    # one worker, 8 points: batches of 2; the first batch is a quick point, then a slow one
    # (2000 s simulated, ~1e5 steps): the quick row must not wait for the slow one
    tasks = [PointTask(i, {"rpm": 888.0 + i}, params, 2000.0 if i == 1 else 0.3)
             for i in range(8)]
    backend = LocalProcessBackend(1)
    backend.start()
    try:
        arrivals, rows = [], []
        for row in backend.run(tasks):
            arrivals.append(time.monotonic())
            rows.append(row)
    finally:
        backend.close()
    assert [r["point"] for r in rows[:2]] == [0, 1]
    assert sorted(r["point"] for r in rows) == list(range(8))
    assert arrivals[1] - arrivals[0] > 0.5 * rows[1]["wall_time_s"]


def test_workers_are_capped_at_the_usable_cpus():
    from wetclutch_core.studies.sweep.engine import usable_cpus, worker_count

    count, note = worker_count(1000, points=50)
    assert count == min(usable_cpus(), 50) and "capped" in note
    assert worker_count(None, points=1) == (1, "")
    assert worker_count(0, points=5)[0] == 0


def test_sweep_refuses_an_existing_file_and_a_resume_of_another_design(tmp_path, capsys):
    out = tmp_path / "s.csv"
    base = ["sweep", "--t-end", str(T_END), "--workers", "0", "--no-progress", "--out", str(out)]
    assert main([*base, "--rpm", "888,2488"]) == 0
    assert main([*base, "--rpm", "888,2488"]) == 2
    assert "add --resume" in capsys.readouterr().err
    assert main([*base, "--rpm", "900,1700", "--resume"]) == 2
    assert "not points of this design" in capsys.readouterr().err
    assert len(read_rows(out)[0]) == 2  # untouched
    assert main([*base, "--rpm", "900", "--force"]) == 0
    assert [r["rpm"] for r in read_rows(out)[0]] == [900.0]


def test_sweep_exits_1_when_every_point_fails(tmp_path, capsys):
    # R_i above R_o passes each value's bounds but fails the set's relations, per point
    assert main(["sweep", "--t-end", str(T_END), "--workers", "0", "--no-progress",
                 "--set", "R_i=0.2,0.3"]) == 1
    assert "every point failed" in capsys.readouterr().err


def test_sweep_refuses_out_of_envelope_values_and_huge_designs_up_front(capsys):
    assert main(["sweep", "--rpm", "888,1e9", "--dry-run"]) == 2
    assert "rpm = 1e+09" in capsys.readouterr().err
    assert main(["sweep", "--rpm", "888:2488:1000000000", "--dry-run"]) == 2
    assert "--max-points" in capsys.readouterr().err
    assert main(["sweep", "--samples", "1e3", "--rpm", "888:2488", "--dry-run"]) == 2
    assert "written in digits" in capsys.readouterr().err


def test_dry_run_with_json_prints_json(capsys):
    assert main(["sweep", "--rpm", "888,2488", "--dry-run", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["dry_run"] is True and data["points"] == 2 and "rpm" in data["axes"]
