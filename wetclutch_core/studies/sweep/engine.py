"""Execution of sweep points: in this process, in local worker processes, or on Dask.

One pure function, :func:`evaluate_point`, turns a :class:`PointTask` into a result row (a
flat dict).  It never raises for a bad point: a parameter set that fails validation, a
scenario out of range or a solver failure becomes a row with ``status`` and ``error``, so
one bad point never stops the others.  The three backends run that same function on the
same pickled inputs, so their metrics are bit-identical (tests/test_sweep.py pins it).

Backends (``start()`` warms the workers up, ``submit``/``wait_any`` run tasks):

- :class:`InProcessBackend`: a plain loop (``workers=0``; debugging, profiling).
- :class:`LocalProcessBackend`: ``concurrent.futures.ProcessPoolExecutor``, ``spawn``
  context.  Chosen over a Dask ``LocalCluster`` for the default because it starts in about
  the time of the workers' imports, opens no ports and needs no extra package; ``spawn``
  because the parent may hold threads (tqdm, Dask client) that ``fork`` would copy in an
  undefined state.  A worker that dies (segfault, OOM kill) breaks the pool: the pool is
  rebuilt and the points that were in flight are retried one at a time; the point whose run
  kills a worker while alone in flight is recorded as ``worker_lost``.
- ``sweep_dask.DaskBackend``: a ``distributed.Client`` on a scheduler address (or a given
  client).  Workers must have this package installed; start them with one thread each
  (``dask worker ADDRESS --nthreads 1 --nworkers N``): the compiled solver holds the GIL.

Warm-up: Numba loads its on-disk cache at the first call in each process (0.3-2 s).  Every
backend runs :func:`warm_up` once per worker before the first point (pool initializer,
Dask worker plugin), and each row's ``wall_time_s`` is timed around that point's own work
only, so the cache load never enters per-point timing or the sweep's compute throughput.
"""

from __future__ import annotations

import math
import os
import socket
import time
import traceback
from collections.abc import Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor
from concurrent.futures import wait as futures_wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any

from wetclutch_core.metrics import Metrics
from wetclutch_core.parameters import ClutchParameters
from wetclutch_core.solver import SolverOptions

#: metric columns of a row (the fields of metrics.Metrics, in their order)
METRIC_COLUMNS: tuple[str, ...] = tuple(Metrics.__dataclass_fields__)

#: status values of a row
STATUS_OK = "ok"
STATUS_BAD_PARAMETERS = "bad_parameters"
STATUS_BAD_SCENARIO = "bad_scenario"
STATUS_SOLVER_FAILED = "solver_failed"
STATUS_ERROR = "error"  # an unexpected exception (a bug): message and last traceback line
STATUS_WORKER_LOST = "worker_lost"  # the process computing the point died


@dataclass(frozen=True)
class PointTask:
    """Everything a worker needs for one point (pickled to it; no shared state).

    ``values`` maps axis names to values: ``rpm``, ``pressure_mpa``, ``oil_temp_c`` set the
    paper scenario (display units), every other name overrides that parameter of ``base``.
    An operating condition that is not an axis takes the point's nominal value
    (``omega_in_nominal``, ``p_max_nominal``, ``T_oil_nominal``).
    """

    index: int
    values: dict[str, Any]
    base: ClutchParameters
    t_end: float
    options: SolverOptions = field(default_factory=SolverOptions)


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def operating_point(params: ClutchParameters, values: dict[str, Any]) -> tuple[float, float,
                                                                              float]:
    """(rpm, pressure_mpa, oil_temp_c) of a point: its axes, else the set's nominal values."""
    from wetclutch_core.interface import nominal_display_values

    nominal = nominal_display_values(params)
    rpm = float(values.get("rpm", nominal["rpm"]))
    pressure_mpa = float(values.get("pressure_mpa", nominal["pressure_mpa"]))
    oil_temp_c = float(values.get("oil_temp_c", nominal["oil_temp_c"]))
    return rpm, pressure_mpa, oil_temp_c


def evaluate_point(task: PointTask) -> dict[str, Any]:
    """Simulate the paper scenario (MODEL.md 8) at one point and return its result row.

    Row: ``point``, the axis values, ``status`` (``ok`` or a failure kind), ``error``
    (message, empty when ok), the metrics of :class:`~wetclutch_core.metrics.Metrics`
    (NaN when failed or not reached), ``wall_time_s`` (this point's work in the worker),
    ``solver_time_s``, ``accepted_steps``, ``rejected_steps``, ``worker`` (host:pid).
    """
    from wetclutch_core.metrics import compute_metrics
    from wetclutch_core.parameters import ParameterError
    from wetclutch_core.scenarios import paper_scenario
    from wetclutch_core.solver import SolverError, simulate
    from wetclutch_core.studies.sweep.design import OPERATING_CONDITIONS

    wall0 = time.perf_counter()
    row: dict[str, Any] = {"point": task.index, **task.values}
    row.update(status=STATUS_OK, error="")
    row.update({name: math.nan for name in METRIC_COLUMNS})
    row.update(settled=None, solver_time_s=math.nan, accepted_steps=None, rejected_steps=None)
    try:
        overrides = {k: v for k, v in task.values.items() if k not in OPERATING_CONDITIONS}
        params = task.base.replace(**overrides) if overrides else task.base
        rpm, pressure_mpa, oil_temp_c = operating_point(params, task.values)
        scenario = paper_scenario(rpm=rpm, pressure_mpa=pressure_mpa, oil_temp_c=oil_temp_c,
                                  t_end=task.t_end)
        scenario.validate()
        result = simulate(params, scenario, task.options)
        metrics = compute_metrics(result)
        row.update(metrics.as_dict())
        row.update(solver_time_s=result.wall_time_s,
                   accepted_steps=result.counters["accepted_steps"],
                   rejected_steps=result.counters["rejected_steps"])
    except ParameterError as exc:
        row.update(status=STATUS_BAD_PARAMETERS, error="; ".join(exc.problems))
    except SolverError as exc:
        row.update(status=STATUS_SOLVER_FAILED, error=f"at t = {exc.t:.6g} s: {exc}")
    except ValueError as exc:
        row.update(status=STATUS_BAD_SCENARIO, error=str(exc))
    except Exception as exc:  # noqa: BLE001 - any bug in one point must not stop the sweep
        where = traceback.extract_tb(exc.__traceback__)[-1]
        row.update(status=STATUS_ERROR, error=f"{type(exc).__name__}: {exc} "
                   f"({os.path.basename(where.filename)}:{where.lineno})")
    row["wall_time_s"] = time.perf_counter() - wall0
    row["worker"] = _worker_name()
    return row


def lost_point_row(task: PointTask, message: str) -> dict[str, Any]:
    """The row of a point whose worker died or whose cluster task failed."""
    row: dict[str, Any] = {"point": task.index, **task.values,
                           "status": STATUS_WORKER_LOST, "error": message}
    row.update({name: math.nan for name in METRIC_COLUMNS})
    row.update(settled=None, solver_time_s=math.nan, accepted_steps=None, rejected_steps=None,
               wall_time_s=math.nan, worker="")
    return row


def warm_up() -> str:
    """Load the compiled solver in this process (a 0.3 s run); returns ``host:pid``.

    Called once per worker before its first point so that Numba's cache load (0.3-2 s)
    stays out of every point's timing.
    """
    from wetclutch_core.metrics import compute_metrics
    from wetclutch_core.parameters import load_parameters
    from wetclutch_core.scenarios import paper_scenario
    from wetclutch_core.solver import simulate

    compute_metrics(simulate(load_parameters("paper_table1"), paper_scenario(t_end=0.3)))
    return _worker_name()


def _probe(pause_s: float) -> str:
    time.sleep(pause_s)
    return _worker_name()


# ---------------------------------------------------------------------------------------
# backends
# ---------------------------------------------------------------------------------------
class InProcessBackend:
    """Run points one after the other in this process."""

    name = "in-process"

    def __init__(self) -> None:
        self.workers = 1

    def start(self) -> None:
        warm_up()

    def run(self, tasks: Iterable[PointTask]):
        for task in tasks:
            yield evaluate_point(task)

    def close(self) -> None:
        pass


def evaluate_batch(tasks: list[PointTask]) -> list[dict[str, Any]]:
    """:func:`evaluate_point` of each task, in order (one remote call for several points)."""
    return [evaluate_point(task) for task in tasks]


class FutureBackend:
    """Windowed submission of batches of points; rows are yielded as batches finish.

    At most ``window()`` batches are in flight; ``batch_size()`` points go in one batch
    (1 unless a backend's per-task overhead calls for more).  Subclasses implement
    ``_submit(batch) -> future``, ``_wait_any(futures) -> done`` and
    ``_collect(future, batch, pending)`` (yields the rows; may resubmit into ``pending``).
    """

    workers = 1

    def window(self) -> int:
        return max(4, 2 * self.workers)

    def batch_size(self, remaining: int) -> int:
        return 1

    def observe(self, row: dict[str, Any]) -> None:
        """Called with every row received (a backend may adapt its batch size)."""

    def run(self, tasks: Sequence[PointTask]):
        pending: dict[Any, list[PointTask]] = {}
        self.retry: list[PointTask] = []  # points to run again, one at a time (see _collect)
        queue = list(tasks)
        position = 0
        while True:
            while len(pending) < self.window():
                if self.retry:
                    batch = [self.retry.pop(0)]
                elif position < len(queue):
                    size = self.batch_size(len(queue) - position)
                    batch = queue[position:position + size]
                    position += size
                else:
                    break
                pending[self._submit(batch)] = batch
            if not pending:
                return
            for future in self._wait_any(list(pending)):
                batch = pending.pop(future, None)
                if batch is None:  # its pool was replaced while collecting an earlier one
                    continue
                for row in self._collect(future, batch, pending):
                    self.observe(row)
                    yield row


class LocalProcessBackend(FutureBackend):
    """``workers`` local processes (ProcessPoolExecutor, spawn), warmed up before the sweep."""

    name = "local processes"

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ValueError(f"workers = {workers}: must be >= 1")
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None
        self._isolating = False

    def _new_pool(self) -> ProcessPoolExecutor:
        import multiprocessing

        return ProcessPoolExecutor(max_workers=self.workers,
                                   mp_context=multiprocessing.get_context("spawn"),
                                   initializer=warm_up)

    def start(self, timeout_s: float = 120.0) -> None:
        """Spawn every worker and wait until each has run :func:`warm_up`.

        Probes are submitted until ``workers`` distinct processes have answered (a worker
        answers only after its initializer, i.e. its warm-up, has finished).
        """
        self._pool = self._new_pool()
        seen: set[str] = set()
        deadline = time.monotonic() + timeout_s
        while len(seen) < self.workers and time.monotonic() < deadline:
            probes = [self._pool.submit(_probe, 0.02) for _ in range(self.workers)]
            seen.update(f.result() for f in probes)

    def _submit(self, batch: list[PointTask]):
        assert self._pool is not None, "start() first"
        return self._pool.submit(evaluate_batch, batch)

    def _wait_any(self, futures):
        done, _ = futures_wait(futures, return_when=FIRST_COMPLETED)
        return done

    def window(self) -> int:
        # while points suspected of killing a worker are retried, one point in flight at a
        # time: a death then names its point, and no other point is lost with it
        if self.retry or self._isolating:
            return 1
        return super().window()

    def batch_size(self, remaining: int) -> int:
        # about four batches per worker: few enough messages that the parent stays idle
        # (it shares the cores with the workers), enough to balance the load at the end
        return max(1, remaining // (4 * self.workers))

    def _collect(self, future, batch: list[PointTask], pending: dict):
        try:
            rows = future.result()
        except BrokenProcessPool:
            rows = None
        if rows is not None:
            self._isolating = bool(self.retry)
            yield from rows
            return
        # a worker died: every future of this pool fails with it; rebuild the pool.  A point
        # that was alone in flight is the culprit; otherwise all become suspects, retried
        # one at a time.
        lost = batch + [t for b in pending.values() for t in b]
        pending.clear()
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._pool = self._new_pool()
        if self._isolating and len(lost) == 1:
            self._isolating = bool(self.retry)
            yield lost_point_row(lost[0], "the worker process died while computing this "
                                          "point (segfault, out of memory or killed)")
            return
        self._isolating = True
        self.retry[:0] = lost

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def make_backend(workers: int | None = None, scheduler: Any = None):
    """The backend for ``workers`` / ``scheduler``: Dask if a scheduler is given, else local
    processes (``workers`` default: the machine's cores; ``0`` = in this process)."""
    if scheduler is not None:
        from wetclutch_core.studies.sweep.dask_backend import DaskBackend

        return DaskBackend(scheduler)
    if workers is None:
        workers = os.cpu_count() or 1
    if workers == 0:
        return InProcessBackend()
    return LocalProcessBackend(workers)
