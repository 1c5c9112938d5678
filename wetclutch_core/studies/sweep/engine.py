"""Execution of sweep points: in this process, in local worker processes, or on Dask.

One pure function, :func:`evaluate_point`, turns a :class:`PointTask` into a result row (a
flat dict).  It never raises for a bad point: a parameter set that fails validation, a
scenario out of range or a solver failure becomes a row with ``status`` and ``error``, so
one bad point never stops the others.  The three backends run that same function on the
same pickled inputs, so their metrics are bit-identical (tests/test_sweep.py pins it).

Backends (``start()`` warms the workers up, ``submit``/``wait_any`` run tasks):

- :class:`InProcessBackend`: a plain loop (``workers=0``; debugging, profiling).
- :class:`LocalProcessBackend`: worker processes of the ``spawn`` context, each with its
  own pipe; rows come back one per point as each finishes (journaled at once).  Chosen over
  a Dask ``LocalCluster`` for the default because it starts in about the time of the
  workers' imports, opens no ports and needs no extra package; ``spawn`` because the parent
  may hold threads (tqdm, Dask client) that ``fork`` would copy in an undefined state.  A
  worker that dies (segfault, OOM kill, kill from outside) is replaced and its points are
  computed again, the one it was computing first and alone; a point whose worker dies a
  second time is recorded as ``worker_lost``.
- ``dask_backend.DaskBackend``: a ``distributed.Client`` on a scheduler address (or a given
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
from dataclasses import dataclass, field
from typing import Any

from wetclutch_core.parameters import ClutchParameters
from wetclutch_core.solver import SolverOptions

# metric columns of a row: the fields of metrics.Metrics, one list for every user
from wetclutch_core.studies.sweep.metric_names import METRIC_COLUMNS

#: prefix of the axes of a point that describe its pressure profile instead of the paper's
#: (``profile.kind`` and ``profile.<parameter>``, wetclutch_core.profiles; `wetclutch optimize`)
PROFILE_PREFIX = "profile."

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
    paper scenario (display units), ``profile.*`` replace its pressure schedule by a profile
    (:func:`wetclutch_core.profiles.profile_from_axes`), every other name overrides that
    parameter of ``base``.
    An operating condition that is not an axis takes the point's nominal value
    (``omega_in_nominal``, ``p_max_nominal``, ``T_oil_nominal``).
    """

    index: int
    values: dict[str, Any]
    base: ClutchParameters
    t_end: float
    options: SolverOptions = field(default_factory=SolverOptions)
    #: operating conditions filled in from the set (not axes of the design): they run at the
    #: set's SI value itself, not at its rounded display value, as ``wetclutch simulate``
    nominal: tuple[str, ...] = ()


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
        profile_values = {k[len(PROFILE_PREFIX):]: v for k, v in task.values.items()
                          if k.startswith(PROFILE_PREFIX)}
        overrides = {k: v for k, v in task.values.items()
                     if k not in OPERATING_CONDITIONS and not k.startswith(PROFILE_PREFIX)}
        params = task.base.replace(**overrides) if overrides else task.base
        rpm, pressure_mpa, oil_temp_c = operating_point(params, task.values)
        given = {"rpm": rpm, "pressure_mpa": pressure_mpa, "oil_temp_c": oil_temp_c}
        scenario = paper_scenario(**{k: (None if k in task.nominal else v)
                                     for k, v in given.items()}, t_end=task.t_end,
                                  params=params)
        if profile_values:  # a candidate of `wetclutch optimize`: its pressure profile
            from wetclutch_core.profiles import profile_from_axes

            scenario = profile_from_axes(profile_values).scenario(
                scenario.omega_in, scenario.T_oil, task.t_end, scenario.label, scenario.meta)
        scenario.validate()
        result = simulate(params, scenario, task.options)
        metrics = compute_metrics(result)
        row.update(metrics.as_dict())
        if profile_values:
            from wetclutch_core.studies.optimize.objectives import hold_metrics

            row.update(hold_metrics(result, metrics))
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

    def map(self, fn, items: Iterable[Any]) -> list[Any]:
        """[fn(item) for item in items] (the generic map of :meth:`LocalProcessBackend.map`)."""
        return [fn(item) for item in items]

    def close(self, abort: bool = False) -> None:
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


class LocalProcessBackend:
    """``workers`` local processes (spawn), warmed up before the sweep; one row per message.

    Each worker owns a duplex pipe.  The parent sends it small batches of points (at most
    two batches in flight per worker) and the worker sends back one row per point *as it
    finishes*, so every finished point reaches the journal at once whatever the batch size.
    The parameter set, ``t_end`` and the solver options are sent once per worker (a
    *context*), not with every point.  A worker works through its points in the order they
    were sent, so when one dies the first of its unfinished points is the one it was on: a
    new worker replaces it and every unfinished point goes back to the queue, that one first
    and alone in its batch (the worker may have been killed from outside); a point whose
    worker dies a second time becomes a ``worker_lost`` row.  Workers ignore SIGINT (Ctrl-C
    reaches the whole process group): the parent alone decides, and :meth:`close` with
    ``abort=True`` ends them at once.
    """

    name = "local processes"

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ValueError(f"workers = {workers}: must be >= 1")
        self.workers = workers
        self._slots: list[_WorkerSlot] = []
        self._contexts: dict[tuple, int] = {}
        #: points whose worker died once (retried once, alone), and those to send alone
        self._suspects: set[int] = set()
        self._alone: set[int] = set()

    def _spawn(self) -> _WorkerSlot:
        import multiprocessing
        import signal

        context = multiprocessing.get_context("spawn")
        parent_end, child_end = context.Pipe(duplex=True)
        process = context.Process(target=_worker_main, args=(child_end,), daemon=True)
        # an ignored SIGINT is inherited across exec and Python then installs no
        # KeyboardInterrupt handler: a Ctrl-C never prints a worker traceback
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            process.start()
        finally:
            signal.signal(signal.SIGINT, previous)
        child_end.close()
        return _WorkerSlot(process, parent_end)

    def start(self, timeout_s: float = 120.0) -> None:
        """Spawn every worker and wait until each has run :func:`warm_up`."""
        from multiprocessing.connection import wait

        self._slots = [self._spawn() for _ in range(self.workers)]
        deadline = time.monotonic() + timeout_s
        while not all(s.ready for s in self._slots) and time.monotonic() < deadline:
            for conn in wait([s.conn for s in self._slots if not s.ready], timeout=0.5):
                slot = next(s for s in self._slots if s.conn is conn)
                try:
                    slot.conn.recv()
                    slot.ready = True
                except (EOFError, OSError):
                    raise RuntimeError("a sweep worker process died while starting") from None

    def _context_key(self, task: PointTask) -> int:
        key = (id(task.base), task.t_end, task.options)
        if key not in self._contexts:
            self._contexts[key] = len(self._contexts)
        return self._contexts[key]

    def _feed(self, slot: _WorkerSlot, queue: list[PointTask], workers: int) -> None:
        """Send ``slot`` its next batch: consecutive points of one context."""
        if not queue or not slot.ready:
            return
        size = max(1, min(MAX_BATCH, len(queue) // (4 * workers)))
        key = self._context_key(queue[0])
        batch = [queue.pop(0)]
        if batch[0].index in self._alone:  # a retried point runs alone: if it kills its
            self._alone.discard(batch[0].index)  # worker again, no other point is lost
            size = 1
        while (len(batch) < size and queue and self._context_key(queue[0]) == key
               and queue[0].index not in self._alone):
            batch.append(queue.pop(0))
        if key not in slot.contexts:
            t = batch[0]
            slot.conn.send(("context", key, t.base, t.t_end, t.options))
            slot.contexts.add(key)
        slot.conn.send(("points", key, [(t.index, t.values, t.nominal) for t in batch]))
        slot.assigned += batch
        slot.last_batch = len(batch)

    def run(self, tasks: Sequence[PointTask]):
        """Yield one row per task as each finishes (order of completion)."""
        from multiprocessing.connection import wait

        queue = list(tasks)
        while True:
            for slot in self._slots:
                # refill when half of the last batch is done: a worker never waits for work
                while slot.ready and queue and len(slot.assigned) <= max(1, slot.last_batch // 2):
                    self._feed(slot, queue, len(self._slots))
            if not queue and not any(s.assigned for s in self._slots):
                return
            waitables = [s.conn for s in self._slots] + [s.process.sentinel
                                                         for s in self._slots]
            for ready in wait(waitables, timeout=1.0):
                slot = next((s for s in self._slots
                             if s.conn is ready or s.process.sentinel == ready), None)
                if slot is None:
                    continue
                yield from self._receive(slot, queue)

    def _receive(self, slot: _WorkerSlot, queue: list[PointTask]):
        """Rows waiting on ``slot``'s pipe; a dead worker is replaced (see the class doc)."""
        try:
            while slot.conn.poll():
                message = slot.conn.recv()
                if message == "ready":
                    slot.ready = True
                    continue
                slot.assigned.pop(0)
                yield message
            if slot.process.is_alive():
                return
        except (EOFError, OSError):
            pass
        if not slot.ready:
            raise RuntimeError("a sweep worker process died while starting (exit code "
                               f"{slot.process.exitcode})")
        lost = slot.assigned
        slot.assigned = []
        slot.conn.close()
        index = self._slots.index(slot)
        self._slots[index] = self._spawn()  # warms up in the background, fed once ready
        if not lost:
            return
        first = lost[0]
        if first.index in self._suspects:  # it killed a worker twice: record it
            queue[:0] = lost[1:]
            yield lost_point_row(first, "the worker process died twice while computing "
                                        "this point (segfault, out of memory or killed)")
        else:  # perhaps killed from outside: every lost point is computed again, this one
            self._suspects.add(first.index)  # first, alone in its batch
            queue[:0] = lost
            self._alone.add(first.index)

    def map(self, fn, items: Iterable[Any]) -> list[Any]:
        """[fn(item) for item in items] on the warmed-up workers, results in input order.

        For studies that evaluate their own picklable, module-level function (e.g. the model
        discrimination's members, ``wetclutch discriminate``): two items in flight per
        worker.  A worker that dies raises RuntimeError (a study has no per-item journal).
        """
        from multiprocessing.connection import wait

        items = list(items)
        results: list[Any] = [None] * len(items)
        queue = list(range(len(items)))
        in_flight: dict[int, list[int]] = {id(s): [] for s in self._slots}
        while queue or any(in_flight.values()):
            for slot in self._slots:
                while slot.ready and queue and len(in_flight[id(slot)]) < 2:
                    i = queue.pop(0)
                    slot.conn.send(("call", fn, i, items[i]))
                    in_flight[id(slot)].append(i)
            for ready in wait([s.conn for s in self._slots], timeout=1.0):
                slot = next(s for s in self._slots if s.conn is ready)
                try:
                    message = slot.conn.recv()
                except (EOFError, OSError):
                    raise RuntimeError("a worker process died during a study map") from None
                if message == "ready":
                    slot.ready = True
                    continue
                _, i, value = message
                results[i] = value
                in_flight[id(slot)].remove(i)
        return results

    def close(self, abort: bool = False) -> None:
        """Stop the workers: ask them to exit (``abort``: terminate them at once)."""
        for slot in self._slots:
            if not abort:
                try:
                    slot.conn.send(None)
                except (OSError, ValueError):
                    pass
            else:
                slot.process.terminate()
        deadline = time.monotonic() + (0.5 if abort else 5.0)
        for slot in self._slots:
            slot.process.join(max(0.0, deadline - time.monotonic()))
            if slot.process.is_alive():
                slot.process.kill()
                slot.process.join(1.0)
            slot.conn.close()
        self._slots = []


#: points per batch sent to a worker at most (rows come back one by one regardless)
MAX_BATCH = 16


@dataclass
class _WorkerSlot:
    """A worker process, its pipe and the points sent to it but not yet returned."""

    process: Any
    conn: Any
    ready: bool = False
    assigned: list = field(default_factory=list)
    contexts: set = field(default_factory=set)
    last_batch: int = 0


def _worker_main(conn) -> None:
    """Body of a local worker: warm up, then evaluate the points sent, one row per point.
    A parent that went away (killed, or stopped by a signal) ends the worker quietly: no
    BrokenPipeError traceback from every worker."""
    try:
        _serve(conn)
    except (BrokenPipeError, ConnectionResetError, EOFError):
        return


def _serve(conn) -> None:
    warm_up()
    conn.send("ready")
    contexts: dict[int, tuple] = {}
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        if message[0] == "context":
            _, key, base, t_end, options = message
            contexts[key] = (base, t_end, options)
            continue
        if message[0] == "call":  # LocalProcessBackend.map
            _, fn, i, item = message
            conn.send(("result", i, fn(item)))
            continue
        _, key, points = message
        base, t_end, options = contexts[key]
        for index, values, nominal in points:
            conn.send(evaluate_point(PointTask(index, values, base, t_end, options, nominal)))


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask, else the machine's count)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def worker_count(requested: int | None, points: int) -> tuple[int, str]:
    """Local workers to start for ``points`` points, and a note when the request was capped.

    Default and maximum: the usable CPUs (the compiled solver keeps a core busy; more
    processes only share the cores and each costs ~150 MB), and never more than the points.
    """
    cpus = usable_cpus()
    wanted = cpus if requested is None else requested
    count = max(1, min(wanted, cpus, points))
    note = ""
    if requested is not None and requested > cpus:
        note = (f"--workers {requested}: capped at {cpus}, the CPUs this process may use "
                "(more processes would only share them)")
    return (0 if requested == 0 else count), note


def make_backend(workers: int | None = None, scheduler: Any = None, points: int | None = None):
    """The backend for ``workers`` / ``scheduler``: Dask if a scheduler is given, else local
    processes (``workers``: default and at most the usable CPUs, and at most ``points``;
    ``0`` = in this process)."""
    if scheduler is not None:
        from wetclutch_core.studies.sweep.dask_backend import DaskBackend

        return DaskBackend(scheduler)
    count, _ = worker_count(workers, points if points is not None else usable_cpus())
    if count == 0:
        return InProcessBackend()
    return LocalProcessBackend(count)
