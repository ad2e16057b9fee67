"""Where the tasks of a sweep run: in this process, in a pool of worker processes, or on a Dask cluster.

An engine runs ``fn(task)`` for every task of a list and yields ``(index, value)`` pairs as tasks finish
(any order); the caller puts them back in order, so the result of a sweep never depends on the engine, the
number of workers or the order in which chunks complete. ``fn`` and the tasks must pickle (cases, materials
and datasets do). Engines are context managers: workers are started on entry (or on first use) and stopped
on exit, also on an error or an interrupt, when tasks not yet started are cancelled. Entering an engine
that is already open (``with engine: solve_many(..., engine=engine)``) reuses its workers; the outermost
exit stops them.

* :class:`SerialEngine` (``"serial"``): a plain loop here; no start-up, nothing pickled.
* :class:`ProcessEngine` (``"process"``): :class:`concurrent.futures.ProcessPoolExecutor` with the
  ``forkserver`` start method where the platform has it, else ``spawn`` (never ``fork``: a forked child of a
  threaded parent can deadlock). Each worker ignores SIGINT (Ctrl-C is the parent's to handle: it cancels
  what has not started and keeps what has finished) and runs BLAS single-threaded (its own process, so this
  is not the caller's state; several workers on few cores must not oversubscribe them).
* :class:`~ngflow.sweep.dask_engine.DaskEngine` (``"dask"``): a Dask distributed client, to a scheduler at an
  address or on a :class:`dask.distributed.LocalCluster`; in its own module, imported only when asked for,
  so that nothing else imports dask.

A worker's first task pays its start-up (interpreter, imports, loading the compiled kernels): a few tenths
of a second, measured by ``benchmarks/sweep.py``. Tasks are therefore chunks of many solves
(:func:`chunk_size`), and ``engine="auto"`` (:func:`choose_engine`) starts a pool only for a batch whose
solves take long enough to pay for it.
"""

from __future__ import annotations

import contextlib
import math

from ..errors import InputError, check_choice, check_int
from ._workers import default_workers, main_module_hidden, sigint_held_for_children

__all__ = ["ENGINES", "SerialEngine", "ProcessEngine", "get_engine", "choose_engine", "default_workers",
           "chunk_size", "chunk_bounds", "sigint_held_for_children", "MIN_TASK_SECONDS", "TARGET_TASK_SECONDS",
           "POOL_START_SECONDS", "estimated_solve_seconds", "estimated_return_seconds"]

#: Engine names accepted by :func:`get_engine` (and ``--engine``).
ENGINES = ("serial", "process", "dask")
#: No task shorter than this, by the cost estimate: Dask spends ~2 ms per task, a process pool ~0.1-0.5 ms.
MIN_TASK_SECONDS = 0.05
#: Tasks about this long when there are enough cases (a few per worker otherwise, for load balance).
TARGET_TASK_SECONDS = 0.25
#: Tasks per worker aimed at when a sweep is too small for :data:`TARGET_TASK_SECONDS` tasks.
TASKS_PER_WORKER = 4
#: A process pool's start-up, from its creation to its workers' first results (the fork server, each worker's
#: interpreter and imports, its first solve): 0.17-0.22 s measured by ``benchmarks/sweep.py`` (item 5) on the
#: 2-core reference machine; a batch of 300-3,000 cases took 0.07-0.34 s longer on a new pool
#: than on a warm one.
POOL_START_SECONDS = 0.2


def estimated_solve_seconds(points: int) -> float:
    """A low estimate of one driven steady solve at ``points`` nodes with its own mesh (distinct yield points
    defeat the mesh cache): 0.08 ms + 0.075 us per node. Low on purpose, so that tasks are at least as long
    as aimed at and a pool comes late rather than early; measured CPU time per distinct annular case on the
    2-core reference machine (session 7): 0.235-0.26 ms at 2000 nodes, 0.131-0.133 ms at 400, 0.092-0.094
    ms at 100 (session 6: 0.27-0.28, 0.146 and 0.10 ms; session 5: 0.35-0.45, 0.25 and 0.19 ms; before the
    drive iteration and the meshes were compiled 1.7, 1.27 and 0.94 ms). Chunk sizes and the choice of
    ``engine="auto"`` depend on it, never results."""
    return 8e-5 + 7.5e-8 * points


def estimated_return_seconds(points: int, shared: bool = False) -> float:
    """What taking back one full result of ``points`` nodes from a pool's worker costs this batch (its
    eight profiles, 64 bytes a node), measured on a warm 2-worker pool of the 2-core reference machine as the
    time a case took longer with results than with records (``as_dataset=True``, a few hundred bytes:
    nothing to count).

    * ``shared`` (through ``/dev/shm``, :mod:`~ngflow.sweep._shared_memory`): 10 us + 0.03 us per node;
      measured 55-79 us at 2000 nodes (the worker writing into its file, this process copying out of it
      into memory of its own), 9-13 us at 400, 13-17 us at 100 (session 8).
    * pickled through the pool's pipe: 30 us + 0.1 us per node; measured 222-235 us at 2000 nodes, more
      than half a solve; 63-70 us at 400; 42 us at 100.
    """
    return 1e-5 + 3e-8 * points if shared else 3e-5 + 1e-7 * points


def chunk_size(n: int, workers: int, seconds_per_case: float) -> int:
    """Cases per task: at least :data:`MIN_TASK_SECONDS` of work each; about :data:`TARGET_TASK_SECONDS`
    when there are enough cases, fewer (down to the minimum) so that each worker gets
    :data:`TASKS_PER_WORKER` tasks.

    ``max(ceil(0.05 / c), min(ceil(0.25 / c), ceil(n / (4 workers))))``, with ``c`` the estimated seconds per
    case, capped at ``n``.
    """
    n = check_int("number of cases", n, low=0)
    workers = check_int("workers", workers, low=1)
    if n == 0:
        return 1
    c = max(float(seconds_per_case), 1e-9)
    floor = math.ceil(MIN_TASK_SECONDS / c)
    target = math.ceil(TARGET_TASK_SECONDS / c)
    balanced = math.ceil(n / (TASKS_PER_WORKER * workers))
    return max(1, min(n, max(floor, min(target, balanced))))


def chunk_bounds(rows, size: int) -> list[tuple[int, int]]:
    """Split the sorted row indices ``rows`` into runs of consecutive rows of at most ``size``: a list of
    half-open ``(start, stop)`` ranges (a resumed sweep's remaining rows may have gaps)."""
    size = check_int("chunk_size", size, low=1)
    out = []
    rows = list(rows)
    i = 0
    while i < len(rows):
        start = rows[i]
        j = i
        while j + 1 < len(rows) and rows[j + 1] == rows[j] + 1 and j + 1 - i < size:
            j += 1
        out.append((start, rows[j] + 1))
        i = j + 1
    return out


class SerialEngine:
    """Run the tasks one after the other in this process."""

    name = "serial"
    workers = 1

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def map_unordered(self, fn, tasks):
        for i, task in enumerate(tasks):
            yield i, fn(task)


def _worker_init() -> None:
    """Initializer of a pool worker (a process of ours): Ctrl-C is the parent's, BLAS runs single-threaded."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except Exception:   # pragma: no cover - threadpoolctl is a dependency; a missing BLAS is not an error
        pass


class ProcessEngine:
    """A pool of ``workers`` worker processes (:class:`concurrent.futures.ProcessPoolExecutor`).

    Parameters
    ----------
    workers : int, optional
        Worker processes (>= 1; default :func:`default_workers`).
    start_method : {"forkserver", "spawn"}, optional
        Default ``"forkserver"`` where available, else ``"spawn"``.
    hide_main : bool
        Start the workers without importing the caller's ``__main__`` (:func:`main_module_hidden`): an
        unguarded script is then not run again in each worker. For tasks of ngflow's own classes only (the
        choice of ``engine="auto"``); the default imports it, as :mod:`multiprocessing` does.
    shared_memory : bool
        Full results of :func:`~ngflow.sweep.solve_many` come back through files of ``/dev/shm`` (Linux;
        :mod:`ngflow.sweep._shared_memory`) instead of pickled through the pool's pipe: the same numbers,
        at a fraction of the caller's cost. False sends them pickled (as any platform without it does).
    """

    name = "process"

    def __init__(self, workers: int | None = None, start_method: str | None = None, hide_main: bool = False,
                 shared_memory: bool = True):
        import multiprocessing

        self.workers = default_workers() if workers is None else check_int("workers", workers, low=1)
        methods = multiprocessing.get_all_start_methods()
        if start_method is None:
            start_method = "forkserver" if "forkserver" in methods else "spawn"
        check_choice("start_method", start_method, tuple(m for m in ("forkserver", "spawn") if m in methods))
        self.start_method = start_method
        self.hide_main = bool(hide_main)
        self.shared_memory = bool(shared_memory)
        self._pool = None
        self._depth = 0

    def __enter__(self):
        import concurrent.futures
        import multiprocessing

        if self._pool is None:
            self._pool = concurrent.futures.ProcessPoolExecutor(
                max_workers=self.workers, mp_context=multiprocessing.get_context(self.start_method),
                initializer=_worker_init)
        self._depth += 1
        return self

    def __exit__(self, exc_type, exc, tb):
        # re-entrant: a pool the caller holds open (``with engine: solve_many(..., engine=engine)``) is
        # closed only by the outermost exit
        self._depth -= 1
        if self._depth > 0:
            return False
        self._depth = 0
        pool, self._pool = self._pool, None
        if pool is not None:
            # on an error or Ctrl-C: tasks not started are dropped; running ones (one chunk per worker,
            # a fraction of a second) finish, so no worker is killed mid-write
            pool.shutdown(wait=True, cancel_futures=exc_type is not None)
        return False

    def map_unordered(self, fn, tasks):
        import concurrent.futures

        if self._pool is None:
            raise RuntimeError("ProcessEngine.map_unordered must be called inside 'with engine:'")
        # the first submits start the workers (and the fork server)
        with sigint_held_for_children(), main_module_hidden() if self.hide_main else contextlib.nullcontext():
            futures = {self._pool.submit(fn, task): i for i, task in enumerate(tasks)}
        try:
            for fut in concurrent.futures.as_completed(futures):
                yield futures[fut], fut.result()
        finally:
            for fut in futures:
                fut.cancel()


def get_engine(engine="serial", workers: int | None = None, scheduler=None, processes: bool = True):
    """An engine from its name (``"serial"``, ``"process"``, ``"dask"``) or an engine object (returned as is).

    ``workers`` is the pool's or the local Dask cluster's worker count; ``scheduler`` a Dask scheduler
    address or :class:`dask.distributed.Client` (implies ``"dask"``; without one a local cluster of
    ``workers`` workers is started, ``processes`` saying whether they are processes or threads).
    """
    if engine is None:
        engine = "dask" if scheduler is not None else "serial"
    if not isinstance(engine, str):
        if not hasattr(engine, "map_unordered"):
            raise InputError(f"engine must be one of {', '.join(map(repr, ENGINES))} or an engine object, "
                             f"got {engine!r}")
        return engine
    check_choice("engine", engine, ENGINES)
    if scheduler is not None and engine != "dask":
        raise InputError(f"scheduler is for the 'dask' engine, not {engine!r}")
    if engine == "serial":
        if workers not in (None, 1):
            raise InputError(f"workers must be 1 (or not given) for the 'serial' engine, got {workers!r}")
        return SerialEngine()
    if engine == "process":
        return ProcessEngine(workers)
    from .dask_engine import DaskEngine

    return DaskEngine(scheduler=scheduler, workers=workers, processes=processes)


def choose_engine(engine="auto", workers: int | None = None, scheduler=None, *, cases: int, points: int,
                  results: bool = False, needs_main: bool = False):
    """The engine for ``cases`` solves at ``points`` nodes: :func:`get_engine` of ``engine``, or for ``"auto"``

    * Dask, when a ``scheduler`` is given;
    * else a :class:`ProcessEngine` of ``workers`` processes (default: the CPUs available) when the time its
      workers save pays for the pool's start-up,
      ``cases * (c * (1 - 1/p) - r) > POOL_START_SECONDS``, with ``c = estimated_solve_seconds(points)``,
      ``p = min(workers, CPUs)`` the solves that can run at once and ``r`` what this process spends taking
      back one result: ``estimated_return_seconds(points, shared)`` for full ``results`` (``shared`` where
      this machine has ``/dev/shm``), 0 for records;
    * else a :class:`SerialEngine`; always in a process that :mod:`multiprocessing` started (a worker of a
      pool or of a Dask cluster: its cores are spoken for, and a daemonic one may not start processes), and
      when the tasks ``needs_main`` (hold objects of classes defined in the caller's ``__main__``).

    The pool it starts does not import the caller's ``__main__`` (``hide_main``): a script that calls
    solve_many without an ``if __name__ == "__main__":`` guard is not run again in its workers.

    On 2 CPUs at 2000 nodes that is a pool from 1,740 cases when the workers return records
    (``as_dataset=True``, and sweeps) and from 4,445 for full results through shared memory (never when
    they are pickled: taking one back then costs more than the second worker saves); at 400 nodes from
    3,637 cases of records and 6,061 of shared results (at 100 nodes from 53,334 and 6,505).
    ``c`` is a low estimate, so the pool comes late rather than early. Only where the solves run depends on
    this, never their results.
    """
    if isinstance(engine, str) and engine not in ("auto", *ENGINES):
        raise InputError(f"engine must be one of {', '.join(map(repr, ('auto', *ENGINES)))} or an engine object, "
                         f"got {engine!r}")
    if not (isinstance(engine, str) and engine == "auto"):
        return get_engine(engine, workers, scheduler)
    if scheduler is not None:
        return get_engine("dask", workers, scheduler)
    import multiprocessing

    w = default_workers() if workers is None else check_int("workers", workers, low=1)
    if multiprocessing.parent_process() is not None or needs_main:
        return SerialEngine()
    parallel = min(w, default_workers())
    saved = estimated_solve_seconds(points) * (1.0 - 1.0 / parallel)
    returned = 0.0
    if results:
        from ._shared_memory import available

        returned = estimated_return_seconds(points, shared=available())
    if parallel > 1 and cases * (saved - returned) > POOL_START_SECONDS:
        return ProcessEngine(w, hide_main=True)
    return SerialEngine()
