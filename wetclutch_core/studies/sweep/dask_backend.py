"""The Dask backend of the sweep engine (imported only when ``--scheduler`` is given).

Points travel in batches (one task runs :func:`~wetclutch_core.studies.sweep.engine.evaluate_batch`
on several points): the batch size adapts to about 0.2 s of work per task, because each task
costs the scheduler a few milliseconds and a point of the paper scenario only ~10-70 ms.
At most ``2 x threads`` tasks are in flight, so a sweep of millions of points holds little
memory on the client and on the scheduler, and Ctrl-C stops it quickly.
Workers must have ``wetclutch`` installed (same version: the client checks), and should run
one thread each (``dask worker ADDRESS --nthreads 1 --nworkers N``): the compiled solver
holds the GIL, so extra threads per worker add nothing.
"""

from __future__ import annotations

import os
import time
import warnings
from typing import Any

from distributed import Client, wait
from distributed.diagnostics.plugin import WorkerPlugin

from wetclutch_core.studies.sweep.engine import (
    FutureBackend,
    PointTask,
    evaluate_batch,
    lost_point_row,
    warm_up,
)


class WarmUpPlugin(WorkerPlugin):
    """Run :func:`~wetclutch_core.studies.sweep.engine.warm_up` on every worker (late joiners
    too)."""

    name = "wetclutch-warm-up"

    def setup(self, worker) -> None:
        warm_up()


def _package_version() -> str:
    from wetclutch_core import __version__

    return __version__


#: seconds the workers' warm-up and the version check may take in :meth:`DaskBackend.start`
START_WARM_UP_S = 60.0


class DaskBackend(FutureBackend):
    """Points as tasks on a dask.distributed cluster (a scheduler address or a Client)."""

    name = "dask"
    target_task_s = 0.2
    max_batch = 64

    def __init__(self, scheduler: Any, connect_timeout_s: float = 30.0) -> None:
        self._scheduler = scheduler
        self._timeout = connect_timeout_s
        self._client: Client | None = None
        self._own_client = False
        self._threads_read_at = 0.0
        self.workers = 1
        self.address = str(scheduler)
        self._mean_point_s: float | None = None

    def start(self) -> None:
        """Connect, wait for a worker, warm every worker up and check its package version.

        The whole start-up runs under a deadline (``connect_timeout_s`` for the connection,
        as much again for the first worker, and the warm-up's own minute): a scheduler that
        accepts the connection but never answers raises TimeoutError instead of hanging."""
        import threading

        outcome: dict[str, BaseException] = {}

        def body() -> None:
            try:
                self._start()
            except BaseException as exc:  # noqa: BLE001 - re-raised in the caller's thread
                outcome["error"] = exc

        worker = threading.Thread(target=body, name="wetclutch-dask-start", daemon=True)
        worker.start()
        worker.join(2 * self._timeout + START_WARM_UP_S)
        if worker.is_alive():
            raise TimeoutError(f"the Dask scheduler at {self.address!r} did not answer within "
                               f"{2 * self._timeout + START_WARM_UP_S:g} s (connected, but no "
                               "reply: is it a Dask scheduler, and is it overloaded?)")
        if "error" in outcome:
            raise outcome["error"]

    def _start(self) -> None:
        if isinstance(self._scheduler, Client):
            self._client = self._scheduler
        else:
            self._client = Client(self._scheduler, timeout=self._timeout)
            self._own_client = True
        self._client.wait_for_workers(1, timeout=self._timeout)
        self._client.register_plugin(WarmUpPlugin(), name=WarmUpPlugin.name)
        versions = self._client.run(_package_version)
        mine = _package_version()
        other = {w: v for w, v in versions.items() if v != mine}
        if other:
            warnings.warn(f"dask workers run other wetclutch versions than this client "
                          f"({mine}): {other}; results may differ", stacklevel=2)
        self.address = self._client.scheduler.address
        self._read_threads()

    def _read_threads(self) -> None:
        self.workers = max(1, sum(self._client.nthreads().values()))
        self._threads_read_at = time.monotonic()

    def window(self) -> int:
        if time.monotonic() - self._threads_read_at > 5.0:  # the cluster may scale
            self._read_threads()
        return max(4, 2 * self.workers)

    def batch_size(self, remaining: int) -> int:
        """Points per task: about ``target_task_s`` of work (a task costs the scheduler a few
        ms), never so many that a worker would sit idle while others hold 4 tasks."""
        if self._mean_point_s is None:
            return 1
        wanted = max(1, round(self.target_task_s / max(self._mean_point_s, 1e-4)))
        fair = max(1, remaining // (4 * self.workers))
        return min(wanted, fair, self.max_batch)

    def observe(self, row: dict[str, Any]) -> None:
        seconds = row.get("wall_time_s")
        if seconds is None or not seconds == seconds:  # NaN: a lost point
            return
        m = self._mean_point_s
        self._mean_point_s = seconds if m is None else 0.8 * m + 0.2 * seconds

    def _submit(self, batch: list[PointTask]):
        return self._client.submit(evaluate_batch, batch, pure=False,
                                   key=f"wetclutch-points-{batch[0].index}-"
                                       f"{os.urandom(4).hex()}")

    def _wait_any(self, futures):
        done, _ = wait(futures, return_when="FIRST_COMPLETED")
        return done

    def _collect(self, future, batch: list[PointTask], pending: dict):
        try:
            rows = future.result()
        except Exception as exc:  # noqa: BLE001 - KilledWorker, CancelledError, comm errors
            rows = [lost_point_row(task, f"cluster: {type(exc).__name__}: {exc}")
                    for task in batch]
        future.release()
        yield from rows

    def close(self, abort: bool = False) -> None:
        if self._client is not None and self._own_client:
            self._client.close()
        self._client = None
