"""Operating-condition and parameter sweeps: the Python API (the command: commands/sweep.py).

Every point is the paper's scenario (MODEL.md 8, ``scenarios.paper_scenario``) at that
point's operating conditions, with the parameter set (``--params``, default set) and the
point's parameter values; its metrics (MODEL.md 7-8, ``metrics.compute_metrics``) make one
row of the result file.

Python API::

    from wetclutch_core.studies.sweep.run import grid, latin_hypercube, run_sweep
    points = grid(rpm=[888, 1688, 2488], pressure_mpa=[1.3, 1.5, 1.7], k_s=[1e4, 2e4])
    result = run_sweep(points, workers=2, out="sweep.parquet")       # local processes
    result = run_sweep(points, scheduler="tcp://10.0.0.5:8786")       # a Dask cluster
    result.rows          # list of dicts, one per point (see studies/sweep/store.py for the columns)

Execution, failure handling and warm-up: :mod:`~wetclutch_core.studies.sweep.engine` (and
:mod:`~wetclutch_core.studies.sweep.dask_backend`); the result file, its journal and
``resume``: :mod:`~wetclutch_core.studies.sweep.store`; figures:
:mod:`~wetclutch_core.studies.sweep.plots`; the ``wetclutch sweep`` command and its flags:
:mod:`wetclutch_core.commands.sweep`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from wetclutch_core.studies.sweep.design import (
    OPERATING_CONDITIONS,
    check_points,
    clean_float,
    grid,
    latin_hypercube,
    point_key,
)

__all__ = ["SweepResult", "SweepInterrupted", "grid", "latin_hypercube", "run_sweep"]


@dataclass
class SweepResult:
    """Rows of a sweep (kept ones from ``resume`` included) and how the run went.

    ``compute_time_s`` runs from the first point submitted to the last row received, after
    every worker has warmed up (``startup_time_s``); the throughput is over it.
    """

    rows: list[dict]
    axes: list[str]
    points: list[dict]
    n_computed: int
    n_skipped: int
    startup_time_s: float
    compute_time_s: float
    backend: str
    workers: int
    config_id: str
    out: Path | None = None
    by_key: dict = field(default_factory=dict, repr=False)
    #: why the result file could not be written (full disk ...), None when it was; the rows
    #: are still here and in the journal, which --resume completes from
    write_error: str | None = None

    @property
    def n_failed(self) -> int:
        return sum(r["status"] != "ok" for r in self.rows)

    @property
    def throughput_points_per_s(self) -> float:
        if self.n_computed == 0 or self.compute_time_s <= 0:
            return math.nan
        return self.n_computed / self.compute_time_s

    def failures(self) -> list[dict]:
        return [r for r in self.rows if r["status"] != "ok"]

    def design_rows(self) -> list[dict | None]:
        """The row of each point of the design, in design order (None if not computed)."""
        return [self.by_key.get(point_key(p, self.axes)) for p in self.points]


def config_id(params, t_end: float, options) -> str:
    """Fingerprint of everything fixed in a sweep: parameters, t_end, solver options,
    metric definitions and the model's compiled sources.  Rows with another fingerprint are
    never mixed in by ``--resume``."""
    from wetclutch_core._jit import kernel_sources_hash
    from wetclutch_core.metrics import MetricDefinitions

    fixed = {"parameters": params.to_dict(), "t_end_s": float(t_end),
             "kernels": kernel_sources_hash(),  # rows of another model version never mix
             "solver": dataclasses.asdict(options),
             "metrics": dataclasses.asdict(MetricDefinitions())}
    text = json.dumps(fixed, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def complete_points(points: Sequence[Mapping[str, Any]], params) -> tuple[list[dict], list[str]]:
    """Points with every operating condition (the set's nominal where not given), and axes.

    Axes order: rpm, pressure_mpa, oil_temp_c, then the parameters in the design's order.
    """
    from wetclutch_core.interface import nominal_display_values

    axes = check_points(points)
    shown = nominal_display_values(params)
    nominal = {name: shown[name] for name in OPERATING_CONDITIONS}
    order = list(OPERATING_CONDITIONS) + [a for a in axes if a not in OPERATING_CONDITIONS]
    full = []
    for p in points:
        merged = {name: clean_float(value) for name, value in nominal.items()}
        merged.update({k: (float(v) if k in OPERATING_CONDITIONS else v) for k, v in p.items()})
        full.append({name: merged[name] for name in order})
    return full, order


def run_sweep(points: Sequence[Mapping[str, Any]], workers: int | None = None,
              scheduler: Any = None, out: str | Path | None = None, resume: bool = False,
              progress: bool = True, *, params=None, t_end: float = 4.0, options=None,
              retry_failed: bool = False, checkpoint_s: float = 10.0,
              params_name: str | None = None) -> SweepResult:
    """Compute every point of ``points`` (dicts axis -> value) and return the rows.

    ``workers``: local processes (default the cores, 0 = in this process);
    ``scheduler``: a dask.distributed address or Client (then ``workers`` is ignored);
    ``out``: ``.csv`` / ``.parquet`` file written as points finish (see ``sweep.store``);
    ``resume``: keep the rows already in ``out`` and compute only the missing points
    (``retry_failed`` also recomputes the failed ones); ``params``: the parameter set
    (default: ``load_parameters()``); ``t_end`` [s] and ``options`` (SolverOptions) apply
    to every point; ``params_name``: the set's name recorded in every row's
    ``parameter_set`` (default: the default set's name when ``params`` is None, else empty).
    A point that fails is a row with its ``status`` and ``error``.
    Ctrl-C saves every finished row and re-raises KeyboardInterrupt.
    """
    from wetclutch_core.parameters import load_parameters
    from wetclutch_core.solver import SolverOptions
    from wetclutch_core.studies.sweep.engine import PointTask, make_backend
    from wetclutch_core.studies.sweep.store import JournalWriteError, ResultStore, journal_path

    base = params if params is not None else load_parameters()
    if params_name is None:
        from wetclutch_core.parameters import default_parameter_set_name

        params_name = default_parameter_set_name() if params is None else ""
    options = options or SolverOptions()
    options.validate()
    if not (math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end = {t_end!r} s: must be finite and > 0")
    full, axes = complete_points(points, base)
    cid = config_id(base, t_end, options)
    store = ResultStore(out, axes, cid, resume=resume, retry_failed=retry_failed,
                        checkpoint_s=checkpoint_s,
                        design_keys={point_key(p, axes) for p in full})
    index_of: dict[tuple, int] = {}
    for index, point in enumerate(full):
        index_of.setdefault(point_key(point, axes), index)
    store.renumber(index_of)  # kept rows take this design's indices: one row per point
    done = store.done_keys
    todo, queued = [], set()
    for index, point in enumerate(full):
        key = point_key(point, axes)
        if key in done or key in queued:
            continue
        queued.add(key)
        nominal = tuple(n for n in OPERATING_CONDITIONS if n not in points[index])
        todo.append(PointTask(index, point, base, float(t_end), options, nominal))
    n_skipped = len(full) - len(todo)
    try:
        backend = make_backend(workers, scheduler, points=len(todo)) if todo else None
    except BaseException:
        store.abandon()
        raise
    startup = compute = 0.0
    bar = None
    write_error = None
    interrupted = False
    journal_failed: JournalWriteError | None = None
    # SIGTERM / SIGHUP stop the sweep as Ctrl-C does, until the final write below is done
    stop_signals = contextlib.ExitStack()
    try:
        stop_signals.enter_context(_signals_as_interrupt())
        if backend is not None:
            t0 = time.perf_counter()
            backend.start()
            t1 = time.perf_counter()
            startup = t1 - t0
            bar = _progress_bar(len(todo), progress, backend)
            n_failed = 0
            for row in backend.run(todo):
                row.update(t_end_s=float(t_end), config_id=cid, parameter_set=params_name)
                store.add(row)
                n_failed += row["status"] != "ok"
                if bar is not None:
                    bar.update(1)
                    if n_failed:
                        bar.set_postfix(failed=n_failed, refresh=False)
            compute = time.perf_counter() - t1
    except KeyboardInterrupt as exc:
        interrupted = exc
    except JournalWriteError as exc:  # a full disk: stop as on Ctrl-C, say how to resume
        journal_failed = exc
    finally:  # also on Ctrl-C or an error: every finished row reaches the result file
        with _sigint_ignored():  # a second Ctrl-C must not cut the final write short
            if bar is not None:
                bar.close()
            if backend is not None:
                backend.close(abort=sys.exc_info()[0] is not None or bool(interrupted)
                              or journal_failed is not None)
            try:
                store.close()
            except OSError as exc:  # the rows are kept (here and in the journal)
                kept = store.journaled
                write_error = (f"cannot write {str(out)!r}: {exc.strerror or exc}; "
                               f"{kept} finished row(s) are in the journal "
                               f"{str(journal_path(out))!r}: free some space and run the "
                               "same command with --resume")
        stop_signals.close()
    rows = store.rows()
    if journal_failed is not None:
        where = (f"they are in {str(out)!r}" if write_error is None else
                 f"{journal_failed.journaled} of them are in the journal "
                 f"{str(journal_failed.path)!r}")
        write_error = (f"cannot write the journal {str(journal_failed.path)!r}: "
                       f"{journal_failed.strerror}; the sweep stopped after {len(rows)} of "
                       f"{len(full)} point(s) ({where}): free some space and run the same "
                       f"command with --resume to compute the rest"
                       + (f" (and: {write_error})" if write_error else ""))
    if interrupted:
        raise SweepInterrupted(len(rows), len(full), out,
                               getattr(interrupted, "signal_name", None),
                               getattr(interrupted, "signum", 2))
    return SweepResult(rows=rows, axes=axes, points=full, n_computed=len(todo),
                       n_skipped=n_skipped, startup_time_s=startup, compute_time_s=compute,
                       backend=backend.name if backend else "none",
                       workers=backend.workers if backend else 0, config_id=cid,
                       out=Path(out) if out is not None else None,
                       by_key={point_key(r, axes): r for r in rows}, write_error=write_error)


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM / SIGHUP: ``signal_name``) during a sweep, after every finished
    row was saved: ``kept`` of ``total``."""

    def __init__(self, kept: int, total: int, out, signal_name: str | None = None,
                 signum: int = 2) -> None:
        super().__init__(f"{kept} of {total} point(s) kept")
        self.kept, self.total, self.out = kept, total, out
        self.signal_name, self.signum = signal_name, signum


class StopSignal(KeyboardInterrupt):
    """SIGTERM or SIGHUP during a sweep: handled as Ctrl-C (final write, lock released, a
    message), then the process exits with 128 + ``signum``."""

    def __init__(self, signum: int) -> None:
        import signal

        super().__init__(signal.Signals(signum).name)
        self.signum, self.signal_name = signum, signal.Signals(signum).name


#: the signals a sweep turns into an orderly stop (SIGINT is Python's KeyboardInterrupt)
STOP_SIGNALS = ("SIGTERM", "SIGHUP")


@contextlib.contextmanager
def _signals_as_interrupt():
    """SIGTERM and SIGHUP raise :class:`StopSignal` inside the block, so that they save the
    finished rows and release the lock as Ctrl-C does (main thread only)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum, _frame):
        raise StopSignal(signum)

    previous = {}
    for name in STOP_SIGNALS:
        number = getattr(signal, name, None)
        if number is not None and signal.getsignal(number) is not signal.SIG_IGN:
            previous[number] = signal.signal(number, stop)
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT, SIGTERM and SIGHUP ignored inside the block (main thread only; elsewhere a
    no-op): a second signal must not cut the final write short."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    numbers = [signal.SIGINT] + [getattr(signal, n) for n in STOP_SIGNALS if hasattr(signal, n)]
    previous = {n: signal.signal(n, signal.SIG_IGN) for n in numbers}
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


def _progress_bar(total: int, enabled: bool, backend):
    if not enabled:
        return None
    from wetclutch_core.progress import progress_bar

    return progress_bar(total, f"sweep ({backend.name}, {backend.workers} worker"
                        f"{'s' if backend.workers != 1 else ''})", "pt", file=sys.stderr,
                        dynamic_ncols=True)
